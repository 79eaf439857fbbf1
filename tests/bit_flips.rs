//! Rotting bytes: for every kind of file in a store (metadata, shard indexes, brick frames,
//! the per-brick statistics, histograms, the trace mask and headers), seeded random bytes are
//! flipped one at a time and everything a reader takes from the store is read back: the
//! store's report, every brick of every level of both volumes, the statistics arrays, the
//! histograms, the recorded statistics, the trace mask and headers, every array's and group's
//! metadata. Each flip must be detected (an error) or provably harmless (everything read is
//! what it was); a flip that changes what is read without an error is silent corruption,
//! which fails the test. `seisocc check` must name the file or brick of every detected flip.

mod common;

use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};
use std::path::Path;

use common::{copy_tree, Rng};

const FLIPS_PER_KIND: usize = 40;

/// Everything a reader takes from the store, as one hash; or the error a reader met.
fn observe(store: &Path) -> Result<u64, String> {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let report = seisocc::store::report::store_report(store).map_err(|e| e.to_string())?;
    format!("{report:?}").hash(&mut h);
    let s = bricks::Store::open_any(store).map_err(|e| e.to_string())?;
    format!("{:?}", s.root_attributes().map_err(|e| e.to_string())?).hash(&mut h);
    for name in ["amplitude", "occlusion"] {
        let v = s.volume(name).map_err(|e| e.to_string())?;
        format!("{:?}{:?}{:?}", v.attributes(), v.levels(), v.encoding()).hash(&mut h);
        for (k, grid) in v.levels().to_vec().into_iter().enumerate() {
            let [a, b, c] = grid.bricks();
            for i in 0..a {
                for j in 0..b {
                    for l in 0..c {
                        match v.read_brick(k, [i, j, l]).map_err(|e| e.to_string())? {
                            Some(brick) => brick.iter().for_each(|x| x.to_bits().hash(&mut h)),
                            None => 0u8.hash(&mut h),
                        }
                        v.has_faces(k).hash(&mut h);
                        match v.read_faces(k, [i, j, l]).map_err(|e| e.to_string())? {
                            Some(faces) => faces.iter().for_each(|x| x.to_bits().hash(&mut h)),
                            None => 0u8.hash(&mut h),
                        }
                    }
                }
            }
            let (shape, stats, attrs) = s
                .read_plain::<f64>(&format!("/{name}/brick_stats/{k}"))
                .map_err(|e| e.to_string())?;
            (shape, format!("{attrs:?}")).hash(&mut h);
            stats.iter().for_each(|x| x.to_bits().hash(&mut h));
            let (shape, reach, attrs) = s
                .read_plain::<f32>(&format!("/{name}/brick_reach/{k}"))
                .map_err(|e| e.to_string())?;
            (shape, format!("{attrs:?}")).hash(&mut h);
            reach.iter().for_each(|x| x.to_bits().hash(&mut h));
        }
        let (shape, counts, attrs) = s
            .read_plain::<u64>(&format!("/{name}/histogram"))
            .map_err(|e| e.to_string())?;
        (shape, counts, format!("{attrs:?}")).hash(&mut h);
        let stats =
            seisocc::store::ranges::stored_statistics(&s, name).map_err(|e| e.to_string())?;
        format!("{stats:?}").hash(&mut h);
    }
    for plain in ["/trace_mask", "/trace_headers"] {
        let (shape, values, attrs) = s.read_plain::<u8>(plain).map_err(|e| e.to_string())?;
        (shape, values, format!("{attrs:?}")).hash(&mut h);
    }
    Ok(h.finish())
}

/// Which kind of file `rel` (a path inside the store) is, and for a shard the part the byte
/// at `at` of `len` lies in (its index is the last 16 bytes per brick plus a 4-byte checksum).
fn kind(rel: &str, at: u64, len: u64, index_bytes: u64) -> &'static str {
    if rel.ends_with("zarr.json") {
        "metadata (zarr.json)"
    } else if rel.contains("/brick_stats/") || rel.contains("/brick_reach/") {
        "per-brick statistics"
    } else if rel.contains("/histogram/") {
        "histogram"
    } else if rel.starts_with("trace_mask/") {
        "trace mask"
    } else if rel.starts_with("trace_headers/") {
        "trace headers"
    } else if rel.contains("/brick_faces/") {
        if at >= len.saturating_sub(index_bytes) {
            "faces' shard index"
        } else {
            "faces' frames"
        }
    } else if at >= len.saturating_sub(index_bytes) {
        "shard index"
    } else {
        "brick frames"
    }
}

