//! Bilateral (edge-preserving) occlusion: the f64 brute force against the definition, the fast
//! kernels (levels for every mask; the histogram sweep for boxes) against the brute force
//! (within 1e-3 with their defaults) on the hard cases for every mask, mapping and both
//! boundaries, bricking without a changed bit, a range so wide it is the plain mask, and the
//! store command (CPU and GPU, recorded parameters, refusals).

mod common;
#[path = "common/occlusion.rs"]
mod occ;

use ndarray::{s, Array3};
use occ::*;
use seisocc::occlusion::{occlusion_into, Algorithm, BoundaryMode, Params, Tile};

/// The fast kernel's stated error with its default levels.
const LEVELS_TOLERANCE: f64 = 1e-3;

fn bilateral(p: &Params, sigma: f64) -> Params {
    let mut p = p.clone();
    p.mask.range_sigma = Some(sigma);
    p
}

/// O(x) by the definition: Σ w_s w_r M / Σ w_s w_r over valid neighbours (`zero`: invalid ones
/// add w_s to the divisor).
fn definition(v: &Array3<f32>, p: &Params, x: [usize; 3]) -> f64 {
    let sigma = p.mask.range_sigma.unwrap();
    if !v[x].is_finite() {
        return f64::NAN;
    }
    let norm = |a: f32| p.norm.apply(a as f64);
    let t = norm(v[x]);
    let r = p.mask.radii.map(|r| r as isize);
    let (mut num, mut den) = (0.0, 0.0);
    for dx in -r[0]..=r[0] {
        for dy in -r[1]..=r[1] {
            for dz in -r[2]..=r[2] {
                let (wn, wd) = p.mask.weights([dx, dy, dz]);
                if wd == 0.0 {
                    continue;
                }
                let y = [x[0] as isize + dx, x[1] as isize + dy, x[2] as isize + dz];
                let inside = (0..3).all(|a| y[a] >= 0 && y[a] < v.shape()[a] as isize);
                let a = if inside {
                    v[y.map(|c| c as usize)]
                } else {
                    f32::NAN
                };
                if a.is_finite() {
                    let s = norm(a);
                    let w = (-(s - t) * (s - t) / (2.0 * sigma * sigma)).exp();
                    num += wn * w * visibility(p, a);
                    den += wd * w;
                } else if p.boundary == BoundaryMode::Zero {
                    den += wd;
                }
            }
        }
    }
    num / den
}

fn hard_cases() -> Vec<(&'static str, Array3<f32>)> {
    let mut holes = random_volume([22, 19, 26], 91);
    drop_traces(&mut holes, &[(0, 0), (7, 9), (7, 10), (21, 18)]);
    holes.slice_mut(s![10..14, 5..9, 10..16]).fill(f32::NAN);
    holes[[3, 3, 3]] = f32::INFINITY;
    // A step edge: two halves 0.2 apart in normalised intensity, with noise.
    let mut step = random_volume([16, 16, 20], 92).mapv(|a| 0.1 * a);
    step.slice_mut(s![8.., .., ..]).mapv_inplace(|a| a + 0.4);
    vec![
        ("random with holes", holes),
        ("step edge", step),
        ("constant", Array3::from_elem([12, 12, 12], 0.25)),
        ("1x1xN", random_volume([1, 1, 50], 93)),
        ("Nx1x1", random_volume([40, 1, 1], 94)),
    ]
}

fn masks() -> Vec<(&'static str, Params)> {
    vec![
        ("box", params(boxm([3, 2, 4]), -1.0, 1.0)),
        ("sphere", params(ellipsoid([3, 3, 3]), -1.0, 1.0)),
        ("gauss", params(gauss([3, 3, 3], 1.5), -1.0, 1.0)),
        (
            "distance",
            with_distance(params(boxm([2, 2, 2]), -1.0, 1.0), "distance:1.5"),
        ),
    ]
}

