//! Reproducibility of the occlusion kernels, and an outside oracle:
//! - bricking: `occlusion_tile` on haloed sub-tiles (NaN outside the volume), and
//!   `occlusion_into` on views of the volume that leave out the halo outside it, give the same
//!   bits as `occlusion_of` of the whole volume, for tile sizes 16 to 128;
//! - threads: the same bits on 1, 2 and 8 rayon threads, every kernel;
//! - scipy: Zero-boundary box results equal `scipy.ndimage.uniform_filter` of the mapped volume
//!   (tests/oracles/uniform_filter.py) within 1e-6.

mod common;
#[path = "common/occlusion.rs"]
mod occ;

use ndarray::{s, Array3};
use occ::*;
use seisocc::occlusion::{
    occlusion_into, occlusion_tile, Accumulator, Algorithm, BoundaryMode, Mask, Params, Tile,
};

/// ~130×70×90 random amplitudes with 2% missing traces, a NaN block across tile borders and a
/// few ±Inf voxels.
fn survey() -> Array3<f32> {
    let shape = [130, 70, 90];
    let mut v = random_volume(shape, 31);
    let mut rng = Rng::new(32);
    let holes: Vec<(usize, usize)> = (0..shape[0] * shape[1] / 50)
        .map(|_| (rng.below(shape[0]), rng.below(shape[1])))
        .chain([(0, 0), (129, 69), (63, 31), (64, 32)])
        .collect();
    drop_traces(&mut v, &holes);
    v.slice_mut(s![60..68, 28..36, 60..68]).fill(f32::NAN);
    for x in [[5, 5, 5], [100, 40, 89], [31, 31, 31]] {
        v[x] = if x[0] % 2 == 0 {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
    }
    v
}

/// O computed tile by tile: interiors of `t`³ (smaller at the far faces), each with a halo of
/// the radii taken from the volume where it lies inside and NaN outside.
fn bricked(volume: &Array3<f32>, p: &Params, t: usize) -> Array3<f32> {
    let n = [0, 1, 2].map(|a| volume.shape()[a]);
    let r = p.mask.radii;
    let mut out = Array3::from_elem(n, -1.0f32); // every voxel is overwritten
    for ox in (0..n[0]).step_by(t) {
        for oy in (0..n[1]).step_by(t) {
            for oz in (0..n[2]).step_by(t) {
                let o = [ox, oy, oz];
                let size = [0, 1, 2].map(|a| t.min(n[a] - o[a]));
                let mut data = Array3::from_elem([0, 1, 2].map(|a| size[a] + 2 * r[a]), f32::NAN);
                // The part of [o − r, o + size + r) inside the volume, and where it lands.
                let lo = [0, 1, 2].map(|a| o[a].saturating_sub(r[a]));
                let hi = [0, 1, 2].map(|a| (o[a] + size[a] + r[a]).min(n[a]));
                let at = [0, 1, 2].map(|a| lo[a] + r[a] - o[a]);
                data.slice_mut(s![
                    at[0]..at[0] + hi[0] - lo[0],
                    at[1]..at[1] + hi[1] - lo[1],
                    at[2]..at[2] + hi[2] - lo[2]
                ])
                .assign(&volume.slice(s![
                    lo[0]..hi[0],
                    lo[1]..hi[1],
                    lo[2]..hi[2]
                ]));
                let tile = Tile {
                    data: data.view(),
                    origin: [0, 1, 2].map(|a| o[a] as isize - r[a] as isize),
                    volume: n,
                };
                let (interior, _) = occlusion_tile(&tile, p).unwrap();
                assert_eq!(interior.shape(), &size[..], "tile at {o:?}");
                out.slice_mut(s![ox..ox + size[0], oy..oy + size[1], oz..oz + size[2]])
                    .assign(&interior);
            }
        }
    }
    out
}

/// O computed tile by tile as the store driver does: each tile a view of the volume holding
/// only the part of its haloed box inside the volume, written by `occlusion_into` straight
/// into the output.
fn bricked_in_place(volume: &Array3<f32>, p: &Params, t: [usize; 3]) -> Array3<f32> {
    let n = [0, 1, 2].map(|a| volume.shape()[a]);
    let r = p.mask.radii;
    let mut out = Array3::from_elem(n, -1.0f32); // every voxel is overwritten
    for ox in (0..n[0]).step_by(t[0]) {
        for oy in (0..n[1]).step_by(t[1]) {
            for oz in (0..n[2]).step_by(t[2]) {
                let o = [ox, oy, oz];
                let size = [0, 1, 2].map(|a| t[a].min(n[a] - o[a]));
                let lo = [0, 1, 2].map(|a| o[a].saturating_sub(r[a]));
                let hi = [0, 1, 2].map(|a| (o[a] + size[a] + r[a]).min(n[a]));
                let tile = Tile {
                    data: volume.slice(s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]]),
                    origin: lo.map(|x| x as isize),
                    volume: n,
                };
                let part = out.slice_mut(s![ox..ox + size[0], oy..oy + size[1], oz..oz + size[2]]);
                occlusion_into(&tile, p, o, part, 2).unwrap();
            }
        }
    }
    out
}