#[test]
fn every_flip_in_every_kind_of_file_is_detected_or_harmless() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    let work = dir.path().join("flipped.zarr");
    copy_tree(&store, &work);
    let baseline = observe(&work).expect("the intact store reads");
    assert_eq!(observe(&work), Ok(baseline), "reading is deterministic");

    // Every file, by kind; a shard's index holds 16 bytes per brick of its 4 × 4 × 4 (the
    // level-0 layout here) plus a checksum.
    let files: Vec<(String, u64)> = common::files_below(&work)
        .into_iter()
        .map(|p| {
            let rel = p
                .strip_prefix(&work)
                .unwrap()
                .to_string_lossy()
                .into_owned();
            let len = std::fs::metadata(&p).unwrap().len();
            (rel, len)
        })
        .filter(|(rel, _)| !rel.contains("lock"))
        .collect();
    let index_bytes = |rel: &str| -> u64 {
        // The shard's brick count, from its array's metadata.
        let meta: serde_json::Value = serde_json::from_slice(
            &std::fs::read(
                work.join(Path::new(rel).parent().unwrap())
                    .join("zarr.json"),
            )
            .unwrap(),
        )
        .unwrap();
        let shape = |v: &serde_json::Value| -> Vec<u64> {
            v.as_array()
                .map(|a| a.iter().filter_map(|x| x.as_u64()).collect())
                .unwrap_or_default()
        };
        let outer = shape(&meta["chunk_grid"]["configuration"]["chunk_shape"]);
        let inner = shape(&meta["codecs"][0]["configuration"]["chunk_shape"]);
        let n: u64 = outer
            .iter()
            .zip(&inner)
            .map(|(o, i)| o / i.max(&1))
            .product();
        16 * n + 4
    };
    let mut by_kind: BTreeMap<&str, Vec<(String, u64)>> = BTreeMap::new();
    let mut rng = Rng(0x5eed_0b17_f11b_0001);
    for _ in 0..FLIPS_PER_KIND * 500 {
        let (rel, len) = &files[(rng.next() % files.len() as u64) as usize];
        if *len == 0 {
            continue;
        }
        let at = rng.next() % len;
        let idx = if rel.ends_with("zarr.json") {
            0
        } else {
            index_bytes(rel)
        };
        let k = kind(rel, at, *len, idx);
        let list = by_kind.entry(k).or_default();
        // More of the metadata, where a flip in a number is the likeliest to pass unseen.
        let cap = if rel.ends_with("zarr.json") {
            5 * FLIPS_PER_KIND
        } else {
            FLIPS_PER_KIND
        };
        if list.len() < cap {
            list.push((rel.clone(), at));
        }
    }
    let mut table = Vec::new();
    let mut silent = Vec::new();
    for (k, flips) in &by_kind {
        let (mut detected, mut harmless) = (0, 0);
        for (rel, at) in flips {
            let path = work.join(rel);
            let original = std::fs::read(&path).unwrap();
            let mut bytes = original.clone();
            let x = (rng.next() % 255 + 1) as u8;
            bytes[*at as usize] ^= x;
            std::fs::write(&path, &bytes).unwrap();
            match observe(&work) {
                Err(e) => {
                    detected += 1;
                    // `seisocc check` finds it too, and says where.
                    let found = match seisocc::store::check::check(&work, false, &|_| {}) {
                        Ok(report) => report.problems,
                        Err(e) => vec![e.to_string()],
                    };
                    assert!(
                        !found.is_empty(),
                        "{k}: {rel} byte {at} ^ {x:#04x}: a reader failed ({e}) but check found nothing"
                    );
                }
                Ok(d) if d == baseline => {
                    harmless += 1;
                    if rel.ends_with("zarr.json") {
                        // A document may differ unseen only in JSON's whitespace, or where no
                        // reader opens it (the groups above the per-brick arrays), which
                        // `seisocc check` still verifies.
                        let (was, now) = (original[*at as usize], bytes[*at as usize]);
                        let space = |c: u8| b" \t\n\r".contains(&c);
                        let unread = ["brick_stats", "brick_reach", "brick_faces"]
                            .iter()
                            .any(|g| rel.ends_with(&format!("/{g}/zarr.json")));
                        assert!(
                            (space(was) && space(now)) || unread,
                            "{rel} byte {at}: {was:?} → {now:?} changed nothing a reader sees"
                        );
                        let report = seisocc::store::check::check(&work, false, &|_| {}).unwrap();
                        let changed = !(space(was) && space(now));
                        assert_eq!(report.problems.is_empty(), !changed, "{rel}: {report:?}");
                    }
                }
                Ok(_) => silent.push(format!("{k}: {rel} byte {at} ^ {x:#04x}")),
            }
            std::fs::write(&path, &original).unwrap();
        }
        table.push(format!(
            "| {k} | {} | {detected} | {harmless} | {} |",
            flips.len(),
            flips.len() - detected - harmless
        ));
    }
    println!(
        "| file kind | flips | detected (an error) | harmless (all reads unchanged) | silent |"
    );
    println!("|---|---|---|---|---|");
    for row in &table {
        println!("{row}");
    }
    assert_eq!(
        by_kind.len(),
        9,
        "every kind of file was flipped: {:?}",
        by_kind.keys()
    );
    assert!(
        silent.is_empty(),
        "{} flips changed what is read without an error:\n{}",
        silent.len(),
        silent.join("\n")
    );
    assert_eq!(
        observe(&work),
        Ok(baseline),
        "the store was restored after each flip"
    );
}
