//! `GET /zarr/{id}/…`: a store as a static Zarr v3 tree for other readers (zarr-python,
//! zarr.js, neuroglancer), with byte ranges.
//!
//! What is served differs from the files in three ways. Metadata documents are served without
//! the store's checksum attribute (the document served is not the file). Each volume's group
//! metadata gains
//! OME-Zarr 0.5 `multiscales` (its levels as datasets, level k scaled by 2^k), so that
//! neuroglancer opens a volume as one multi-resolution layer. And a volume whose bricks are
//! byte-shuffled (`numcodecs.shuffle`, which those readers lack) is served unshuffled: its
//! arrays' metadata without the shuffle codec, each shard transcoded on request (every brick's
//! checksum verified, unshuffled, recompressed, re-indexed) and kept in a bounded cache.
//!
//! Request paths are checked segment by segment (no empty, `.` or `..` segment, no backslash
//! or NUL) and the file they name is resolved (symlinks followed) and must lie inside the
//! store's canonical directory.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use serde_json::{json, Value};

use super::catalog::Survey;
use super::error::ApiError;

/// The file a request path names inside `root`, or 404/400 naming `path`.
pub fn resolve(survey: &Survey, path: &str) -> Result<PathBuf, ApiError> {
    let mut file = survey.root.clone();
    if path.starts_with('/') || path.contains(['\\', '\0']) {
        return Err(ApiError::bad(
            "path",
            format!("'{path}': not a relative path in the store"),
        ));
    }
    for seg in path.split('/') {
        if seg.is_empty() || seg == "." || seg == ".." {
            return Err(ApiError::bad(
                "path",
                format!("'{path}': empty, '.' and '..' segments are refused"),
            ));
        }
        file.push(seg);
    }
    let not_found = || ApiError::missing("path", format!("'{path}': not in store '{}'", survey.id));
    let real = file.canonicalize().map_err(|_| not_found())?;
    if !real.starts_with(&survey.root) {
        return Err(ApiError::with_status(
            axum::http::StatusCode::FORBIDDEN,
            Some("path"),
            format!("'{path}' leaves the store"),
        ));
    }
    if !real.is_file() {
        return Err(not_found());
    }
    Ok(real)
}

/// The OME-Zarr 0.5 `multiscales` of a volume with `levels` levels.
pub fn multiscales(name: &str, levels: usize) -> Value {
    let datasets: Vec<Value> = (0..levels)
        .map(|k| {
            let s = (1u64 << k) as f64;
            // Voxel i of level k covers level-0 voxels 2^k·i … 2^k·(i+1) − 1: its centre.
            let t = (s - 1.0) / 2.0;
            json!({
                "path": k.to_string(),
                "coordinateTransformations": [
                    {"type": "scale", "scale": [s, s, s]},
                    {"type": "translation", "translation": [t, t, t]},
                ],
            })
        })
        .collect();
    json!({
        "version": "0.5",
        "multiscales": [{
            "name": name,
            "axes": [
                {"name": "inline", "type": "space"},
                {"name": "crossline", "type": "space"},
                {"name": "sample", "type": "space"},
            ],
            "datasets": datasets,
        }],
    })
}

/// Removes `numcodecs.shuffle` from an array's metadata (its shards' inner codecs); whether it
/// had one.
pub fn drop_shuffle(meta: &mut Value) -> bool {
    let mut found = false;
    if let Some(codecs) = meta["codecs"].as_array_mut() {
        for c in codecs {
            if let Some(inner) = c["configuration"]["codecs"].as_array_mut() {
                let before = inner.len();
                inner.retain(|x| x["name"] != "numcodecs.shuffle");
                found |= inner.len() != before;
            }
        }
    }
    found
}

