//! Accuracy and numerical stability of the occlusion kernels on hard inputs: every fast kernel
//! that applies (Auto, Separable or Columns, Cached Integer) against the f64 brute force,
//! within 1e-6 and with identical NaN positions, under both boundaries; exactness where the
//! kernels promise it; every mask and mapping on random data; and the measured drift of the
//! thesis's f32 accumulator (printed: `cargo test --test occlusion_hard_cases -- --nocapture`).

#[path = "common/occlusion.rs"]
mod occ;

use ndarray::Array3;
use occ::*;
use seisocc::occlusion::{Accumulator, Algorithm, BoundaryMode, Mapping, Params};

// ---- the hard volumes (shared by the per-case tests and the f32 accumulator table) ----------

fn constant(c: f32) -> Array3<f32> {
    Array3::from_elem([12, 10, 14], c)
}

/// 1e6 + N(0, 1), and its min..max.
fn offset_noise() -> (Array3<f32>, f64, f64) {
    let v = volume_from([16, 15, 14], 2, |r, _| (1e6 + r.normal()) as f32);
    let (lo, hi) = finite_range(&v);
    (v, lo, hi)
}

fn checkerboard() -> Array3<f32> {
    volume_from([13, 12, 11], 0, |_, [i, j, k]| {
        if (i + j + k) % 2 == 0 {
            3e38
        } else {
            -3e38
        }
    })
}

/// Zeros with 1e30 at a corner, an edge, a face and inside, two of them adjacent.
fn spikes() -> Array3<f32> {
    let mut v = Array3::zeros([20, 18, 16]);
    for x in [
        [0, 0, 0],
        [19, 5, 15],
        [10, 17, 3],
        [9, 9, 8],
        [9, 9, 9],
        [4, 12, 7],
    ] {
        v[x] = 1e30;
    }
    v
}

/// A long axis: 1e3 + N(0, 1) with a slow trend, so long running sums see large and small terms.
fn long_axis(shape: [usize; 3], seed: u64) -> Array3<f32> {
    volume_from(shape, seed, |r, [i, j, k]| {
        (1e3 + r.normal() + 50.0 * ((i + j + k) as f64 / 700.0).sin()) as f32
    })
}

/// A random volume with a 3×3×3 NaN block, ±Inf voxels (a corner among them) and a NaN corner.
fn nan_inf_islands() -> Array3<f32> {
    let mut v = random_volume([16, 16, 16], 9);
    v.slice_mut(ndarray::s![6..9, 6..9, 6..9]).fill(f32::NAN);
    for (x, a) in [
        ([0, 0, 0], f32::INFINITY),
        ([15, 3, 7], f32::INFINITY),
        ([10, 12, 1], f32::NEG_INFINITY),
        ([9, 6, 6], f32::NEG_INFINITY), // touching the block
        ([15, 15, 15], f32::NAN),
    ] {
        v[x] = a;
    }
    v
}

fn denormals() -> Array3<f32> {
    let values = [0.0, 1e-40, 1e-45, 3e-39, 5e-39, f32::MIN_POSITIVE, 1e-38];
    volume_from([14, 13, 12], 10, |r, _| values[r.below(values.len())])
}

/// Missing traces: corners, a cluster, a whole inline and a whole crossline.
fn missing_traces() -> Array3<f32> {
    let mut v = random_volume([14, 12, 20], 11);
    let mut holes = vec![(0, 0), (13, 11), (0, 11), (5, 5), (5, 6), (6, 5), (6, 6)];
    holes.extend((0..12).map(|j| (9, j)));
    holes.extend((0..14).map(|i| (i, 3)));
    drop_traces(&mut v, &holes);
    v
}

