//! A checksum in every `zarr.json`, so that a rotten byte in metadata (a shape, a scale factor,
//! a percentile) is refused instead of read as another valid number.
//!
//! Zarr v3 checksums chunks and shard indexes (crc32c) but not metadata documents. Here each
//! document written through the store carries the attribute [`ATTRIBUTE`]: the crc32c, as 8 hex
//! digits, of the document's canonical form — its JSON value without that attribute, objects'
//! keys sorted, no whitespace. The canonical form makes the checksum independent of formatting
//! and key order, so a document that zarr-python or an editor rewrites with the same content
//! still verifies; a changed value does not.
//!
//! Stores of format version 2 or later (`bricks.format_version` in the root's attributes) have a
//! checksum in every document, and a document without one is refused (a flip in the attribute's
//! own name would otherwise pass). Older stores are read as before: a document is checked
//! where it has a checksum. [`reseal`] gives an intended edit its new checksum.

use serde_json::Value;

use crate::error::{BrickError, FileError, Result};

/// The attribute that holds a document's checksum.
pub const ATTRIBUTE: &str = "metadata_crc32c";

/// The store format version from which every document carries a checksum.
pub const FORMAT_VERSION: u64 = 2;

/// Whether a store key (or a path inside a store) names a metadata document.
pub fn is_metadata(key: &str) -> bool {
    key == "zarr.json" || key.ends_with("/zarr.json")
}

/// `document` (JSON bytes) with its checksum attribute set to its content's checksum.
pub fn seal(document: &[u8]) -> Result<Vec<u8>, String> {
    let mut value: Value =
        serde_json::from_slice(document).map_err(|e| format!("not JSON: {e}"))?;
    let Some(object) = value.as_object_mut() else {
        return Err("not a JSON object".into());
    };
    let attributes = object
        .entry("attributes")
        .or_insert_with(|| Value::Object(Default::default()));
    let Some(attributes) = attributes.as_object_mut() else {
        return Err("its attributes are not an object".into());
    };
    attributes.remove(ATTRIBUTE);
    let sum = checksum(&value);
    value["attributes"][ATTRIBUTE] = Value::String(sum);
    serde_json::to_vec_pretty(&value).map_err(|e| e.to_string())
}

/// Checks `document` against its checksum. Without one, it passes unless `required` (a store
/// whose documents all carry one).
pub fn verify(document: &[u8], required: bool) -> Result<(), String> {
    let mut value: Value =
        serde_json::from_slice(document).map_err(|e| format!("not JSON: {e}"))?;
    let stored = value
        .get_mut("attributes")
        .and_then(Value::as_object_mut)
        .and_then(|a| a.remove(ATTRIBUTE));
    match stored {
        None if required => Err(format!(
            "it has no checksum ({ATTRIBUTE}), which every metadata document of this store has"
        )),
        None => Ok(()),
        Some(Value::String(s)) if s == checksum(&value) => Ok(()),
        Some(s) => Err(format!(
            "its checksum ({ATTRIBUTE} {}) does not match its content (crc32c {}): the file is \
             corrupt, or was edited by another program (if the edit was intended, `seisocc check \
             STORE --reseal` records it)",
            s.as_str().map_or_else(|| s.to_string(), str::to_string),
            checksum(&value)
        )),
    }
}

/// Whether a root document declares a store whose documents all carry a checksum.
pub fn requires_checksums(root: &[u8]) -> bool {
    serde_json::from_slice::<Value>(root)
        .ok()
        .and_then(|v| v["attributes"]["bricks"]["format_version"].as_u64())
        .is_some_and(|v| v >= FORMAT_VERSION)
}

/// Removes the checksum from attributes handed to callers (it describes the file, not the data).
pub fn strip(attributes: &mut serde_json::Map<String, Value>) {
    attributes.remove(ATTRIBUTE);
}

/// Rewrites the document at `path` with a checksum of what it holds now, if it has none or a
/// stale one; returns whether it changed. The rewrite goes through a temporary file renamed
/// into place, so the old document stays whole if it fails.
pub fn reseal(path: &std::path::Path) -> Result<bool> {
    use std::io::Write;
    let bytes = std::fs::read(path).map_err(FileError::at(path, "cannot read"))?;
    if verify(&bytes, true).is_ok() {
        return Ok(false);
    }
    let sealed = seal(&bytes).map_err(|problem| BrickError::Format {
        path: path.to_path_buf(),
        problem,
    })?;
    crate::durable::write_whole(path, crate::durable::Durability::Synced, |w| {
        w.write_all(&sealed)
    })?;
    Ok(true)
}