/// What `/zarr/{id}/{parent}/zarr.json` serves: the node's metadata document (verified
/// against its checksum when it was read), changed as the module says and without the
/// checksum, which describes the file on disk, not the document served.
pub fn metadata(survey: &Survey, parent: &str, mut meta: Value) -> Vec<u8> {
    if let Some(attributes) = meta["attributes"].as_object_mut() {
        bricks::seal::strip(attributes);
    }
    if let Some(volume) = survey.volumes.get(parent) {
        meta["attributes"]["ome"] = multiscales(parent, volume.levels().len());
    } else if let Some((v, level)) = parent.split_once('/') {
        if survey.volumes.contains_key(v) && level.parse::<usize>().is_ok() {
            drop_shuffle(&mut meta);
        }
    }
    serde_json::to_vec_pretty(&meta).unwrap_or_default()
}

/// The shuffled array a shard path lies in: (volume, level, element size).
pub fn shuffled_shard(survey: &Survey, path: &str) -> Option<(String, usize, usize)> {
    let mut parts = path.split('/');
    let (v, level, file) = (parts.next()?, parts.next()?, parts.next()?);
    if parts.next().is_some() || !file.starts_with("c.") {
        return None;
    }
    let volume = survey.volumes.get(v)?;
    let level: usize = level.parse().ok()?;
    if level >= volume.levels().len() || !volume.codec().shuffle {
        return None;
    }
    let size = match volume.encoding() {
        bricks::Encoding::F32 => 4,
        bricks::Encoding::I16 { .. } => 2,
        bricks::Encoding::I8 { .. } => return None,
    };
    Some((v.to_string(), level, size))
}

/// A shard with its bricks unshuffled: the same layout (bricks in order, the index at the end
/// with its crc32c), each brick's crc32c checked and recomputed. `chunks` is the number of
/// bricks a shard holds.
pub fn unshuffle_shard(shard: &[u8], chunks: usize, element: usize) -> Result<Vec<u8>, String> {
    let index_len = chunks * 16 + 4;
    if shard.len() < index_len {
        return Err(format!("{} bytes: shorter than its index", shard.len()));
    }
    let (data, index) = shard.split_at(shard.len() - index_len);
    let (entries, crc) = index.split_at(chunks * 16);
    if crc32c::crc32c(entries).to_le_bytes() != crc {
        return Err("the shard index's crc32c does not match".into());
    }
    let mut out = Vec::with_capacity(shard.len());
    let mut new_index = Vec::with_capacity(index_len);
    for e in entries.chunks_exact(16) {
        let offset = u64::from_le_bytes(e[..8].try_into().expect("8"));
        let len = u64::from_le_bytes(e[8..].try_into().expect("8"));
        if offset == u64::MAX && len == u64::MAX {
            new_index.extend_from_slice(e);
            continue;
        }
        let (o, n) = (offset as usize, len as usize);
        let stored = data
            .get(o..o.saturating_add(n))
            .filter(|s| s.len() >= 4)
            .ok_or_else(|| format!("brick at {offset}+{len} lies outside the shard"))?;
        let (frame, sum) = stored.split_at(stored.len() - 4);
        if crc32c::crc32c(frame).to_le_bytes() != sum {
            return Err(format!("the brick at byte {offset}: crc32c does not match"));
        }
        let shuffled =
            zstd::decode_all(frame).map_err(|e| format!("brick at byte {offset}: {e}"))?;
        if shuffled.len() % element != 0 {
            return Err(format!("brick at byte {offset}: not whole elements"));
        }
        let mut plain = vec![0u8; shuffled.len()];
        bricks::shuffle::unshuffle(&shuffled, &mut plain, element);
        let frame = zstd::bulk::compress(&plain, 1).map_err(|e| e.to_string())?;
        new_index.extend_from_slice(&(out.len() as u64).to_le_bytes());
        new_index.extend_from_slice(&(frame.len() as u64 + 4).to_le_bytes());
        out.extend_from_slice(&frame);
        out.extend_from_slice(&crc32c::crc32c(&frame).to_le_bytes());
    }
    out.extend_from_slice(&new_index);
    out.extend_from_slice(&crc32c::crc32c(&new_index).to_le_bytes());
    Ok(out)
}

/// Transcoded shards, least recently used first out, within a byte budget.
pub struct ShardCache {
    budget: usize,
    inner: Mutex<(HashMap<PathBuf, Arc<Vec<u8>>>, VecDeque<PathBuf>, usize)>,
}