/// Err with the first voxel whose bits differ.
fn same_bits(a: &Array3<f32>, b: &Array3<f32>) -> Result<(), String> {
    assert_eq!(a.shape(), b.shape());
    match a
        .indexed_iter()
        .find(|(x, v)| v.to_bits() != b[*x].to_bits())
    {
        None => Ok(()),
        Some(((i, j, k), v)) => Err(format!(
            "voxel [{i}, {j}, {k}]: {v:e} ({:#x}) vs {:e} ({:#x})",
            v.to_bits(),
            b[[i, j, k]],
            b[[i, j, k]].to_bits()
        )),
    }
}

fn configurations() -> Vec<(&'static str, Mask, Algorithm)> {
    vec![
        ("box", boxm([3, 2, 4]), Algorithm::Separable),
        (
            "box",
            boxm([3, 2, 4]),
            Algorithm::Cached(Accumulator::Integer),
        ),
        ("sphere", ellipsoid([3, 3, 3]), Algorithm::Columns),
        ("ellipsoid", ellipsoid([4, 2, 3]), Algorithm::Columns),
        ("gauss", gauss([3, 3, 3], 1.5), Algorithm::Separable),
    ]
}

#[test]
fn bricking_gives_the_same_bits() {
    let t0 = std::time::Instant::now();
    let v = survey();
    // Without invalid voxels, inner tiles take the kernels' shortcuts for the valid counts.
    let clean = random_volume([130, 70, 90], 33);
    let mut failures = Vec::new();
    for (survey, v) in [("holes", &v), ("clean", &clean)] {
        for (name, mask, alg) in configurations() {
            for b in BOUNDARIES {
                let p = with(&params(mask, -1.0, 1.0), b, alg);
                let whole = occ(v, &p);
                let nan = |a: &Array3<f32>| a.iter().filter(|o| !o.is_finite()).count();
                assert_eq!(nan(&whole), nan(v), "{survey} {name}: NaN count");
                for t in [16, 32, 64, 128] {
                    if let Err(e) = same_bits(&bricked(v, &p, t), &whole) {
                        failures.push(format!("{survey}: {name} {alg:?} {b:?}, tiles of {t}: {e}"));
                    }
                }
                for t in [[16, 16, 16], [64, 32, 90], [130, 70, 40], [7, 70, 90]] {
                    if let Err(e) = same_bits(&bricked_in_place(v, &p, t), &whole) {
                        failures.push(format!(
                            "{survey}: {name} {alg:?} {b:?}, in place, tiles of {t:?}: {e}"
                        ));
                    }
                }
            }
        }
    }
    // The distance-weighted box (Separable convolutions) and the brute force, on one tile size.
    let dist = with_distance(params(boxm([2, 2, 2]), -1.0, 1.0), "distance:1.5");
    for b in BOUNDARIES {
        for (name, p) in [
            ("distance box", with(&dist, b, Algorithm::Separable)),
            (
                "brute box",
                with(&params(boxm([1, 2, 1]), -1.0, 1.0), b, Algorithm::Brute),
            ),
        ] {
            if let Err(e) = same_bits(&bricked(&v, &p, 32), &occ(&v, &p)) {
                failures.push(format!("{name} {b:?}, tiles of 32: {e}"));
            }
        }
    }
    println!("bricking: {:.1} s", t0.elapsed().as_secs_f64());
    assert!(
        failures.is_empty(),
        "bricking changes bits:\n{}",
        failures.join("\n")
    );
}