/// The box-mask template of every case, for the f32 accumulator table.
fn box_cases() -> Vec<(&'static str, Array3<f32>, Params)> {
    let (noise, lo, hi) = offset_noise();
    vec![
        (
            "constant 1e6",
            constant(1e6),
            params(boxm([2, 1, 3]), -10.0, 2e6),
        ),
        (
            "constant -3.7",
            constant(-3.7),
            params(boxm([2, 1, 3]), -10.0, 2e6),
        ),
        ("1e6 + N(0,1)", noise, params(boxm([2, 2, 2]), lo, hi)),
        (
            "checkerboard ±3e38",
            checkerboard(),
            params(boxm([2, 1, 3]), -3e38, 3e38),
        ),
        ("spikes 1e30", spikes(), params(boxm([3, 3, 3]), 0.0, 1e30)),
        (
            "3x3x6000 r=[1,1,50]",
            long_axis([3, 3, 6000], 5),
            params(boxm([1, 1, 50]), 900.0, 1100.0),
        ),
        (
            "6000x3x3 r=[50,1,1]",
            long_axis([6000, 3, 3], 6),
            params(boxm([50, 1, 1]), 900.0, 1100.0),
        ),
        (
            "5x4x3 r=9",
            random_volume([5, 4, 3], 7),
            params(boxm([9, 9, 9]), -1.0, 1.0),
        ),
        (
            "r=0",
            random_volume([9, 8, 7], 8),
            params(boxm([0, 0, 0]), -1.0, 1.0),
        ),
        (
            "1x1x300",
            random_volume([1, 1, 300], 12),
            params(boxm([2, 2, 7]), -1.0, 1.0),
        ),
        (
            "300x1x1",
            random_volume([300, 1, 1], 13),
            params(boxm([7, 2, 2]), -1.0, 1.0),
        ),
        (
            "NaN/Inf islands",
            nan_inf_islands(),
            params(boxm([2, 2, 2]), -1.0, 1.0),
        ),
        (
            "denormals",
            denormals(),
            params(boxm([2, 3, 1]), 0.0, 1e-38),
        ),
        (
            "missing traces",
            missing_traces(),
            params(boxm([2, 2, 3]), -1.0, 1.0),
        ),
    ]
}

// ---- exactness ------------------------------------------------------------------------------

/// Where a constant volume `c` is not exactly M(S(c)) (Normalized: everywhere; Zero: in the
/// interior): exact kernels must hit it bit for bit, the brute force within 1e-12. Also runs
/// every fast kernel against the brute force.
fn constant_failures(c: f32, lo: f64, hi: f64) -> Vec<String> {
    let v = constant(c);
    let mut failures = Vec::new();
    for mask in [boxm([2, 1, 3]), ellipsoid([2, 2, 2]), gauss([2, 2, 2], 1.2)] {
        let p = params(mask, lo, hi);
        let what = format!("constant {c:e}, range {lo:e}..{hi:e}, {:?}", mask.shape);
        check_both_boundaries(&v, &p, &what);
        let m = visibility(&p, c) as f32;
        for b in BOUNDARIES {
            let region = |x| b == BoundaryMode::Normalized || interior(v.shape(), mask.radii, x);
            let brute = occ(&v, &with(&p, b, Algorithm::Brute));
            let label = format!("{what}, {b:?} Brute");
            failures.extend(mismatches(&brute, |_| m, 1e-12, region, &label));
            for alg in exact_algorithms(&p) {
                let o = occ(&v, &with(&p, b, alg));
                let label = format!("{what}, {b:?} {alg:?}");
                failures.extend(mismatches(&o, |_| m, 0.0, region, &label));
            }
        }
    }
    failures
}

/// Where O ≠ M(S) bit for bit at radius 0, for every kernel (and the fast ones against brute).
fn radius_zero_failures(v: &Array3<f32>, lo: f64, hi: f64, tol: f64) -> Vec<String> {
    let mut failures = Vec::new();
    for mask in [boxm([0, 0, 0]), ellipsoid([0, 0, 0]), gauss([0, 0, 0], 1.0)] {
        let p = params(mask, lo, hi);
        let what = format!("r=0 {:?}, range {lo:e}..{hi:e}", mask.shape);
        check_both_boundaries(v, &p, &what);
        for b in BOUNDARIES {
            for alg in fast_algorithms(&p).into_iter().chain([Algorithm::Brute]) {
                let o = occ(v, &with(&p, b, alg));
                let label = format!("{what}, {b:?} {alg:?}");
                let want = |x: [usize; 3]| visibility(&p, v[x]) as f32;
                failures.extend(mismatches(&o, want, tol, |_| true, &label));
            }
        }
    }
    failures
}

