//! Helpers of the occlusion tests (tests/occlusion_hard_cases.rs, tests/occlusion_bricking.rs):
//! a seeded RNG, parameter builders, comparisons that name the worst voxel, the list of fast
//! kernels that apply to a mask (and the exact ones), the definition of O evaluated voxel by
//! voxel, and the exactness checks (mismatches against an expected value over a region).

#![allow(dead_code)]

use ndarray::Array3;

use seisocc::occlusion::{
    occlusion_of, Accumulator, Algorithm, BoundaryMode, Mapping, Mask, MaskShape, Normalisation,
    Params,
};

/// The bound every fast kernel is held to against the f64 brute force (on O ∈ [0, 1]).
pub const TOL: f64 = 1e-6;

pub const BOUNDARIES: [BoundaryMode; 2] = [BoundaryMode::Zero, BoundaryMode::Normalized];

/// splitmix64, with uniform and Box–Muller normal draws.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A volume of `shape` drawn voxel by voxel (C order) from `f`.
pub fn volume_from(
    shape: [usize; 3],
    seed: u64,
    mut f: impl FnMut(&mut Rng, [usize; 3]) -> f32,
) -> Array3<f32> {
    let mut rng = Rng::new(seed);
    Array3::from_shape_fn(shape, |(i, j, k)| f(&mut rng, [i, j, k]))
}

/// Uniform amplitudes in [−1, 1).
pub fn random_volume(shape: [usize; 3], seed: u64) -> Array3<f32> {
    volume_from(shape, seed, |r, _| (2.0 * r.uniform() - 1.0) as f32)
}

/// Sets whole traces (every sample at (i, j)) to NaN.
pub fn drop_traces(v: &mut Array3<f32>, traces: &[(usize, usize)]) {
    for &(i, j) in traces {
        v.slice_mut(ndarray::s![i, j, ..]).fill(f32::NAN);
    }
}

/// Min and max of the finite voxels, as f64.
pub fn finite_range(v: &Array3<f32>) -> (f64, f64) {
    v.iter()
        .filter(|a| a.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &a| {
            (lo.min(a as f64), hi.max(a as f64))
        })
}

pub fn boxm(r: [usize; 3]) -> Mask {
    Mask::new(MaskShape::Box, r)
}
pub fn ellipsoid(r: [usize; 3]) -> Mask {
    Mask::new(MaskShape::Ellipsoid, r)
}
pub fn gauss(r: [usize; 3], sigma: f64) -> Mask {
    Mask::new(MaskShape::Gauss { sigma }, r)
}

/// Parameters with a linear mapping of [lo, hi], Zero boundary, brute force.
pub fn params(mask: Mask, lo: f64, hi: f64) -> Params {
    Params {
        norm: Normalisation { lo, hi },
        mapping: Mapping::Linear,
        mask,
        boundary: BoundaryMode::Zero,
        algorithm: Algorithm::Brute,
    }
}

/// Distance-weighted mapping: the spec parsed, and σ set on the mask too (they go together).
pub fn with_distance(mut p: Params, spec: &str) -> Params {
    p.mapping = spec.parse::<Mapping>().unwrap();
    p.mask.distance_sigma = p.mapping.distance_sigma();
    p
}

pub fn with(p: &Params, boundary: BoundaryMode, algorithm: Algorithm) -> Params {
    Params {
        boundary,
        algorithm,
        ..p.clone()
    }
}

/// O of the whole volume, panicking with the parameters on a refusal.
pub fn occ(volume: &Array3<f32>, p: &Params) -> Array3<f32> {
    match occlusion_of(volume.view(), p) {
        Ok((o, _)) => o,
        Err(e) => panic!("{:?} refused {:?}: {e}", p.algorithm, p.mask),
    }
}

/// M(S(a)) of one amplitude, as the definition says (f64).
pub fn visibility(p: &Params, a: f32) -> f64 {
    p.mapping.visibility(p.norm.apply(a as f64))
}

