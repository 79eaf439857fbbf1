//! Edge-preserving (bilateral) occlusion, past the thesis (its ch. 9: "perform the
//! integration step with a bilateral edge-preserving filter"): each neighbour's weight is the
//! mask's spatial weight times a range weight of how far its normalised intensity lies from
//! the centre's,
//!
//! O(x) = Σ_y w_s(y−x)·w_r(S(y)−S(x))·M(S(y)) / Σ_y w_s(y−x)·w_r(S(y)−S(x)),
//! w_r(d) = e^(−d²/2σr²),
//!
//! so a structure's occlusion is taken over its own voxels and does not bleed across its edge
//! as the mask grows. With a distance-weighted mapping the numerator's w_s carries the distance
//! weight and the divisor's does not, as for every mask.
//!
//! Boundaries: `normalized` sums valid neighbours only; `zero` lets every invalid neighbour (or
//! one outside the volume) add its spatial weight to the divisor with range weight 1 and
//! nothing to the numerator, so that σr → ∞ gives the box's own two boundaries. An invalid
//! centre gives NaN.
//!
//! Three kernels:
//! - [`brute`]: every neighbour, in f64 (the reference);
//! - [`histogram`]: a box mask without a distance weight, on the CPU: one sweep of local
//!   histograms over B cubic B-splines in intensity (`bilateral_sweep.rs`), the fastest;
//! - [`levels`]: B intensity levels i_k = k/(B − 1) on the normalised range (Durand & Dorsey
//!   2002's piecewise approach, with cubic interpolation): per level, the mask's sums of
//!   w_r(S(y) − i_k)·M(S(y)) and of w_r(S(y) − i_k) in fixed point, by the mask's own fast
//!   kernel ([`Sums`]: running sums, columns or convolutions, on the CPU or the GPU); then at
//!   each voxel the four levels around S(x) interpolated by Lagrange's cubic. The only error is
//!   that interpolation in the centre's intensity (O(h⁴/σr⁴), h = 1/(B − 1)); the sums are the
//!   same integers on any bricking, so bricking does not change a bit.

use rayon::prelude::*;

use super::bilateral_sweep::{fixed_scale, histogram_sweep_into, HistogramSpec};
use super::mask::{Mask, MaskShape};
use super::params::{BoundaryMode, Params};
use super::prepare::{fixed_point_scale, is_linear, is_valid, round_fixed, Tile, Window};
use super::scratch;
use super::sums::Sums;

/// The tile's normalised intensity S (NaN where invalid) and visibility M (0 where invalid).
fn intensity_and_visibility(tile: &Tile, params: &Params) -> (Vec<f64>, Vec<f64>) {
    let linear = is_linear(&params.mapping);
    let values: Vec<(f64, f64)> = tile
        .data
        .as_standard_layout()
        .as_slice()
        .expect("standard layout")
        .par_iter()
        .map(|&a| {
            if !is_valid(a) {
                return (f64::NAN, 0.0);
            }
            let s = params.norm.apply(a as f64);
            (
                s,
                if linear {
                    s
                } else {
                    params.mapping.visibility(s)
                },
            )
        })
        .collect();
    values.into_iter().unzip()
}

#[inline]
fn range_weight(d: f64, inv_two_s2: f64) -> f64 {
    (-(d * d) * inv_two_s2).exp()
}

/// The reference: every neighbour of every voxel of the window, in f64. Neighbours outside the
/// tile count as invalid.
pub fn brute(tile: &Tile, params: &Params, window: Window, sigma: f64) -> Vec<f32> {
    let mask = params.effective_mask();
    let (s, m) = intensity_and_visibility(tile, params);
    let shape = [0, 1, 2].map(|a| tile.data.shape()[a]);
    let zero = params.boundary == BoundaryMode::Zero;
    let r = mask.radii.map(|r| r as isize);
    let mut offsets = Vec::new();
    for dx in -r[0]..=r[0] {
        for dy in -r[1]..=r[1] {
            for dz in -r[2]..=r[2] {
                let (wn, wd) = mask.weights([dx, dy, dz]);
                if wd > 0.0 {
                    offsets.push(([dx, dy, dz], wn, wd));
                }
            }
        }
    }
    let inv = 1.0 / (2.0 * sigma * sigma);
    let [wx, wy, wz] = window.shape;
    let mut out = vec![f32::NAN; wx * wy * wz];
    let plane = (wy * wz).max(1);
    out.par_chunks_mut(plane).enumerate().for_each(|(x, o)| {
        for y in 0..wy {
            for z in 0..wz {
                let c = [x, y, z].map(|v| v as isize);
                let c = [0, 1, 2].map(|a| c[a] + window.offset[a] as isize);
                let ci = ((c[0] as usize * shape[1]) + c[1] as usize) * shape[2] + c[2] as usize;
                let t = s[ci];
                if t.is_nan() {
                    continue;
                }
                let (mut num, mut den) = (0.0, 0.0);
                for &(d, wn, wd) in &offsets {
                    let p = [0, 1, 2].map(|a| c[a] + d[a]);
                    let inside = (0..3).all(|a| p[a] >= 0 && (p[a] as usize) < shape[a]);
                    let i = if inside {
                        ((p[0] as usize * shape[1]) + p[1] as usize) * shape[2] + p[2] as usize
                    } else {
                        usize::MAX
                    };
                    if inside && !s[i].is_nan() {
                        let w = range_weight(s[i] - t, inv);
                        num += wn * w * m[i];
                        den += wd * w;
                    } else if zero {
                        den += wd;
                    }
                }
                if den > 0.0 {
                    o[y * wz + z] = (num / den) as f32;
                }
            }
        }
    });
    out
}