#[test]
fn thread_count_gives_the_same_bits() {
    let mut v = random_volume([40, 30, 50], 41);
    drop_traces(&mut v, &[(0, 0), (7, 9), (7, 10), (39, 29)]);
    v[[20, 15, 25]] = f32::INFINITY;
    let dist = with_distance(params(boxm([2, 3, 2]), -1.0, 1.0), "distance:2");
    let mut runs: Vec<(String, Params)> = Vec::new();
    for b in BOUNDARIES {
        let boxp = params(boxm([2, 3, 2]), -1.0, 1.0);
        for alg in [
            Algorithm::Brute,
            Algorithm::Auto,
            Algorithm::Separable,
            Algorithm::Cached(Accumulator::Integer),
            Algorithm::Cached(Accumulator::F64),
            Algorithm::Cached(Accumulator::F32),
        ] {
            runs.push((format!("box {alg:?} {b:?}"), with(&boxp, b, alg)));
        }
        let sphere = params(ellipsoid([3, 3, 3]), -1.0, 1.0);
        let g = params(gauss([2, 2, 3], 1.2), -1.0, 1.0);
        runs.push((
            format!("sphere Columns {b:?}"),
            with(&sphere, b, Algorithm::Columns),
        ));
        runs.push((
            format!("sphere Brute {b:?}"),
            with(&sphere, b, Algorithm::Brute),
        ));
        runs.push((
            format!("gauss Separable {b:?}"),
            with(&g, b, Algorithm::Separable),
        ));
        runs.push((
            format!("distance Separable {b:?}"),
            with(&dist, b, Algorithm::Separable),
        ));
    }
    let on = |n: usize, p: &Params| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        pool.install(|| occ(&v, p))
    };
    let mut failures = Vec::new();
    for (name, p) in &runs {
        let one = on(1, p);
        for n in [2, 8] {
            if let Err(e) = same_bits(&on(n, p), &one) {
                failures.push(format!("{name}, {n} threads vs 1: {e}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "thread count changes bits:\n{}",
        failures.join("\n")
    );
}

#[test]
fn zero_boundary_box_equals_scipy_uniform_filter() {
    let test = "zero_boundary_box_equals_scipy_uniform_filter";
    let Some(python) = common::oracle_python(test, "numpy, scipy.ndimage") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let v = volume_from([23, 19, 31], 51, |r, _| (1e3 + 20.0 * r.normal()) as f32);
    let (lo, hi) = finite_range(&v);
    let input = dir.path().join("mapped.f64");
    let output = dir.path().join("filtered.f64");
    let base = params(boxm([1, 1, 1]), lo, hi);
    let mapped: Vec<u8> = v
        .iter()
        .flat_map(|&a| visibility(&base, a).to_le_bytes())
        .collect();
    std::fs::write(&input, mapped).unwrap();
    let mut worst = 0.0f64;
    for r in [
        [1, 1, 1],
        [2, 3, 1],
        [0, 4, 2],
        [5, 0, 0],
        [3, 3, 3],
        [12, 1, 16],
    ] {
        let arg = |x: usize| std::ffi::OsString::from(x.to_string());
        let mut args = vec![input.clone().into_os_string()];
        args.extend(v.shape().iter().map(|&n| arg(n)));
        args.extend(r.iter().map(|&r| arg(2 * r + 1)));
        args.push(output.clone().into_os_string());
        let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        common::run_oracle(&python, "uniform_filter.py", &refs);
        let bytes = std::fs::read(&output).unwrap();
        let want: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let want = Array3::from_shape_vec(v.raw_dim(), want).unwrap();
        let p = with(
            &params(boxm(r), lo, hi),
            BoundaryMode::Zero,
            Algorithm::Brute,
        );
        for alg in fast_algorithms(&p).into_iter().chain([Algorithm::Brute]) {
            let o = occ(&v, &with(&p, BoundaryMode::Zero, alg));
            let (at, d) = o
                .indexed_iter()
                .map(|(x, &o)| (x, (o as f64 - want[x]).abs()))
                .fold(((0, 0, 0), 0.0), |w, c| if !(c.1 <= w.1) { c } else { w });
            assert!(
                d <= TOL,
                "r = {r:?}, {alg:?}: |O − uniform_filter| = {d:e} at {at:?}: {} vs {}",
                o[at],
                want[at]
            );
            worst = worst.max(d);
        }
    }
    println!("uniform_filter oracle: worst |O − scipy| = {worst:e}");
}