/// The fast kernels that apply to the mask: Auto, Separable or Columns, Cached Integer.
pub fn fast_algorithms(p: &Params) -> Vec<Algorithm> {
    let weighted = p.mapping.distance_sigma().is_some();
    let mut out = vec![Algorithm::Auto];
    match p.mask.shape {
        MaskShape::Box => {
            out.push(Algorithm::Separable);
            if !weighted {
                out.push(Algorithm::Cached(Accumulator::Integer));
            }
        }
        MaskShape::Gauss { .. } => out.push(Algorithm::Separable),
        MaskShape::Ellipsoid if !weighted => out.push(Algorithm::Columns),
        MaskShape::Ellipsoid => {}
    }
    out
}

/// The worst voxel of a comparison.
#[derive(Clone, Copy, Debug)]
pub struct Worst {
    pub diff: f64,
    pub at: [usize; 3],
    pub fast: f32,
    pub reference: f32,
}

/// Max |fast − reference| over voxels where both are numbers; Err if the NaN positions differ
/// (or either holds ±Inf).
/// The first voxel where `a` and `b` differ in a bit (a: the one under test, b: the
/// reference).
pub fn first_difference(a: &Array3<f32>, b: &Array3<f32>) -> Option<String> {
    a.indexed_iter()
        .find(|(x, v)| v.to_bits() != b[*x].to_bits())
        .map(|(x, v)| format!("voxel {x:?}: {v:e}, reference {:e}", b[x]))
}

pub fn max_abs_diff(fast: &Array3<f32>, reference: &Array3<f32>) -> Result<Worst, String> {
    assert_eq!(fast.shape(), reference.shape(), "output shapes");
    let mut worst = Worst {
        diff: 0.0,
        at: [0; 3],
        fast: 0.0,
        reference: 0.0,
    };
    for ((i, j, k), &f) in fast.indexed_iter() {
        let r = reference[[i, j, k]];
        if f.is_nan() != r.is_nan() || f.is_infinite() || r.is_infinite() {
            return Err(format!("voxel [{i}, {j}, {k}]: {f:e} vs reference {r:e}"));
        }
        let d = (f as f64 - r as f64).abs();
        if d > worst.diff {
            worst = Worst {
                diff: d,
                at: [i, j, k],
                fast: f,
                reference: r,
            };
        }
    }
    Ok(worst)
}

/// Panics (naming the worst voxel and its values) unless |fast − reference| ≤ tol everywhere
/// and the NaN positions are identical.
pub fn assert_close(fast: &Array3<f32>, reference: &Array3<f32>, tol: f64, what: &str) -> Worst {
    let w = max_abs_diff(fast, reference).unwrap_or_else(|e| panic!("{what}: NaN positions: {e}"));
    assert!(
        w.diff <= tol,
        "{what}: max |fast − brute| = {:e} > {tol:e} at voxel {:?}: fast {:e}, brute {:e}",
        w.diff,
        w.at,
        w.fast,
        w.reference
    );
    w
}

/// O must be NaN or in [0, 1].
pub fn assert_in_unit_range(o: &Array3<f32>, what: &str) {
    if let Some(((i, j, k), v)) = o
        .indexed_iter()
        .find(|(_, v)| !v.is_nan() && !(0.0..=1.0).contains(*v))
    {
        panic!("{what}: O[{i}, {j}, {k}] = {v:e} is outside [0, 1]");
    }
}

/// Every applicable fast kernel against the brute force, under the template's boundary;
/// returns the brute-force result.
pub fn check_all_algorithms(volume: &Array3<f32>, template: &Params, what: &str) -> Array3<f32> {
    let brute = occ(volume, &with(template, template.boundary, Algorithm::Brute));
    assert_in_unit_range(&brute, &format!("{what}, brute"));
    for alg in fast_algorithms(template) {
        let fast = occ(volume, &with(template, template.boundary, alg));
        let label = format!("{what}, {:?} {alg:?} vs Brute", template.boundary);
        assert_in_unit_range(&fast, &label);
        assert_close(&fast, &brute, TOL, &label);
    }
    brute
}

/// `check_all_algorithms` under both boundaries.
pub fn check_both_boundaries(volume: &Array3<f32>, template: &Params, what: &str) {
    for b in BOUNDARIES {
        check_all_algorithms(volume, &with(template, b, template.algorithm), what);
    }
}