#[test]
fn the_brute_force_is_the_definition() {
    for (name, v) in hard_cases() {
        for (mask, template) in masks() {
            for b in BOUNDARIES {
                let p = with(&bilateral(&template, 0.1), b, Algorithm::Brute);
                let o = occ(&v, &p);
                let n = v.shape().to_vec();
                for x in [
                    [0, 0, 0],
                    [n[0] / 2, n[1] / 2, n[2] / 2],
                    [n[0] - 1, n[1] - 1, n[2] - 1],
                    [n[0] / 3, 0, n[2] - 1],
                ] {
                    let (want, got) = (definition(&v, &p, x), o[x] as f64);
                    assert!(
                        (want.is_nan() && got.is_nan()) || (got - want).abs() <= 1e-6,
                        "{name} {mask} {b:?} at {x:?}: brute {got:e}, definition {want:e}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_range_wider_than_the_data_is_the_plain_mask() {
    let v = random_volume([20, 18, 24], 95);
    for (mask, template) in masks() {
        for b in BOUNDARIES {
            let plain = occ(&v, &with(&template, b, Algorithm::Auto));
            for alg in [Algorithm::Brute, Algorithm::Auto] {
                let wide = occ(&v, &with(&bilateral(&template, 1e4), b, alg));
                assert_close(&wide, &plain, 1e-6, &format!("{mask} {b:?} {alg:?}"));
            }
        }
    }
}

/// The worst |fast − brute| per σr over the hard cases, `masks` and both boundaries, each
/// within the stated tolerance; `kernel` picks the fast kernel for each `auto` request.
fn worst_against_brute(
    masks: &[(String, Params)],
    kernel: impl Fn(&Params, f64) -> Algorithm,
) -> Vec<(f64, f64)> {
    let mut worst = Vec::new();
    for sigma in [0.05, 0.1, 0.3] {
        let mut w_sigma = 0f64;
        for (name, v) in hard_cases() {
            for (mask, template) in masks {
                for b in BOUNDARIES {
                    let p = bilateral(template, sigma);
                    let auto = with(&p, b, Algorithm::Auto);
                    let brute = occ(&v, &with(&p, b, Algorithm::Brute));
                    let fast = occ(&v, &with(&p, b, kernel(&auto, sigma)));
                    assert_in_unit_range(&fast, name);
                    let what = format!("{name} {mask} {b:?} σr {sigma}");
                    w_sigma =
                        w_sigma.max(assert_close(&fast, &brute, LEVELS_TOLERANCE, &what).diff);
                }
            }
        }
        worst.push((sigma, w_sigma));
    }
    worst
}

#[test]
fn the_level_kernel_is_within_its_tolerance_of_the_brute_force() {
    // Every mask (boxes too, as the GPU takes them) by levels at auto's default.
    let masks: Vec<(String, Params)> = masks()
        .into_iter()
        .map(|(n, p)| (n.to_string(), p))
        .collect();
    let worst = worst_against_brute(&masks, |_, sigma| {
        Algorithm::Levels(seisocc::occlusion::params::default_levels(sigma))
    });
    eprintln!("bilateral levels (default B) vs brute: max error by σr {worst:?}");
}

/// `p` over `v` brick by brick (bricks of `step`, the last ones cut), each from the whole
/// volume's tile.
fn by_bricks(v: &Array3<f32>, p: &Params, step: [usize; 3]) -> Array3<f32> {
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let mut tiled = Array3::from_elem(n, -1.0f32);
    let tile = Tile {
        data: v.view(),
        origin: [0; 3],
        volume: n,
    };
    for x0 in (0..n[0]).step_by(step[0]) {
        for y0 in (0..n[1]).step_by(step[1]) {
            for z0 in (0..n[2]).step_by(step[2]) {
                let e = [0, 1, 2].map(|a| ([x0, y0, z0][a] + step[a]).min(n[a]));
                let out = tiled.slice_mut(s![x0..e[0], y0..e[1], z0..e[2]]);
                occlusion_into(&tile, p, [x0, y0, z0], out, 1).unwrap();
            }
        }
    }
    tiled
}

/// Box masks for the histogram sweep: a flat axis, an uneven box, and a wide one, each with
/// the linear mapping (H lanes only) and a truncated one (H and G lanes).
fn histogram_masks() -> Vec<(String, Params)> {
    let mut out = Vec::new();
    for r in [[0, 2, 3], [3, 2, 4], [4, 4, 4]] {
        let p = params(boxm(r), -1.0, 1.0);
        out.push((format!("box {r:?} linear"), p.clone()));
        out.push((
            format!("box {r:?} truncated"),
            with_distance(p, "truncated:0.3,0.85"),
        ));
    }
    out
}

#[test]
fn the_histogram_kernel_is_within_its_tolerance_of_the_brute_force() {
    let worst = worst_against_brute(&histogram_masks(), |p, sigma| {
        let bins = seisocc::occlusion::params::default_bins(sigma);
        assert_eq!(p.resolved_algorithm(), Ok(Algorithm::Histogram(bins)));
        Algorithm::Auto
    });
    eprintln!("bilateral histogram (default B) vs brute: max error by σr {worst:?}");
}

#[test]
fn the_histogram_kernel_keeps_its_bits_across_bricks_and_refuses_what_it_cannot_sum() {
    let mut v = random_volume([30, 26, 34], 98);
    drop_traces(&mut v, &[(4, 4), (20, 11)]);
    v[[9, 9, 9]] = f32::NAN;
    for (mask, template) in histogram_masks() {
        for b in BOUNDARIES {
            let p = with(&bilateral(&template, 0.12), b, Algorithm::Histogram(13));
            let whole = occ(&v, &p);
            let tiled = by_bricks(&v, &p, [11, 9, 16]);
            if let Some(d) = first_difference(&tiled, &whole) {
                panic!("{mask} {b:?}: tiles differ from the whole volume: {d}");
            }
        }
    }
    // Not a box, a distance weight, too many bins, or a box its fixed point cannot hold.
    let refused = [
        bilateral(&params(ellipsoid([2, 2, 2]), -1.0, 1.0), 0.1),
        with_distance(
            bilateral(&params(boxm([2, 2, 2]), -1.0, 1.0), 0.1),
            "distance:1.5",
        ),
        bilateral(&params(boxm([23, 23, 23]), -1.0, 1.0), 0.1),
    ];
    for p in refused {
        let p = with(&p, BoundaryMode::Normalized, Algorithm::Histogram(16));
        let e = p.resolved_algorithm().expect_err("refused").to_string();
        assert!(e.contains("histogram kernel takes a box"), "{e}");
    }
    let p = with(
        &bilateral(&params(boxm([2, 2, 2]), -1.0, 1.0), 0.1),
        BoundaryMode::Normalized,
        Algorithm::Histogram(257),
    );
    assert!(p.resolved_algorithm().is_err());
    // Auto takes the level kernel where the histogram cannot run, and the GPU always does.
    let wide = with(
        &bilateral(&params(boxm([23, 23, 23]), -1.0, 1.0), 0.1),
        BoundaryMode::Normalized,
        Algorithm::Auto,
    );
    let levels = seisocc::occlusion::params::default_levels(0.1);
    assert_eq!(wide.resolved_algorithm(), Ok(Algorithm::Levels(levels)));
    let boxed = with(
        &bilateral(&params(boxm([3, 3, 3]), -1.0, 1.0), 0.1),
        BoundaryMode::Normalized,
        Algorithm::Auto,
    );
    assert!(matches!(
        boxed.resolved_algorithm(),
        Ok(Algorithm::Histogram(_))
    ));
    assert_eq!(
        boxed.on_gpu().resolved_algorithm(),
        Ok(Algorithm::Levels(levels))
    );
}

#[test]
fn more_levels_are_more_accurate() {
    let (_, v) = hard_cases().swap_remove(0);
    let p = bilateral(&params(boxm([2, 2, 2]), -1.0, 1.0), 0.08);
    let brute = occ(&v, &with(&p, BoundaryMode::Normalized, Algorithm::Brute));
    let errors: Vec<f64> = [4, 8, 16, 32, 64]
        .map(|b| {
            let fast = occ(
                &v,
                &with(&p, BoundaryMode::Normalized, Algorithm::Levels(b)),
            );
            max_abs_diff(&fast, &brute).unwrap().diff
        })
        .to_vec();
    eprintln!("levels 4..64 at σr 0.08: {errors:?}");
    assert!(errors.windows(2).all(|e| e[1] <= e[0] * 1.01), "{errors:?}");
    assert!(errors[4] < 5e-5, "{errors:?}");
}

#[test]
fn bricking_does_not_change_a_bit() {
    let mut v = random_volume([30, 26, 34], 96);
    drop_traces(&mut v, &[(4, 4), (20, 11)]);
    let n = [30, 26, 34];
    for (mask, template) in masks() {
        for b in BOUNDARIES {
            let p = with(&bilateral(&template, 0.1), b, Algorithm::Auto);
            let whole = occ(&v, &p);
            let tiled = by_bricks(&v, &p, [16, n[1], 16]);
            let same = whole
                .iter()
                .zip(tiled.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{mask} {b:?}: tiles differ from the whole volume");
        }
    }
}

#[test]
fn seisocc_occlusion_stores_the_bilateral_volume_and_refuses_bad_requests() {
    let dir = tempfile::tempdir().unwrap();
    let (sgy, zarr) = (dir.path().join("s.sgy"), dir.path().join("s.zarr"));
    common::synth_store("spheres", "40,36,60", &sgy, &zarr, "16");
    let run = |args: &[&str]| common::seisocc().args(args).output().unwrap();
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let o = run(&[
        "occlusion",
        &path(&zarr),
        "--mask",
        "sphere",
        "--radius",
        "3",
        "--range-sigma",
        "0.1",
        "--boundary",
        "normalized",
        "--name",
        "bil",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let store = bricks::Store::open_any(&zarr).unwrap();
    let volume = store.volume("bil").unwrap();
    let record = volume.attributes()["occlusion"].clone();
    assert_eq!(record["algorithm"], "levels", "{record}");
    assert_eq!(record["mask"]["range_sigma"], 0.1, "{record}");
    let levels = record["range_levels"].as_u64().unwrap() as usize;
    assert_eq!(levels, seisocc::occlusion::params::default_levels(0.1));
    // The stored volume, brick by brick, is the whole volume's bits.
    let dims = [40, 36, 60];
    let amp = store
        .volume("amplitude")
        .unwrap()
        .read_region(0, [0; 3], dims)
        .unwrap();
    let (lo, hi) = (
        record["range"][0].as_f64().unwrap(),
        record["range"][1].as_f64().unwrap(),
    );
    let mut p = with(
        &params(ellipsoid([3, 3, 3]), lo, hi),
        BoundaryMode::Normalized,
        Algorithm::Auto,
    );
    p.mask.range_sigma = Some(0.1);
    let want = occ(&amp, &p);
    let got = volume.read_region(0, [0; 3], dims).unwrap();
    assert!(
        want.iter()
            .zip(got.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "the stored bilateral volume differs from the whole volume's"
    );
    for (args, says) in [
        (&["--range-sigma", "0"][..], "σr > 0"),
        (
            &["--range-sigma", "0.1", "--range-levels", "2"][..],
            "4 to 4096",
        ),
        (&["--range-levels", "8"][..], "--range-sigma"),
        (
            &["--range-sigma", "0.1", "--algorithm", "cached"][..],
            "bilateral",
        ),
    ] {
        let z = path(&zarr);
        let mut a = vec!["occlusion", &z, "--radius", "2", "--name", "bad"];
        a.extend_from_slice(args);
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!store.exists("bad"), "a refused request left a volume");
}
