//! From amplitudes to what the kernels sum: the tile and the output window, visibility M(S(a))
//! per voxel (0 where invalid) in fixed point, and a validity field.
//!
//! Exact kernels sum *fixed-point* visibility: round(M·2^k) held in f64 (or u64), with k chosen
//! from the mask's size so that every partial sum stays below 2^53. Integer sums do not depend
//! on the order of summation, so a running sum, a prefix sum, the cached sweep and a brute
//! force give the same bits, whatever the bricking and the thread count. The quantisation
//! costs at most 2^-(k+1) per value, absolute: 1.4e-14 at r = 2, 9e-13 at r = 8, 6e-11 at
//! r = 32 (a (65)³ box). A constant region is therefore exact to that quantum: bit-exact
//! wherever M is a multiple of 2^-k (every f32 visibility ≥ 2^(23−k)).

use ndarray::ArrayView3;
use rayon::prelude::*;

use super::mapping::{Mapping, Normalisation};
use super::scratch;

/// A tile of amplitudes: `data` (NaN or ±Inf = invalid, and NaN outside the volume) whose voxel
/// (0,0,0) sits at `origin` in a volume of shape `volume`.
#[derive(Clone, Copy)]
pub struct Tile<'a> {
    pub data: ArrayView3<'a, f32>,
    pub origin: [isize; 3],
    pub volume: [usize; 3],
}

/// Output window: voxel (0,0,0) of the output is voxel `offset` of the field; `shape` voxels.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    pub offset: [usize; 3],
    pub shape: [usize; 3],
}

/// What the kernels read: flat C-order fields of the tile's shape.
pub struct Fields {
    pub shape: [usize; 3],
    /// Visibility (times `scale`, rounded, for the exact kernels); 0 where invalid.
    pub v: Vec<f64>,
    /// 1 where valid, 0 where not (only when asked for).
    pub valid: Vec<f64>,
    /// The fixed-point scale 2^k, or 1 for unquantised values.
    pub scale: f64,
    /// Invalid voxels (NaN/Inf) inside the volume, in the tile.
    pub invalid_inside: u64,
    /// Voxels of the tile outside the volume.
    pub outside: u64,
}

/// The fixed-point scale for sums over masks of `voxels` voxels: 2^k with
/// k = 52 − ⌈log2 voxels⌉, so that a sum of `voxels` values ≤ 2^k stays exact in f64 (k = 45
/// for r = 2, 39 for r = 8, 33 for r = 32: a quantum of 2^-k, at most 1.2e-10).
pub fn fixed_point_scale(voxels: u64) -> f64 {
    let bits = 64 - (voxels.max(1) - 1).leading_zeros() as i32; // ⌈log2⌉
    2f64.powi(52 - bits)
}

/// Nearest integer of a value in [0, 2^52) (ties to even), without a libm call.
#[inline]
pub fn round_fixed(x: f64) -> f64 {
    const BIG: f64 = 4503599627370496.0; // 2^52
    (x + BIG) - BIG
}

/// Whether a raw amplitude is a valid sample.
#[inline]
pub fn is_valid(a: f32) -> bool {
    a.is_finite()
}

/// M(S(a)) of one amplitude, 0 where it is invalid: the one formula every kernel quantises
/// (`linear`: the mapping is the identity, tested once by the caller, not per voxel).
#[inline(always)]
pub fn visibility_of(a: f32, norm: Normalisation, mapping: &Mapping, linear: bool) -> f64 {
    let s = norm.apply(a as f64);
    let m = if linear { s } else { mapping.visibility(s) };
    if is_valid(a) {
        m
    } else {
        0.0
    }
}

/// Whether a mapping is the identity on S (so kernels skip calling it).
pub fn is_linear(mapping: &Mapping) -> bool {
    matches!(mapping, Mapping::Linear | Mapping::Distance { .. })
}