/// The histogram kernel (`bilateral_sweep.rs`) over the window: a box mask without a distance
/// weight, B ≤ its most bins, and a box its fixed point holds (`resolved_algorithm` checks).
/// Neighbours outside the tile count as invalid.
pub fn histogram(
    tile: &Tile,
    params: &Params,
    window: Window,
    sigma: f64,
    bins: usize,
    strips: usize,
) -> Vec<f32> {
    let r = params.mask.radii;
    let dims = [0, 1, 2].map(|a| tile.data.shape()[a]);
    // The window's haloed box in the tile, and how far it reaches past the tile's sides.
    let from = [0, 1, 2].map(|a| window.offset[a].saturating_sub(r[a]));
    let to = [0, 1, 2].map(|a| (window.offset[a] + window.shape[a] + r[a]).min(dims[a]));
    let lo = [0, 1, 2].map(|a| r[a].saturating_sub(window.offset[a]));
    let hi = [0, 1, 2].map(|a| (window.offset[a] + window.shape[a] + r[a]).saturating_sub(dims[a]));
    let data = tile
        .data
        .slice(ndarray::s![from[0]..to[0], from[1]..to[1], from[2]..to[2]]);
    let spec = HistogramSpec {
        norm: params.norm,
        mapping: &params.mapping,
        radii: r,
        sigma,
        bins,
        zero: params.boundary == BoundaryMode::Zero,
        scale: fixed_scale(params.mask.box_voxels()).expect("a box the kernel holds"),
    };
    let mut out = scratch::output_zeros(window.shape);
    histogram_sweep_into(data, lo, hi, &spec, strips, out.view_mut());
    out.into_raw_vec_and_offset().0
}

/// Which weights a field's sums take: the numerator's (with a distance weight) or the
/// divisor's.
#[derive(Clone, Copy, PartialEq)]
enum Side {
    Numerator,
    Divisor,
}

/// The mask's sums of `field` (with the halo of `shape`) by its fast kernel.
fn mask_sums<S: Sums>(
    sums: &S,
    params: &Params,
    field: &[f64],
    shape: [usize; 3],
    side: Side,
) -> Result<Vec<f64>, S::Error> {
    let mask = params.effective_mask();
    match (mask.shape, side, params.weights_1d()) {
        (MaskShape::Ellipsoid, _, _) => sums.columns(field, shape, &mask),
        (_, Side::Numerator, Some(w)) => sums.convolve(field, shape, [&w[0], &w[1], &w[2]]),
        (MaskShape::Gauss { sigma }, Side::Divisor, _) => {
            let g = [0, 1, 2].map(|a| mask.axis_weights(a, sigma));
            sums.convolve(field, shape, [&g[0], &g[1], &g[2]])
        }
        (MaskShape::Box, _, _) => sums.running(field, shape, mask.radii),
        (MaskShape::Gauss { .. }, Side::Numerator, None) => unreachable!("a Gaussian is separable"),
    }
}

/// Lagrange's cubic through the four levels around `t` (h = 1/(B − 1)): the first level and
/// the four weights (they sum to 1; exact at a level).
#[inline]
fn cubic(t: f64, levels: usize) -> (usize, [f64; 4]) {
    let u = t * (levels - 1) as f64;
    let k = (u.floor() as usize).min(levels - 2);
    let first = k.saturating_sub(1).min(levels - 4);
    let v = u - first as f64; // the position on the nodes 0, 1, 2, 3
    let w = [
        -(v - 1.0) * (v - 2.0) * (v - 3.0) / 6.0,
        v * (v - 2.0) * (v - 3.0) / 2.0,
        -v * (v - 1.0) * (v - 3.0) / 2.0,
        v * (v - 1.0) * (v - 2.0) / 6.0,
    ];
    (first, w)
}

