//! `seisocc occlusion` on stores: the stored result equals the whole-volume computation bit for
//! bit whatever the brick size, tile and memory budget; regions compute only the bricks they
//! need; `--level K` equals computing on level K; statistics, LODs and attributes are written;
//! bad input exits with code 2 and leaves the store as it was.

mod common;

use std::path::{Path, PathBuf};

use ndarray::{s, Array3};
use serde_json::Value;

use bricks::{BrickCodec, Store};
use seisocc::occlusion::{mask_at_level, run, Job};
use seisocc::occlusion::{
    occlusion_of, Algorithm, BoundaryMode, Mapping, Mask, MaskShape, Normalisation, Params,
};
use seisocc::store::ranges::stored_range;

use common::{first_bit_difference, ok, run as seisocc};

/// A synthetic survey with the traces of inlines 10..20 × crosslines 5..25 removed.
fn survey_with_hole(dir: &Path, dims: [usize; 3]) -> PathBuf {
    let full = dir.join("full.sgy");
    let d = format!("{},{},{}", dims[0], dims[1], dims[2]);
    ok(&seisocc(&[
        "synth",
        "channel",
        "--dims",
        &d,
        "--format",
        "ieee",
        "-o",
        full.to_str().unwrap(),
    ]));
    let bytes = std::fs::read(&full).unwrap();
    let tb = 240 + dims[2] * 4;
    let mut out = bytes[..3600].to_vec();
    for t in 0..dims[0] * dims[1] {
        let (il, xl) = (t / dims[1], t % dims[1]);
        if (10..20).contains(&il) && (5..25).contains(&xl) {
            continue;
        }
        out.extend_from_slice(&bytes[3600 + t * tb..3600 + (t + 1) * tb]);
    }
    let p = dir.join("hole.sgy");
    std::fs::write(&p, out).unwrap();
    p
}

fn ingest(segy: &Path, store: &Path, brick: usize) {
    let b = brick.to_string();
    ok(&seisocc(&[
        "ingest",
        segy.to_str().unwrap(),
        "-o",
        store.to_str().unwrap(),
        "--brick",
        &b,
    ]));
}

fn read(store: &Path, name: &str, level: usize) -> Array3<f32> {
    let s = Store::open_any(store).unwrap();
    let v = s.volume(name).unwrap();
    v.read_region(level, [0, 0, 0], v.levels()[level].shape)
        .unwrap()
}

fn job(mask: Mask, boundary: BoundaryMode, memory: u64) -> Job {
    Job {
        input: "amplitude".into(),
        name: "occlusion".into(),
        level: 0,
        region: None,
        range: None,
        mapping: Mapping::Linear,
        mask,
        boundary,
        algorithm: Algorithm::Auto,
        memory,
        device: seisocc::occlusion::Device::Cpu,
        vram: None,
        codec: BrickCodec::default(),
        overwrite: true,
        break_lock: false,
        resume: false,
    }
}

fn reference(store: &Path, job: &Job) -> Array3<f32> {
    let s = Store::open_any(store).unwrap();
    let (lo, hi, _) = stored_range(&s, "amplitude").unwrap().unwrap();
    let params = Params {
        norm: Normalisation { lo, hi },
        mapping: job.mapping.clone(),
        mask: mask_at_level(&job.mask, job.level),
        boundary: job.boundary,
        algorithm: Algorithm::Auto,
    };
    let amp = read(store, "amplitude", job.level);
    occlusion_of(amp.view(), &params).unwrap().0
}

fn assert_same_bits(a: &Array3<f32>, b: &Array3<f32>, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what}");
    if let Some(i) = first_bit_difference(a, b) {
        panic!(
            "{what}: voxel {i} differs: {} vs {}",
            a.iter().nth(i).unwrap(),
            b.iter().nth(i).unwrap()
        );
    }
}