fn assert_none(failures: Vec<String>) {
    assert!(failures.is_empty(), "not exact:\n{}", failures.join("\n"));
}

#[test]
fn case01_constant_volume_is_exact() {
    // The degenerate range is the f32 constant itself (the f64 literal −3.7 lies above it).
    // M = 0.5000025 (1e6) survives the 2^-32 fixed point as an f32; M = 3.15e-6 does not
    // (the ignored test below).
    for (c, lo, hi) in [
        (1e6f32, -10.0, 2e6),
        (1e6, 1e6, 1e6),
        (-3.7, -3.7f32 as f64, -3.7f32 as f64),
    ] {
        assert_none(constant_failures(c, lo, hi));
    }
}

/// A small M(S) (3.15e-6): the exact kernels' fixed point is 2^-(52 − ⌈log2 mask⌉) (2^-45 for
/// these masks), fine enough that the constant comes back as its own f32.
#[test]
fn case01_small_constant_is_exact() {
    assert_none(constant_failures(-3.7, -10.0, 2e6));
}

#[test]
fn case07_radius_zero_is_the_mapped_volume_exactly() {
    // Uniform amplitudes in [−1, 1] map to S = (a + 1)/2 ∈ [0, 1], mostly ≥ 2^-8, where the f32
    // grid (≥ 2^-32) is no finer than the kernels' fixed point 2^-32: the rounding cannot move
    // the f32 (bar ties); small M(S) can (the ignored test below).
    assert_none(radius_zero_failures(
        &random_volume([32, 32, 32], 8),
        -1.0,
        1.0,
        0.0,
    ));
}

/// M(S) spread over 1e-9..1 with r = 0: the fixed point is 2^-52, so a value is off by at most
/// half of that (1.1e-16) before its rounding to f32: the documented bound of the exact kernels
/// (`occlusion::prepare`), far inside 1e-6, and exact for every M ≥ 2^-29.
#[test]
fn case07_radius_zero_small_visibility_is_within_the_fixed_point_quantum() {
    let v = volume_from([16, 16, 16], 18, |r, _| {
        10f64.powf(-9.0 * r.uniform()) as f32
    });
    assert_none(radius_zero_failures(
        &v,
        0.0,
        1.0,
        2f64.powi(-53) + 2f64.powi(-52),
    ));
}

// ---- the hard cases against the brute force -------------------------------------------------

#[test]
fn case02_large_offset_with_tiny_noise() {
    let (v, lo, hi) = offset_noise();
    assert!(hi - lo > 4.0 && hi - lo < 20.0, "range {lo}..{hi}");
    for mask in [
        boxm([2, 2, 2]),
        boxm([1, 3, 2]),
        ellipsoid([3, 3, 2]),
        gauss([2, 3, 2], 1.5),
    ] {
        check_both_boundaries(&v, &params(mask, lo, hi), &format!("1e6+noise {mask:?}"));
    }
}

#[test]
fn case03_alternating_plus_minus_3e38() {
    let v = checkerboard();
    for mask in [
        boxm([1, 1, 1]),
        boxm([2, 1, 3]),
        ellipsoid([2, 2, 2]),
        gauss([1, 2, 1], 0.8),
    ] {
        let p = params(mask, -3e38, 3e38);
        check_both_boundaries(&v, &p, &format!("±3e38 {mask:?}"));
    }
    // A unit box on a checkerboard, exactly.
    let p = params(boxm([1, 1, 1]), -3e38, 3e38);
    let o = occ(&v, &with(&p, BoundaryMode::Zero, Algorithm::Separable));
    // Ones sit where the parity of i + j + k is even: 13 of the 27 offsets share the centre's
    // parity, 14 do not.
    let ones = |x: [usize; 3]| {
        if (x[0] + x[1] + x[2]) % 2 == 0 {
            13.0
        } else {
            14.0
        }
    };
    for x in [[5, 5, 5], [5, 5, 6], [1, 1, 1]] {
        assert_eq!(o[x], (ones(x) / 27.0f64) as f32, "checkerboard at {x:?}");
    }
}

