//! Adaptive mapping selection on the spheres survey (thesis Fig. 8.12): two spheres of equal
//! intensity, one inside a low and one inside a high cube, in noise. For the spheres' interval
//! the chosen mapping must separate the two spheres' voxels along the occlusion axis, and for
//! the high cube's interval the cube's voxels from the noise of the same intensities (measured
//! on the occlusion `seisocc occlusion` computes with each winner, against the last-ranked
//! mapping); the two structures choose different mappings; the ranking is the same for two
//! brick sizes; `--mapping auto` takes the winner.

mod common;

use std::path::{Path, PathBuf};

use common::{os, seisocc, seisocc_ok};
use serde_json::Value;

use bricks::Store;

const N: usize = 96;

fn spheres(dir: &Path, brick: &str) -> PathBuf {
    let zarr = dir.join(format!("s{brick}.zarr"));
    common::synth_store("spheres", "96,96,96", &dir.join("s.sgy"), &zarr, brick)
}

fn select(zarr: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        os("select-mapping"),
        zarr.as_os_str(),
        os("--radius"),
        os("12"),
        os("--sample"),
        os("4000"),
        os("--json"),
    ];
    if !extra.contains(&"--interval") {
        args.extend([os("--interval"), os("0.5:0.66")]);
    }
    args.extend(extra.iter().map(|s| os(s)));
    let o = seisocc().args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Voxel p relative to the centre of the structures about inline `cx` (as `synth spheres`
/// draws them), and their half size.
fn offset(p: [usize; 3], cx: f64) -> ([f64; 3], f64) {
    let n = N as f64;
    let d = [
        p[0] as f64 - cx,
        p[1] as f64 - 0.5 * n,
        p[2] as f64 - 0.5 * n,
    ];
    (d, 0.2 * n)
}

/// Whether voxel (i, j, k) is in the sphere about inline `cx` (as `synth spheres` draws it).
fn in_sphere(p: [usize; 3], cx: f64) -> bool {
    let (d, half) = offset(p, cx);
    d.iter().map(|x| x * x).sum::<f64>() <= (0.6 * half).powi(2)
}

/// Whether voxel p is in the cube about inline `cx` (as `synth spheres` draws it).
fn in_cube(p: [usize; 3], cx: f64) -> bool {
    let (d, half) = offset(p, cx);
    d.iter().all(|x| x.abs() <= half)
}

/// Which of two sets of voxels a voxel is in (0, 1), if either.
type Classes = fn([usize; 3]) -> Option<usize>;

/// The two spheres.
fn spheres_ab(p: [usize; 3]) -> Option<usize> {
    let n = N as f64;
    if in_sphere(p, 0.28 * n) {
        Some(0)
    } else if in_sphere(p, 0.72 * n) {
        Some(1)
    } else {
        None
    }
}

/// The high cube (without its sphere), and the noise outside both cubes.
fn cube_and_noise(p: [usize; 3]) -> Option<usize> {
    let n = N as f64;
    if in_cube(p, 0.72 * n) && !in_sphere(p, 0.72 * n) {
        Some(0)
    } else if !in_cube(p, 0.28 * n) && !in_cube(p, 0.72 * n) {
        Some(1)
    } else {
        None
    }
}

/// |mean_A − mean_B| / pooled σ of the occlusion of two classes of voxels whose normalised
/// intensity lies in [lo, hi], for occlusion computed with `mapping`.
fn separation(
    zarr: &Path,
    mapping: &str,
    name: &str,
    (lo, hi): (f64, f64),
    classes: Classes,
) -> f64 {
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("12"),
        os("--mapping"),
        os(mapping),
        os("--boundary"),
        os("normalized"),
        os("--name"),
        os(name),
    ]);
    let store = Store::open_any(zarr).unwrap();
    let amp = store
        .volume("amplitude")
        .unwrap()
        .read_region(0, [0; 3], [N; 3])
        .unwrap();
    let occ = store
        .volume(name)
        .unwrap()
        .read_region(0, [0; 3], [N; 3])
        .unwrap();
    let range = store.volume(name).unwrap().attributes()["occlusion"]["range"].clone();
    let (a0, a1) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for ((i, j, k), v) in amp.indexed_iter() {
        let s = (*v as f64 - a0) / (a1 - a0);
        if !(lo..=hi).contains(&s) {
            continue;
        }
        let o = occ[[i, j, k]] as f64;
        match classes([i, j, k]) {
            Some(0) => a.push(o),
            Some(_) => b.push(o),
            None => {}
        }
    }
    assert!(a.len() > 500 && b.len() > 500, "{} {}", a.len(), b.len());
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (
            m,
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64,
        )
    };
    let ((ma, va), (mb, vb)) = (stats(&a), stats(&b));
    (ma - mb).abs() / ((va + vb) / 2.0).sqrt()
}