/// Raises the store whose root document is `root` to [`FORMAT_VERSION`] (once every other
/// document has its checksum: from then on one without is refused). Returns whether it changed.
pub fn raise_format(root: &std::path::Path) -> Result<bool> {
    use std::io::Write;
    let bytes = std::fs::read(root).map_err(FileError::at(root, "cannot read"))?;
    if requires_checksums(&bytes) {
        return Ok(false);
    }
    let format = |problem: String| BrickError::Format {
        path: root.to_path_buf(),
        problem,
    };
    let mut value: Value = serde_json::from_slice(&bytes).map_err(|e| format(e.to_string()))?;
    match value["attributes"]["bricks"].as_object_mut() {
        Some(b) => b.insert("format_version".into(), FORMAT_VERSION.into()),
        None => return Err(format("not a store's root (no `bricks` attribute)".into())),
    };
    let sealed =
        seal(&serde_json::to_vec(&value).map_err(|e| format(e.to_string()))?).map_err(format)?;
    crate::durable::write_whole(root, crate::durable::Durability::Synced, |w| {
        w.write_all(&sealed)
    })?;
    Ok(true)
}

/// crc32c of `value`'s canonical form, as 8 hex digits.
fn checksum(value: &Value) -> String {
    let mut out = Vec::new();
    canonical(value, &mut out);
    format!("{:08x}", crc32c::crc32c(&out))
}

/// `value` as compact JSON with every object's keys in sorted order.
fn canonical(value: &Value, out: &mut Vec<u8>) {
    match value {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push(b'{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                // Strings and numbers serialise infallibly into a Vec.
                let _ = serde_json::to_writer(&mut *out, k);
                out.push(b':');
                canonical(&map[k], out);
            }
            out.push(b'}');
        }
        Value::Array(items) => {
            out.push(b'[');
            for (i, v) in items.iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                canonical(v, out);
            }
            out.push(b']');
        }
        scalar => {
            let _ = serde_json::to_writer(&mut *out, scalar);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &[u8] = br#"{"zarr_format": 3, "node_type": "group",
        "attributes": {"shape": [10, 20, 30], "scale": 0.125, "name": "amplitude"}}"#;

    #[test]
    fn a_sealed_document_verifies_whatever_its_layout() {
        let sealed = seal(DOC).unwrap();
        verify(&sealed, true).unwrap();
        // Re-serialised compact, keys reordered: the same content, the same checksum.
        let mut v: Value = serde_json::from_slice(&sealed).unwrap();
        let attrs = v["attributes"].as_object().unwrap().clone();
        let mut reordered = serde_json::Map::new();
        for (k, x) in attrs.iter().rev() {
            reordered.insert(k.clone(), x.clone());
        }
        v["attributes"] = Value::Object(reordered);
        verify(&serde_json::to_vec(&v).unwrap(), true).unwrap();
        // Sealing twice gives the same bytes.
        assert_eq!(seal(&sealed).unwrap(), sealed);
    }

    #[test]
    fn a_changed_value_or_a_missing_checksum_is_refused() {
        let sealed = String::from_utf8(seal(DOC).unwrap()).unwrap();
        let changed = sealed.replace("0.125", "0.126");
        let err = verify(changed.as_bytes(), false).unwrap_err();
        assert!(err.contains("does not match"), "{err}");
        let changed = sealed.replace("[\n      10", "[\n      11");
        assert_ne!(changed, sealed);
        assert!(verify(changed.as_bytes(), false).is_err());
        // The attribute's name changed: no checksum, refused where one is required.
        let renamed = sealed.replace(ATTRIBUTE, "metadata_crc32d");
        assert!(verify(renamed.as_bytes(), true)
            .unwrap_err()
            .contains("no checksum"));
        verify(renamed.as_bytes(), false).unwrap();
        // A document of an older store, without a checksum, passes where none is required.
        verify(DOC, false).unwrap();
    }

    #[test]
    fn reseal_records_an_intended_edit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("zarr.json");
        let edited = String::from_utf8(seal(DOC).unwrap())
            .unwrap()
            .replace("amplitude", "amp");
        std::fs::write(&path, &edited).unwrap();
        assert!(verify(edited.as_bytes(), true).is_err());
        assert!(reseal(&path).unwrap());
        verify(&std::fs::read(&path).unwrap(), true).unwrap();
        assert!(
            !reseal(&path).unwrap(),
            "a document that verifies is left alone"
        );
        std::fs::write(&path, b"{ not json").unwrap();
        assert!(reseal(&path).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"{ not json");
    }

    #[test]
    fn the_root_declares_whether_checksums_are_required() {
        let root = |v: u64| format!(r#"{{"attributes": {{"bricks": {{"format_version": {v}}}}}}}"#);
        assert!(!requires_checksums(root(1).as_bytes()));
        assert!(requires_checksums(root(2).as_bytes()));
        assert!(!requires_checksums(b"{}"));
    }
}