#[test]
fn case04_isolated_spikes() {
    let v = spikes();
    for mask in [
        boxm([3, 3, 3]),
        boxm([0, 4, 1]),
        ellipsoid([4, 4, 4]),
        gauss([3, 3, 3], 1.5),
    ] {
        let p = params(mask, 0.0, 1e30);
        assert_eq!(visibility(&p, 1e30), 1.0);
        check_both_boundaries(&v, &p, &format!("spikes {mask:?}"));
    }
}

#[test]
fn case05_six_thousand_samples_with_radius_50() {
    let t = std::time::Instant::now();
    for (shape, mask) in [
        ([3, 3, 6000], boxm([1, 1, 50])),
        ([6000, 3, 3], boxm([50, 1, 1])),
        ([3, 3, 6000], ellipsoid([1, 1, 50])),
        ([3, 3, 6000], gauss([1, 1, 50], 20.0)),
    ] {
        let v = long_axis(shape, 5);
        let p = params(mask, 900.0, 1100.0);
        check_both_boundaries(&v, &p, &format!("{shape:?} {mask:?}"));
    }
    println!("case05: {:.1} s", t.elapsed().as_secs_f64());
}

#[test]
fn case06_radius_larger_than_the_volume() {
    let v = random_volume([5, 4, 3], 7);
    for mask in [
        boxm([9, 9, 9]),
        boxm([9, 0, 5]),
        ellipsoid([9, 9, 9]),
        gauss([9, 9, 9], 3.0),
    ] {
        check_both_boundaries(&v, &params(mask, -1.0, 1.0), &format!("5x4x3 {mask:?}"));
    }
}

#[test]
fn case08_one_by_one_by_n_volumes() {
    for shape in [[1, 1, 300], [300, 1, 1], [1, 300, 1], [1, 1, 1]] {
        let mut v = random_volume(shape, 12);
        v.as_slice_mut().unwrap()[shape.iter().product::<usize>() / 2] = f32::NAN;
        for mask in [
            boxm([2, 2, 7]),
            boxm([7, 2, 2]),
            boxm([0, 0, 0]),
            ellipsoid([7, 7, 7]),
            gauss([3, 3, 3], 2.0),
        ] {
            check_both_boundaries(&v, &params(mask, -1.0, 1.0), &format!("{shape:?} {mask:?}"));
        }
    }
}

#[test]
fn case09_nan_and_inf_islands_do_not_poison_neighbours() {
    let v = nan_inf_islands();
    for mask in [
        boxm([2, 2, 2]),
        boxm([1, 3, 0]),
        ellipsoid([3, 2, 3]),
        gauss([2, 2, 2], 1.0),
    ] {
        let p = params(mask, -1.0, 1.0);
        for b in BOUNDARIES {
            let p = with(&p, b, Algorithm::Brute);
            let brute = check_all_algorithms(&v, &p, &format!("islands {mask:?}"));
            // NaN exactly at the invalid voxels; every other voxel finite (checked above).
            for (x, &a) in v.indexed_iter() {
                assert_eq!(brute[x].is_nan(), !a.is_finite(), "{b:?} {mask:?} at {x:?}");
            }
            // Next to the block and the ±Inf voxels, by the definition (Normalized: the valid count).
            let near = [
                [5, 7, 7],
                [9, 7, 7],
                [7, 7, 9],
                [8, 6, 6],
                [1, 0, 0],
                [14, 3, 7],
                [10, 12, 2],
                [14, 14, 15],
            ];
            spot_check_brute(&v, &p, &brute, &near);
        }
    }
    // Normalized divides by the valid count: a voxel whose 3×3×3 box holds 9 NaNs.
    let p = with(
        &params(boxm([1, 1, 1]), -1.0, 1.0),
        BoundaryMode::Normalized,
        Algorithm::Auto,
    );
    let o = occ(&v, &p);
    let x = [5, 7, 7];
    let valid: Vec<f64> = (4..7)
        .flat_map(|i| (6..9).flat_map(move |j| (6..9).map(move |k| [i, j, k])))
        .filter(|y| v[*y].is_finite())
        .map(|y| visibility(&p, v[y]))
        .collect();
    assert_eq!(valid.len(), 18);
    let want = valid.iter().sum::<f64>() / 18.0;
    assert!((o[x] as f64 - want).abs() < 1e-7, "{} vs {want}", o[x]);
}