impl ShardCache {
    pub fn new(budget: usize) -> ShardCache {
        ShardCache {
            budget,
            inner: Mutex::new((HashMap::new(), VecDeque::new(), 0)),
        }
    }

    pub fn get_or_make(
        &self,
        file: &PathBuf,
        make: impl FnOnce() -> Result<Vec<u8>, ApiError>,
    ) -> Result<Arc<Vec<u8>>, ApiError> {
        {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(v) = g.0.get(file).cloned() {
                g.1.retain(|p| p != file);
                g.1.push_back(file.clone());
                return Ok(v);
            }
        }
        let v = Arc::new(make()?);
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let (map, order, bytes) = &mut *g;
        if map.insert(file.clone(), v.clone()).is_none() {
            order.push_back(file.clone());
            *bytes += v.len();
        }
        while *bytes > self.budget {
            let Some(old) = order.pop_front() else { break };
            if let Some(o) = map.remove(&old) {
                *bytes -= o.len();
            }
        }
        Ok(v)
    }
}

/// A `Range` header's one byte range over `len` bytes: `Ok(None)` for the whole file, an error
/// for a range that cannot be satisfied (416).
pub fn byte_range(header: Option<&str>, len: u64) -> Result<Option<(u64, u64)>, ApiError> {
    let Some(h) = header else { return Ok(None) };
    let unsatisfiable = || {
        ApiError::with_status(
            axum::http::StatusCode::RANGE_NOT_SATISFIABLE,
            Some("range"),
            format!("range '{h}' of a {len}-byte file: one range, bytes=a-b, a-, or -n"),
        )
    };
    let spec = h.trim().strip_prefix("bytes=").ok_or_else(unsatisfiable)?;
    if spec.contains(',') {
        return Err(unsatisfiable());
    }
    let (a, b) = spec.split_once('-').ok_or_else(unsatisfiable)?;
    let (a, b) = (a.trim(), b.trim());
    let (start, end) = if a.is_empty() {
        let n: u64 = b.parse().map_err(|_| unsatisfiable())?;
        if n == 0 {
            return Err(unsatisfiable());
        }
        (len.saturating_sub(n), len)
    } else {
        let s: u64 = a.parse().map_err(|_| unsatisfiable())?;
        let e = if b.is_empty() {
            len
        } else {
            b.parse::<u64>()
                .map_err(|_| unsatisfiable())?
                .saturating_add(1)
                .min(len)
        };
        (s, e)
    };
    if start >= end || start >= len {
        return Err(unsatisfiable());
    }
    Ok(Some((start, end)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(byte_range(None, 10).unwrap(), None);
        assert_eq!(byte_range(Some("bytes=2-4"), 10).unwrap(), Some((2, 5)));
        assert_eq!(byte_range(Some("bytes=7-"), 10).unwrap(), Some((7, 10)));
        assert_eq!(byte_range(Some("bytes=-3"), 10).unwrap(), Some((7, 10)));
        assert_eq!(byte_range(Some("bytes=5-100"), 10).unwrap(), Some((5, 10)));
        for bad in [
            "bytes=10-",
            "bytes=4-2",
            "bytes=-0",
            "lines=1-2",
            "bytes=0-1,3-4",
            "bytes=x-",
        ] {
            assert!(byte_range(Some(bad), 10).is_err(), "{bad}");
        }
    }

    #[test]
    fn shuffle_is_dropped_from_metadata() {
        let mut m = json!({"codecs": [{"name": "sharding_indexed", "configuration": {"codecs": [
            {"name": "bytes"}, {"name": "numcodecs.shuffle"}, {"name": "zstd"}, {"name": "crc32c"}]}}]});
        assert!(drop_shuffle(&mut m));
        let inner = &m["codecs"][0]["configuration"]["codecs"];
        assert_eq!(inner.as_array().unwrap().len(), 3);
        assert!(!drop_shuffle(&mut m));
    }
}