#[test]
fn stored_occlusion_equals_the_whole_volume_for_any_brick_size_and_budget() {
    let dir = tempfile::tempdir().unwrap();
    let segy = survey_with_hole(dir.path(), [70, 50, 90]);
    let cases = [
        (
            Mask::new(MaskShape::Box, [5, 3, 7]),
            BoundaryMode::Normalized,
        ),
        (
            Mask::new(MaskShape::Ellipsoid, [4, 4, 4]),
            BoundaryMode::Zero,
        ),
        (
            Mask::new(MaskShape::Gauss { sigma: 1.5 }, [3, 3, 3]),
            BoundaryMode::Normalized,
        ),
    ];
    let mut first: Vec<Option<Array3<f32>>> = vec![None; cases.len()];
    for brick in [16, 32, 64] {
        let store = dir.path().join(format!("b{brick}.zarr"));
        ingest(&segy, &store, brick);
        for (n, (mask, boundary)) in cases.iter().enumerate() {
            // A tiny budget (one column per tile, one brick per slab) and a roomy one.
            for memory in [1 << 20, 1 << 30] {
                let j = job(*mask, *boundary, memory);
                let summary = run(&store, &j, &|_| {}).unwrap();
                assert!(summary.voxels >= 70 * 50 * 90 - 10 * 20 * 90);
                let got = read(&store, "occlusion", 0);
                let want = reference(&store, &j);
                assert_same_bits(
                    &got,
                    &want,
                    &format!("brick {brick}, {mask:?}, {boundary:?}, memory {memory}"),
                );
                // The hole stays invalid; its neighbours are finite.
                assert!(got.slice(s![10..20, 5..25, ..]).iter().all(|v| v.is_nan()));
                assert!(got.slice(s![9, 5..25, ..]).iter().all(|v| v.is_finite()));
                match &first[n] {
                    None => first[n] = Some(got),
                    Some(f) => assert_same_bits(&got, f, "brick sizes agree"),
                }
            }
        }
    }
}

#[test]
fn levels_statistics_and_attributes_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let segy = survey_with_hole(dir.path(), [40, 36, 50]);
    let store = dir.path().join("s.zarr");
    ingest(&segy, &store, 16);
    let out = ok(&seisocc(&[
        "occlusion",
        store.to_str().unwrap(),
        "--radius",
        "3",
        "--mapping",
        "truncated:0.2,0.9",
        "--json",
    ]));
    let summary: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["algorithm"], "separable");
    let s = Store::open_any(&store).unwrap();
    assert_eq!(s.state().unwrap(), "complete");
    let v = s.volume("occlusion").unwrap();
    let rec = &v.attributes()["occlusion"];
    assert_eq!(rec["mapping"], "truncated:0.2,0.9");
    assert_eq!(rec["mask"]["radii"], serde_json::json!([3, 3, 3]));
    assert_eq!(v.attributes()["state"], "complete");
    let l0 = read(&store, "occlusion", 0);
    assert!(l0
        .iter()
        .filter(|v| v.is_finite())
        .all(|v| (0.0..=1.0).contains(v)));
    for k in 1..v.levels().len() {
        let coarse = read(&store, "occlusion", k);
        let want = bricks::halve(read(&store, "occlusion", k - 1).view());
        assert_same_bits(&coarse, &want, &format!("level {k} halves level {}", k - 1));
    }
    let (_, hist, attrs) = s.read_plain::<u64>("/occlusion/histogram").unwrap();
    let valid = l0.iter().filter(|v| !v.is_nan()).count() as u64;
    assert_eq!(hist.iter().sum::<u64>(), valid);
    assert_eq!(attrs["statistics"]["count"], valid);
    let (shape, stats, _) = s.read_plain::<f64>("/occlusion/brick_stats/0").unwrap();
    assert_eq!(shape, vec![3, 3, 4, 4]);
    assert_eq!(stats.chunks(4).map(|c| c[2]).sum::<f64>(), valid as f64);
}