#[test]
fn case10_denormals() {
    let v = denormals();
    let p = params(boxm([1, 1, 1]), 0.0, 1e-38);
    assert!((visibility(&p, 1e-40) - 0.01).abs() < 1e-6 && visibility(&p, 1e-45) > 0.0);
    for mask in [boxm([2, 3, 1]), ellipsoid([2, 2, 2]), gauss([2, 2, 2], 1.0)] {
        check_both_boundaries(
            &v,
            &params(mask, 0.0, 1e-38),
            &format!("denormals {mask:?}"),
        );
        let neg = v.mapv(|a| -a);
        check_both_boundaries(
            &neg,
            &params(mask, -1e-38, 1e-38),
            &format!("-denormals {mask:?}"),
        );
    }
}

#[test]
fn case11_missing_trace_holes() {
    let v = missing_traces();
    for mask in [
        boxm([2, 2, 3]),
        boxm([3, 0, 1]),
        ellipsoid([3, 3, 2]),
        gauss([2, 2, 2], 1.2),
    ] {
        for b in BOUNDARIES {
            let p = with(&params(mask, -1.0, 1.0), b, Algorithm::Brute);
            let brute = check_all_algorithms(&v, &p, &format!("missing traces {mask:?}"));
            assert!(brute
                .slice(ndarray::s![9, .., ..])
                .iter()
                .all(|o| o.is_nan()));
            assert!(brute
                .slice(ndarray::s![8, 4, ..])
                .iter()
                .all(|o| o.is_finite()));
            spot_check_brute(
                &v,
                &p,
                &brute,
                &[[8, 4, 0], [4, 4, 10], [10, 2, 19], [1, 1, 5]],
            );
        }
    }
    // Every trace missing but one; and none left at all.
    let mut lonely = Array3::from_elem([6, 5, 9], f32::NAN);
    lonely
        .slice_mut(ndarray::s![2, 3, ..])
        .assign(&random_volume([1, 1, 9], 3).slice(ndarray::s![0, 0, ..]));
    let empty = Array3::from_elem([6, 5, 9], f32::NAN);
    for mask in [boxm([2, 2, 2]), ellipsoid([2, 2, 2]), gauss([2, 2, 2], 1.0)] {
        check_both_boundaries(
            &lonely,
            &params(mask, -1.0, 1.0),
            &format!("one trace {mask:?}"),
        );
        check_both_boundaries(
            &empty,
            &params(mask, -1.0, 1.0),
            &format!("no trace {mask:?}"),
        );
    }
}

// ---- every mask and mapping on random data --------------------------------------------------

