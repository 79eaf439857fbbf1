//! From amplitudes to what the kernels sum: visibility M(S(a)) per voxel (0 where invalid), a
//! validity field, and the final division.
//!
//! Exact kernels sum *fixed-point* visibility: round(M·2^k) held in f64 (or u64), with k chosen
//! from the mask's size so that every partial sum stays below 2^53. Integer sums do not depend
//! on the order of summation, so a running sum, a prefix sum, the cached sweep and a brute
//! force give the same bits, whatever the bricking and the thread count. The quantisation
//! costs at most 2^-(k+1) ≤ 1.2e-10 per value (k ≤ 32 up to masks of 2^20 voxels).

use ndarray::ArrayView3;
use rayon::prelude::*;

use super::mapping::{Mapping, Normalisation};

/// A tile of amplitudes: `data` (NaN or ±Inf = invalid, and NaN outside the volume) whose voxel
/// (0,0,0) sits at `origin` in a volume of shape `volume`.
#[derive(Clone, Copy)]
pub struct Tile<'a> {
    pub data: ArrayView3<'a, f32>,
    pub origin: [isize; 3],
    pub volume: [usize; 3],
}

/// What the kernels read: flat C-order fields of the tile's shape.
pub struct Prepared {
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
/// k = min(32, 52 − ⌈log2 voxels⌉), so that a sum of `voxels` values ≤ 2^k stays exact in f64.
pub fn fixed_point_scale(voxels: u64) -> f64 {
    let bits = 64 - (voxels.max(1) - 1).leading_zeros() as i32; // ⌈log2⌉
    let k = (52 - bits).min(32);
    2f64.powi(k)
}

/// Whether a raw amplitude is a valid sample.
#[inline]
pub fn is_valid(a: f32) -> bool {
    a.is_finite()
}

/// Maps the tile's amplitudes to visibility. `scale`: Some(2^k) for fixed point.
pub fn prepare(
    tile: &Tile,
    norm: Normalisation,
    mapping: &Mapping,
    scale: Option<f64>,
    want_valid: bool,
) -> Prepared {
    let d = tile.data;
    let shape = [d.shape()[0], d.shape()[1], d.shape()[2]];
    let plane = shape[1] * shape[2];
    let n = shape[0] * plane;
    let mut v = vec![0.0; n];
    let mut valid = if want_valid { vec![0.0; n] } else { Vec::new() };
    let s = scale.unwrap_or(1.0);
    let inside = |a: usize, i: usize| {
        let c = tile.origin[a] + i as isize;
        c >= 0 && (c as usize) < tile.volume[a]
    };
    let valid_planes: Vec<&mut [f64]> = if want_valid {
        valid.chunks_mut(plane.max(1)).collect()
    } else {
        (0..shape[0]).map(|_| <&mut [f64]>::default()).collect()
    };
    let counts: Vec<(u64, u64)> = v
        .par_chunks_mut(plane.max(1))
        .zip(valid_planes.into_par_iter())
        .enumerate()
        .map(|(x, (vp, validp))| {
            let (mut invalid, mut outside) = (0u64, 0u64);
            let x_in = inside(0, x);
            for y in 0..shape[1] {
                let xy_in = x_in && inside(1, y);
                let row = d.slice(ndarray::s![x, y, ..]);
                for (z, &a) in row.iter().enumerate() {
                    let i = y * shape[2] + z;
                    if is_valid(a) {
                        let m = mapping.visibility(norm.apply(a as f64));
                        vp[i] = if scale.is_some() { (m * s).round() } else { m };
                        if want_valid {
                            validp[i] = 1.0;
                        }
                    } else if xy_in && inside(2, z) {
                        invalid += 1;
                    } else {
                        outside += 1;
                    }
                }
            }
            (invalid, outside)
        })
        .collect();
    Prepared {
        shape,
        v,
        valid,
        scale: s,
        invalid_inside: counts.iter().map(|c| c.0).sum(),
        outside: counts.iter().map(|c| c.1).sum(),
    }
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

/// O = (num / scale) / den where the centre voxel is valid, NaN where it is not (or where no
/// weight is left to divide by).
pub fn finish(
    num: &[f64],
    den: Denominator<'_>,
    scale: f64,
    centre_valid: impl Fn(usize) -> bool + Sync,
    out: &mut [f32],
) {
    let inv = 1.0 / scale; // a power of two: exact
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let d = match &den {
            Denominator::Constant(c) => *c,
            Denominator::Field(f) => f[i],
        };
        *o = if centre_valid(i) && d > 0.0 {
            ((num[i] * inv) / d) as f32
        } else {
            f32::NAN
        };
    });
}

/// The divisor: the full mask weight (`zero` boundary) or a per-voxel weight of valid voxels.
pub enum Denominator<'a> {
    Constant(f64),
    Field(&'a [f64]),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_keeps_sums_below_2_53() {
        assert_eq!(fixed_point_scale(125), 2f64.powi(32));
        let big = 201u64.pow(3);
        let s = fixed_point_scale(big);
        assert!(big as f64 * s <= 2f64.powi(53));
        assert!(s >= 2f64.powi(28));
    }

    #[test]
    fn axis_counts_clip_at_the_volume() {
        assert_eq!(axis_counts(0, 4, 1, 4), vec![2.0, 3.0, 3.0, 2.0]);
        assert_eq!(axis_counts(0, 2, 5, 2), vec![2.0, 2.0]);
    }
}