#[test]
fn a_region_computes_only_the_bricks_it_touches() {
    let dir = tempfile::tempdir().unwrap();
    let segy = survey_with_hole(dir.path(), [48, 48, 64]);
    let store = dir.path().join("s.zarr");
    ingest(&segy, &store, 16);
    ok(&seisocc(&[
        "occlusion",
        store.to_str().unwrap(),
        "--radius",
        "4",
        "--name",
        "full",
    ]));
    // Inlines 100..=105 are indices 0..=5 (first inline 100, step 1): bricks i=0; crosslines
    // 300+20..=300+40 → indices 20..=40: bricks j=1,2; time: all.
    let g: Value = Store::open_any(&store).unwrap().root_attributes().unwrap()["geometry"].clone();
    let il0 = g["inlines"]["first"].as_i64().unwrap();
    let xl0 = g["crosslines"]["first"].as_i64().unwrap();
    let region = format!("{}:{},{}:{},", il0, il0 + 5, xl0 + 20, xl0 + 40);
    let out = ok(&seisocc(&[
        "occlusion",
        store.to_str().unwrap(),
        "--radius",
        "4",
        "--name",
        "part",
        "--region",
        &region,
        "--json",
    ]));
    let summary: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["columns"], 2);
    let s = Store::open_any(&store).unwrap();
    let part = s.volume("part").unwrap();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..4 {
                let want = i == 0 && (1..=2).contains(&j);
                assert_eq!(
                    part.is_stored(0, [i, j, k]).unwrap(),
                    want,
                    "brick {i},{j},{k}"
                );
            }
        }
    }
    let a = read(&store, "part", 0);
    let b = read(&store, "full", 0);
    assert_same_bits(
        &a.slice(s![0..16, 16..48, ..]).to_owned(),
        &b.slice(s![0..16, 16..48, ..]).to_owned(),
        "region values",
    );
    assert!(part.attributes()["occlusion"]["region"]["lo"] == serde_json::json!([0, 20, 0]));
}

#[test]
fn a_coarse_level_equals_computing_on_that_level() {
    let dir = tempfile::tempdir().unwrap();
    let segy = survey_with_hole(dir.path(), [60, 44, 80]);
    let store = dir.path().join("s.zarr");
    ingest(&segy, &store, 16);
    let mut j = job(
        Mask::new(MaskShape::Box, [8, 8, 4]),
        BoundaryMode::Zero,
        1 << 30,
    );
    j.level = 1;
    let summary = run(&store, &j, &|_| {}).unwrap();
    assert_eq!(summary.radii, [4, 4, 2]);
    let got = read(&store, "occlusion", 1);
    assert_same_bits(&got, &reference(&store, &j), "level 1");
    let s = Store::open_any(&store).unwrap();
    let v = s.volume("occlusion").unwrap();
    assert!(
        !v.is_stored(0, [0, 0, 0]).unwrap(),
        "level 0 is not computed"
    );
    assert_eq!(v.attributes()["base_level"], 1);
}

#[test]
fn bad_input_exits_2_and_keeps_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let segy = survey_with_hole(dir.path(), [30, 30, 20]);
    let store = dir.path().join("s.zarr");
    ingest(&segy, &store, 16);
    let st = store.to_str().unwrap();
    ok(&seisocc(&["occlusion", st, "--radius", "2"]));
    let before = read(&store, "occlusion", 0);
    // Each bad request: the command's arguments after `occlusion STORE`; all but the first two
    // also give `--radius 2 --name x`.
    let bad: [&[&str]; 8] = [
        &[],
        &["--radius", "2"],
        &["--mapping", "truncated:0.9,0.1"],
        &["--mask", "sphere", "--algorithm", "cached"],
        &["--level", "9"],
        &["--region", "5000:6000"],
        &["--mapping", "lut:/nonexistent.csv"],
        &["--input", "nothing"],
    ];
    for (n, extra) in bad.into_iter().enumerate() {
        let mut args = vec!["occlusion", st];
        if n >= 2 {
            args.extend(["--radius", "2", "--name", "x"]);
        }
        args.extend(extra);
        let o = seisocc(&args);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("error"), "{args:?}: {err}");
    }
    assert_same_bits(
        &read(&store, "occlusion", 0),
        &before,
        "the first result is intact",
    );
    let o = seisocc(&["occlusion", "/nonexistent.zarr", "--radius", "2"]);
    assert_ne!(o.status.code(), Some(0));
}