#[test]
fn masks_and_mappings_on_random_data() {
    let mut v = random_volume([18, 16, 20], 21);
    drop_traces(&mut v, &[(3, 4), (17, 0)]);
    let masks = [
        boxm([2, 1, 3]),
        ellipsoid([3, 3, 3]),
        ellipsoid([2, 4, 3]),
        ellipsoid([3, 0, 2]),
        ellipsoid([1, 1, 6]),
        gauss([3, 2, 2], 1.5),
        gauss([2, 2, 4], 0.7),
    ];
    let dir = tempfile::tempdir().unwrap();
    let lut = dir.path().join("m.csv");
    std::fs::write(&lut, "intensity,visibility\n0,0\n0.3,0.9\n0.6,0.2\n1,1\n").unwrap();
    let tf = dir.path().join("tf.json");
    std::fs::write(&tf, r#"{"points": [[0.1, 0.0], [0.5, 1.0], [0.9, 0.3]]}"#).unwrap();
    let mappings: Vec<Mapping> = vec![
        Mapping::Linear,
        "truncated:0.2,0.7".parse().unwrap(),
        "seismic-ramp:0.05,0.4,0.5".parse().unwrap(),
        "seismic-ramp:0.1,0.3"
            .parse::<Mapping>()
            .unwrap()
            .resolved(Some(0.45)),
        format!("lut:{}", lut.display()).parse().unwrap(),
        format!("opacity:{}", tf.display()).parse().unwrap(),
    ];
    for mask in masks {
        for m in &mappings {
            let p = Params {
                mapping: m.clone(),
                ..params(mask, -1.0, 1.0)
            };
            check_both_boundaries(&v, &p, &format!("{mask:?} {}", m.describe()));
        }
    }
    // Distance-weighted mappings (Separable; Auto falls back to Brute for ellipsoids).
    for (mask, spec) in [
        (boxm([3, 3, 3]), "distance:2"),
        (boxm([4, 1, 2]), "distance:0.8"),
        (ellipsoid([3, 3, 3]), "distance:2"),
    ] {
        for b in BOUNDARIES {
            check_distance(&v, mask, spec, b);
        }
    }
    check_distance(&v, gauss([3, 3, 3], 1.5), "distance:2", BoundaryMode::Zero);
}

/// A distance-weighted mapping: the brute force against the definition, then every kernel.
fn check_distance(v: &Array3<f32>, mask: seisocc::occlusion::Mask, spec: &str, b: BoundaryMode) {
    let p = with(
        &with_distance(params(mask, -1.0, 1.0), spec),
        b,
        Algorithm::Brute,
    );
    let brute = occ(v, &p);
    spot_check_brute(
        v,
        &p,
        &brute,
        &[[0, 0, 0], [3, 5, 9], [9, 8, 10], [11, 3, 19]],
    );
    check_all_algorithms(v, &p, &format!("{mask:?} {spec}"));
}

/// A Gaussian mask with a distance-weighted mapping under Normalized: the divisor is Σ gauss·valid,
/// not Σ (gauss·distance)·valid (a regression: Separable once reused the numerator's passes).
#[test]
fn gauss_mask_with_distance_mapping_normalized() {
    let mut v = random_volume([18, 16, 20], 21);
    drop_traces(&mut v, &[(3, 4), (17, 0)]);
    check_distance(
        &v,
        gauss([3, 3, 3], 1.5),
        "distance:2",
        BoundaryMode::Normalized,
    );
}

// ---- the thesis's f32 accumulator: measured, loosely bounded --------------------------------

/// The f32 accumulator (`o += (add − subt)/N` in f32) drifts along the sweep (a random walk
/// of f32 roundings, one per step along the inline axis): measured worst 2.4e-6 on the
/// 6000-step sweep, 1e-7..5e-7 on the short cases (printed with `--nocapture`). Only this loose
/// bound is asserted: 40× the worst measured.
const F32_ACCUMULATOR_BOUND: f64 = 1e-4;

#[test]
fn f32_accumulator_drift_is_measured() {
    let mut table = Vec::new();
    for (case, v, p) in box_cases() {
        let [zero, normalized] = f32_accumulator_errors(&v, &p, case);
        // The f64 accumulator (no fixed point) for comparison: rounding only, no f32.
        let f64acc = BOUNDARIES.map(|b| {
            let brute = occ(&v, &with(&p, b, Algorithm::Brute));
            let o = occ(&v, &with(&p, b, Algorithm::Cached(Accumulator::F64)));
            assert_close(&o, &brute, TOL, &format!("{case}: Cached F64"))
        });
        println!(
            "F64-ACCUMULATOR {case:<28} max err {:.3e} / {:.3e}",
            f64acc[0].diff, f64acc[1].diff
        );
        table.push((case, zero.diff, normalized.diff));
    }
    println!("| case | f32 accumulator, zero | f32 accumulator, normalized |\n|---|---|---|");
    for (case, z, n) in &table {
        println!("| {case} | {z:.2e} | {n:.2e} |");
    }
    let over: Vec<_> = table
        .iter()
        .filter(|(_, z, n)| z.max(*n) > F32_ACCUMULATOR_BOUND)
        .collect();
    assert!(
        over.is_empty(),
        "f32 accumulator beyond {F32_ACCUMULATOR_BOUND:e}: {over:?}"
    );
}
