//! `seisocc check`: every checksum of a store, and metadata documents edited by another program.
//! zarr-python (the oracle) edits a volume's attributes as a user in a notebook would: the
//! readers refuse the document until `check --reseal` records the edit; then zarr-python and
//! seisocc both read it. A rotten brick is named and not hidden by a reseal. A store of the older
//! format (documents without checksums) reads as before.

mod common;

use std::path::Path;

use common::{run, seisocc};

fn check(store: &Path, extra: &[&str]) -> (i32, serde_json::Value, String) {
    let out = seisocc()
        .arg("check")
        .arg(store)
        .arg("--json")
        .args(extra)
        .output()
        .unwrap();
    let report = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (
        out.status.code().unwrap_or(-1),
        report,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn an_intact_store_checks_clean() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    let (code, report, err) = check(&store, &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(report["problems"], serde_json::json!([]));
    assert_eq!(
        report["volumes"],
        serde_json::json!(["amplitude", "occlusion"])
    );
    // Every document of the store, every stored brick of both volumes' levels, every chunk.
    let documents = common::files_below(&store)
        .iter()
        .filter(|p| p.ends_with("zarr.json"))
        .count() as u64;
    assert_eq!(report["documents"].as_u64(), Some(documents));
    assert!(
        report["bricks"].as_u64().unwrap() >= 2 * 3 * 3 * 4,
        "{report}"
    );
    assert!(report["chunks"].as_u64().unwrap() > 0, "{report}");
    // Each stored brick's faces, through the volume: a brick with faces is itself stored.
    let faces = report["faces"].as_u64().unwrap();
    assert!(
        faces > 0 && faces <= report["bricks"].as_u64().unwrap(),
        "{report}"
    );
    // Each document carries its checksum.
    let root: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("zarr.json")).unwrap()).unwrap();
    assert!(root["attributes"][bricks::seal::ATTRIBUTE].is_string());
    assert_eq!(
        root["attributes"]["bricks"]["format_version"],
        bricks::seal::FORMAT_VERSION
    );
}

#[test]
fn an_edit_by_zarr_python_is_refused_until_resealed() {
    let Some(python) = common::oracle_python("check", "zarr") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    let edit = |script: &str| {
        let out = std::process::Command::new(&python)
            .args(["-c", script])
            .arg(&store)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    edit(
        "import sys, zarr; g = zarr.open_group(sys.argv[1], mode='r+'); \
         g['amplitude'].attrs['interpreter'] = 'picked by hand'",
    );
    // Every reader refuses the edited document, names it and says how to record the edit.
    let out = run(&["info", store.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("amplitude/zarr.json") && err.contains("--reseal"),
        "{err}"
    );
    let (code, report, _) = check(&store, &[]);
    assert_eq!(code, 2);
    let problems = report["problems"].to_string();
    assert!(problems.contains("amplitude/zarr.json"), "{problems}");

    let (code, report, err) = check(&store, &["--reseal"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        report["resealed"],
        serde_json::json!(["amplitude/zarr.json"])
    );
    common::ok(&run(&["info", store.to_str().unwrap()]));
    common::ok(&run(&[
        "slice",
        store.to_str().unwrap(),
        "--inline",
        "110",
        "-o",
        dir.path().join("il.png").to_str().unwrap(),
    ]));
    // The edit itself is kept, and zarr-python reads the resealed store.
    let note = edit(
        "import sys, zarr; g = zarr.open_group(sys.argv[1], mode='r'); \
         print(g['amplitude'].attrs['interpreter'], g['amplitude/0'].shape)",
    );
    assert_eq!(note, "picked by hand (48, 40, 64)");
    // A second reseal finds nothing to do.
    let (code, report, _) = check(&store, &["--reseal"]);
    assert_eq!(
        (code, report["resealed"].clone()),
        (0, serde_json::json!([]))
    );
}

#[test]
fn a_rotten_brick_is_named_and_not_hidden_by_a_reseal() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    let shard = store.join("occlusion/0/c.1.1.0");
    let mut bytes = std::fs::read(&shard).unwrap();
    bytes[40] ^= 0x10;
    std::fs::write(&shard, &bytes).unwrap();
    for extra in [&[][..], &["--reseal"][..]] {
        let (code, report, _) = check(&store, extra);
        assert_eq!(code, 2);
        let problems: Vec<String> = report["problems"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_str().unwrap().to_string())
            .collect();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(
            problems[0].contains("array occlusion, level 0, brick [1, 1, 0]"),
            "{problems:?}"
        );
        assert_eq!(report["resealed"], serde_json::json!([]));
    }
}

#[test]
fn a_store_of_the_older_format_reads_as_before() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    // As the first format wrote it: no checksums, format version 1.
    for p in common::files_below(&store) {
        if !p.ends_with("zarr.json") {
            continue;
        }
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
        let a = v["attributes"].as_object_mut().unwrap();
        a.remove(bricks::seal::ATTRIBUTE);
        if let Some(b) = a.get_mut("bricks") {
            b["format_version"] = 1.into();
        }
        std::fs::write(&p, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    }
    common::ok(&run(&["info", store.to_str().unwrap()]));
    let (code, report, err) = check(&store, &[]);
    assert_eq!(
        (code, report["problems"].clone()),
        (0, serde_json::json!([])),
        "{err}"
    );
    // A stage run on it seals what it writes and keeps the store's format.
    common::ok(&run(&["attribute", store.to_str().unwrap(), "envelope"]));
    let root: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("zarr.json")).unwrap()).unwrap();
    assert_eq!(root["attributes"]["bricks"]["format_version"], 1);
    let envelope: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("envelope/zarr.json")).unwrap()).unwrap();
    assert!(envelope["attributes"][bricks::seal::ATTRIBUTE].is_string());
    // --reseal gives every document its checksum and the store the current format; then one
    // without a checksum is refused.
    let (code, report, err) = check(&store, &["--reseal"]);
    assert_eq!(code, 0, "{err}");
    let resealed = report["resealed"].as_array().unwrap();
    assert!(resealed.len() > 10, "{report}");
    assert_eq!(resealed.last().unwrap(), "zarr.json (format version)");
    let root: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("zarr.json")).unwrap()).unwrap();
    assert_eq!(
        root["attributes"]["bricks"]["format_version"],
        bricks::seal::FORMAT_VERSION
    );
    common::ok(&run(&["info", store.to_str().unwrap()]));
    let level = store.join("amplitude/1/zarr.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&level).unwrap()).unwrap();
    v["attributes"]
        .as_object_mut()
        .unwrap()
        .remove(bricks::seal::ATTRIBUTE);
    std::fs::write(&level, serde_json::to_vec(&v).unwrap()).unwrap();
    let (code, report, _) = check(&store, &[]);
    assert_eq!(code, 2);
    assert!(
        report["problems"].to_string().contains("no checksum"),
        "{report}"
    );
}