/// The fast kernel: `levels` (≥ 4) intensity levels, each two sums by the mask's own kernel,
/// interpolated at each voxel's intensity. The mask must have a fast kernel (not an ellipsoid
/// with a distance weight: the caller checks).
pub fn levels<S: Sums>(
    tile: &Tile,
    params: &Params,
    window: Window,
    sigma: f64,
    levels: usize,
    sums: &S,
) -> Result<Vec<f32>, S::Error> {
    let mask: Mask = params.effective_mask();
    let shape = [0, 1, 2].map(|a| tile.data.shape()[a]);
    let (s, m) = intensity_and_visibility(tile, params);
    let scale = fixed_point_scale(mask.box_voxels());
    let inv = 1.0 / (2.0 * sigma * sigma);
    let [wx, wy, wz] = window.shape;
    let n = wx * wy * wz;
    // Each output voxel's centre intensity, and its levels' interpolation.
    let centre: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (x, y, z) = (i / (wy * wz), (i / wz) % wy, i % wz);
            let o = window.offset;
            s[((x + o[0]) * shape[1] + y + o[1]) * shape[2] + z + o[2]]
        })
        .collect();
    let weights: Vec<(usize, [f64; 4])> = centre
        .par_iter()
        .map(|&t| {
            if t.is_nan() {
                (usize::MAX, [0.0; 4])
            } else {
                cubic(t, levels)
            }
        })
        .collect();
    let mut num = vec![0.0f64; n];
    let mut den = vec![0.0f64; n];
    let h = 1.0 / (levels - 1) as f64;
    let mut fn_ = vec![0.0f64; s.len()];
    let mut fd = vec![0.0f64; s.len()];
    for k in 0..levels {
        let level = k as f64 * h;
        // Only levels some centre's interpolation reads.
        if !weights
            .par_iter()
            .any(|&(first, _)| first != usize::MAX && (first..first + 4).contains(&k))
        {
            continue;
        }
        fn_.par_iter_mut()
            .zip(fd.par_iter_mut())
            .zip(s.par_iter().zip(m.par_iter()))
            .for_each(|((n, d), (&s, &m))| {
                if s.is_nan() {
                    (*n, *d) = (0.0, 0.0);
                } else {
                    let w = range_weight(s - level, inv);
                    *n = round_fixed(w * m * scale);
                    *d = round_fixed(w * scale);
                }
            });
        let sn = mask_sums(sums, params, &fn_, shape, Side::Numerator)?;
        let sd = mask_sums(sums, params, &fd, shape, Side::Divisor)?;
        num.par_iter_mut()
            .zip(den.par_iter_mut())
            .zip(weights.par_iter())
            .zip(sn.par_iter().zip(sd.par_iter()))
            .for_each(|(((num, den), &(first, w)), (&a, &b))| {
                if first != usize::MAX && (first..first + 4).contains(&k) {
                    let l = w[k - first];
                    *num += l * a;
                    *den += l * b;
                }
            });
    }
    if params.boundary == BoundaryMode::Zero {
        // Invalid neighbours weigh their spatial weight: the full weight less the valid one's.
        let valid: Vec<f64> = s.par_iter().map(|v| (!v.is_nan()) as u8 as f64).collect();
        let counted = mask_sums(sums, params, &valid, shape, Side::Divisor)?;
        let full = mask.full_weight();
        den.par_iter_mut()
            .zip(counted.par_iter())
            .for_each(|(d, &c)| *d += (full - c) * scale);
    }
    Ok(num
        .par_iter()
        .zip(den.par_iter())
        .zip(centre.par_iter())
        .map(|((&a, &b), &t)| {
            if t.is_nan() || b <= 0.0 {
                f32::NAN
            } else {
                (a / b).clamp(0.0, 1.0) as f32
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sampling w_r at `levels` nodes and Lagrange's cubic through them (the level kernel's
    /// approximation): its largest error over s, t ∈ [0, 1].
    fn sampled_error(levels: usize, sigma: f64) -> f64 {
        let w = |d: f64| (-d * d / (2.0 * sigma * sigma)).exp();
        let mut err = 0f64;
        for i in 0..=200 {
            let t = i as f64 / 200.0;
            for q in 0..=400 {
                let s = q as f64 / 400.0;
                let (first, l) = cubic(s, levels);
                let node = |j: usize| (first + j) as f64 / (levels - 1) as f64;
                let approx: f64 = (0..4).map(|j| l[j] * w(node(j) - t)).sum();
                err = err.max((approx - w(s - t)).abs());
            }
        }
        err
    }

    #[test]
    fn the_histogram_basis_fits_the_range_weight_ten_times_closer_than_sampling() {
        for (b, sigma) in [(16, 0.2), (24, 0.1), (40, 0.05)] {
            let (fit, _) = super::super::bilateral_basis::worst_error(b, sigma);
            let sampled = sampled_error(b, sigma);
            eprintln!("B {b} σr {sigma}: fit {fit:.1e}, sampled {sampled:.1e}");
            assert!(
                10.0 * fit < sampled,
                "B {b} σr {sigma}: {fit:e} against {sampled:e}"
            );
        }
    }

    #[test]
    fn the_cubic_is_exact_at_levels_and_sums_to_one() {
        for levels in [4, 5, 9] {
            for k in 0..levels {
                let t = k as f64 / (levels - 1) as f64;
                let (first, w) = cubic(t, levels);
                assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                for (j, &wj) in w.iter().enumerate() {
                    let want = if first + j == k { 1.0 } else { 0.0 };
                    assert!((wj - want).abs() < 1e-12, "{levels} {k}: {w:?}");
                }
            }
        }
    }
}