/// The thesis's f32 accumulator against the brute force: the worst error under each boundary
/// (printed for the bench table; `cargo test -- --nocapture` shows them).
pub fn f32_accumulator_errors(volume: &Array3<f32>, template: &Params, case: &str) -> [Worst; 2] {
    BOUNDARIES.map(|b| {
        let brute = occ(volume, &with(template, b, Algorithm::Brute));
        let f32acc = occ(
            volume,
            &with(template, b, Algorithm::Cached(Accumulator::F32)),
        );
        let w = max_abs_diff(&f32acc, &brute)
            .unwrap_or_else(|e| panic!("{case}: f32 accumulator, NaN positions: {e}"));
        println!(
            "F32-ACCUMULATOR {case:<28} {b:?}: max err {:.3e} at {:?} (f32 {:e}, brute {:e})",
            w.diff, w.at, w.fast, w.reference
        );
        w
    })
}

/// O(x) straight from the definition, in f64 (for spot checks of the brute force itself).
pub fn definition(volume: &Array3<f32>, p: &Params, x: [usize; 3]) -> f64 {
    if !volume[x].is_finite() {
        return f64::NAN;
    }
    let shape = volume.shape();
    let r = p.mask.radii.map(|r| r as isize);
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for dx in -r[0]..=r[0] {
        for dy in -r[1]..=r[1] {
            for dz in -r[2]..=r[2] {
                let y = [x[0] as isize + dx, x[1] as isize + dy, x[2] as isize + dz];
                if (0..3).any(|a| y[a] < 0 || y[a] >= shape[a] as isize) {
                    continue;
                }
                let a = volume[y.map(|c| c as usize)];
                if !a.is_finite() {
                    continue;
                }
                let (wn, wd) = p.mask.weights([dx, dy, dz]);
                num += wn * visibility(p, a);
                den += wd;
            }
        }
    }
    match p.boundary {
        BoundaryMode::Zero => num / p.mask.full_weight(),
        BoundaryMode::Normalized => num / den,
    }
}

/// The brute force against the definition at a few voxels (f32 rounding apart).
pub fn spot_check_brute(volume: &Array3<f32>, p: &Params, brute: &Array3<f32>, at: &[[usize; 3]]) {
    for &x in at {
        let want = definition(volume, p, x);
        let got = brute[x] as f64;
        assert!(
            (want.is_nan() && got.is_nan()) || (got - want).abs() <= 1e-7 * want.abs().max(1e-30),
            "brute at {x:?} ({:?}): {got:e}, definition {want:e}",
            p.boundary
        );
    }
}

/// The exact kernels (fixed-point sums) for a mask, Auto included where it resolves to one.
pub fn exact_algorithms(p: &Params) -> Vec<Algorithm> {
    match p.mask.shape {
        MaskShape::Box => vec![
            Algorithm::Auto,
            Algorithm::Separable,
            Algorithm::Cached(Accumulator::Integer),
        ],
        MaskShape::Ellipsoid => vec![Algorithm::Auto, Algorithm::Columns],
        MaskShape::Gauss { .. } => vec![],
    }
}

/// Voxels at least r from every face (where the Zero boundary sees a full mask).
pub fn interior(shape: &[usize], r: [usize; 3], x: [usize; 3]) -> bool {
    (0..3).all(|a| x[a] >= r[a] && x[a] + r[a] < shape[a])
}

/// Mismatches of `o` against `want` (|o − want| > tol) over the voxels `region` keeps.
pub fn mismatches(
    o: &Array3<f32>,
    want: impl Fn([usize; 3]) -> f32,
    tol: f64,
    region: impl Fn([usize; 3]) -> bool,
    what: &str,
) -> Option<String> {
    let mut bad = o
        .indexed_iter()
        .map(|((i, j, k), &v)| ([i, j, k], v))
        .filter(|&(x, v)| region(x) && !((v as f64 - want(x) as f64).abs() <= tol))
        .peekable();
    let &(x, v) = bad.peek()?;
    Some(format!(
        "{what}: {} voxels differ, first {x:?}: {v:e} (bits {:#x}) vs expected {:e} (bits {:#x}), diff {:e}",
        bad.count(),
        v.to_bits(),
        want(x),
        want(x).to_bits(),
        (v as f64 - want(x) as f64).abs()
    ))
}