/// Maps the tile's amplitudes to visibility. `scale`: Some(2^k) for fixed point. The validity
/// field is left empty ([`validity`] builds it where a divisor needs it).
pub fn prepare(tile: &Tile, norm: Normalisation, mapping: &Mapping, scale: Option<f64>) -> Fields {
    let d = tile.data;
    let shape = [d.shape()[0], d.shape()[1], d.shape()[2]];
    let plane = shape[1] * shape[2];
    let mut v = scratch::take(shape[0] * plane);
    let linear = is_linear(mapping);
    if plane > 0 {
        v.par_chunks_mut(plane).enumerate().for_each(|(x, vp)| {
            for y in 0..shape[1] {
                let row = d.slice(ndarray::s![x, y, ..]);
                let out = &mut vp[y * shape[2]..(y + 1) * shape[2]];
                for (o, &a) in out.iter_mut().zip(row.iter()) {
                    let m = visibility_of(a, norm, mapping, linear);
                    *o = match scale {
                        Some(s) => round_fixed(m * s),
                        None => m,
                    };
                }
            }
        });
    }
    let (invalid_inside, outside) = count_invalid(tile);
    Fields {
        shape,
        v,
        valid: Vec::new(),
        scale: scale.unwrap_or(1.0),
        invalid_inside,
        outside,
    }
}

/// (invalid voxels inside the volume, voxels outside it) of a tile.
pub fn count_invalid(tile: &Tile) -> (u64, u64) {
    let d = tile.data;
    let inside = |a: usize, i: usize| {
        let c = tile.origin[a] + i as isize;
        c >= 0 && (c as usize) < tile.volume[a]
    };
    let per_plane: Vec<(u64, u64)> = (0..d.shape()[0])
        .into_par_iter()
        .map(|x| {
            let (mut invalid, mut outside) = (0u64, 0u64);
            for y in 0..d.shape()[1] {
                let row = d.slice(ndarray::s![x, y, ..]);
                let bad = row.iter().filter(|a| !is_valid(**a)).count() as u64;
                if bad == 0 {
                    continue;
                }
                if inside(0, x) && inside(1, y) {
                    for (z, a) in row.iter().enumerate() {
                        if !is_valid(*a) {
                            if inside(2, z) {
                                invalid += 1;
                            } else {
                                outside += 1;
                            }
                        }
                    }
                } else {
                    outside += bad;
                }
            }
            (invalid, outside)
        })
        .collect();
    per_plane.iter().fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// 1 where the tile's voxel is valid, 0 where not.
pub fn validity(tile: &Tile) -> Vec<f64> {
    let d = tile.data;
    let mut valid = scratch::take(d.len());
    match d.as_slice() {
        Some(data) => {
            let rows = d.shape()[2].max(1);
            valid
                .par_chunks_mut(rows)
                .zip(data.par_chunks(rows))
                .for_each(|(o, a)| {
                    for (o, &a) in o.iter_mut().zip(a) {
                        *o = is_valid(a) as u8 as f64;
                    }
                });
        }
        None => {
            for (o, &a) in valid.iter_mut().zip(d.iter()) {
                *o = is_valid(a) as u8 as f64;
            }
        }
    }
    valid
}

/// The per-axis count of in-volume offsets of a box of radius r around interior index i, for
/// an output window starting at volume coordinate `start` on an axis of length `n`.
pub fn axis_counts(start: isize, len: usize, r: usize, n: usize) -> Vec<f64> {
    (0..len)
        .map(|i| {
            let c = start + i as isize;
            let lo = (c - r as isize).max(0);
            let hi = (c + r as isize).min(n as isize - 1);
            (hi - lo + 1).max(0) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_keeps_sums_below_2_53() {
        assert_eq!(fixed_point_scale(125), 2f64.powi(45));
        for big in [1u64, 2, 125, 201u64.pow(3), 2049u64.pow(3)] {
            assert!(big as f64 * fixed_point_scale(big) <= 2f64.powi(52));
        }
    }

    #[test]
    fn axis_counts_clip_at_the_volume() {
        assert_eq!(axis_counts(0, 4, 1, 4), vec![2.0, 3.0, 3.0, 2.0]);
        assert_eq!(axis_counts(0, 2, 5, 2), vec![2.0, 2.0]);
    }
}