fn ranking(v: &Value) -> Vec<(String, f64)> {
    v["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["mapping"].as_str().unwrap().to_string(),
                r["score"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_chosen_mapping_separates_the_spheres_and_the_ranking_ignores_brick_size() {
    let dir = tempfile::tempdir().unwrap();
    let z16 = spheres(dir.path(), "16");
    let z32 = spheres(dir.path(), "32");
    let a = select(&z16, &[]);
    let b = select(&z32, &[]);
    // The same samples and histograms whatever the bricks: the same ranking, score for score.
    assert_eq!(ranking(&a), ranking(&b));
    assert_eq!(a["samples"], 4000);
    // Every candidate is ranked, best first, and the winner is the first.
    let r = ranking(&a);
    assert!(r.len() >= 16, "{r:?}");
    assert!(r.windows(2).all(|w| w[0].1 >= w[1].1));
    assert_eq!(a["winner"].as_str().unwrap(), r[0].0);
    for family in ["linear", "truncated", "seismic ramp c8", "seismic ramp s7"] {
        assert!(
            a["ranking"]
                .as_array()
                .unwrap()
                .iter()
                .any(|c| c["family"] == family),
            "{family} missing"
        );
    }
    // Deterministic: again, the same.
    assert_eq!(ranking(&select(&z16, &[])), r);
    // Thumbnails, one per candidate.
    let thumbs = a["thumbnails"].as_array().unwrap();
    assert_eq!(thumbs.len(), r.len());
    assert!(thumbs
        .iter()
        .all(|t| Path::new(t.as_str().unwrap()).exists()));

    // The winner separates the two spheres along occlusion; the last-ranked mapping does not.
    let interval = (0.5, 0.66);
    let best = separation(&z16, &r[0].0, "best", interval, spheres_ab);
    let worst = separation(&z16, &r[r.len() - 1].0, "worst", interval, spheres_ab);
    eprintln!(
        "winner {} separation {best:.2}; last {} {worst:.2}",
        r[0].0,
        r[r.len() - 1].0
    );
    assert!(
        best > 5.0,
        "the winner {} separates the spheres by {best:.2} σ",
        r[0].0
    );
    assert!(best > 3.0 * worst, "{best} vs {worst}");

    // The other structure, the high cube, needs another mapping: for its interval the winner
    // separates the cube's voxels from the noise of the same intensities better than the last.
    let cube = (0.75, 0.92);
    let c = ranking(&select(&z16, &["--interval", "0.75:0.92"]));
    assert_ne!(
        c[0].0, r[0].0,
        "the spheres and the cube chose the same mapping"
    );
    let best_c = separation(&z16, &c[0].0, "best_cube", cube, cube_and_noise);
    let worst_c = separation(&z16, &c[c.len() - 1].0, "worst_cube", cube, cube_and_noise);
    eprintln!(
        "cube: winner {} {best_c:.2}; last {} {worst_c:.2}",
        c[0].0,
        c[c.len() - 1].0
    );
    assert!(best_c > 4.0 && best_c > worst_c, "{best_c} vs {worst_c}");

    // `seisocc occlusion --mapping auto` computes with the winner.
    seisocc_ok(&[
        os("occlusion"),
        z16.as_os_str(),
        os("--radius"),
        os("12"),
        os("--mapping"),
        os("auto"),
        os("--auto-interval"),
        os("0.5:0.66"),
        os("--name"),
        os("auto"),
    ]);
    let store = Store::open_any(&z16).unwrap();
    let rec = store.volume("auto").unwrap().attributes()["occlusion"].clone();
    // (Its default sample is larger: the winner is the same on this survey.)
    assert_eq!(rec["mapping"].as_str().unwrap(), r[0].0, "{rec}");
}

#[test]
fn bad_requests_exit_2_naming_the_option() {
    let dir = tempfile::tempdir().unwrap();
    let z = spheres(dir.path(), "32");
    for (args, needle) in [
        (vec!["--interval", "0.7:0.2"], "interval"),
        (vec!["--bins", "1"], "--bins"),
        (vec!["--level", "9"], "--level"),
        (vec!["--intensity-weight=-1"], "intensity-weight"),
    ] {
        let mut all = vec![os("select-mapping"), z.as_os_str()];
        all.extend(args.iter().map(|s| os(s)));
        let o = seisocc().args(&all).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
