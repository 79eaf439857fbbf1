//! The final step of every kernel: the divisor — the full mask weight (`zero`), per-axis
//! in-volume counts multiplied, or the valid weight summed per voxel (`normalized`) — and
//! O = (sum / 2^k) / divisor where the centre is valid, NaN where it is not.

use ndarray::{Array3, ArrayView3};
use rayon::prelude::*;

use super::prepare::{axis_counts, is_valid, Fields, Tile, Window};

/// The divisor: the full mask weight (`zero` boundary) or a per-voxel weight of valid voxels.
pub enum Denominator<'a> {
    Constant(f64),
    Field(&'a [f64]),
}

/// O = (num / scale) / den where the centre voxel is valid, NaN where it is not (or where no
/// weight is left to divide by). `centre` is the tile's data over the output window.
pub fn finish(
    num: &[f64],
    den: Denominator<'_>,
    scale: f64,
    centre: ArrayView3<f32>,
    out: &mut [f32],
) {
    let inv = 1.0 / scale; // a power of two: exact
    let nz = centre.shape()[2].max(1);
    let rows: Vec<_> = centre.rows().into_iter().collect();
    out.par_chunks_mut(nz)
        .zip(rows.into_par_iter())
        .enumerate()
        .for_each(|(r, (o, c))| {
            let base = r * nz;
            for (z, (o, &a)) in o.iter_mut().zip(c.iter()).enumerate() {
                let i = base + z;
                let d = match &den {
                    Denominator::Constant(c) => *c,
                    Denominator::Field(f) => f[i],
                };
                *o = if is_valid(a) && d > 0.0 {
                    ((num[i] * inv) / d) as f32
                } else {
                    f32::NAN
                };
            }
        });
}

/// [`finish`] of the window's sums into `out`, the centres read from the tile.
pub fn finish_into(
    out: &mut Array3<f32>,
    num: &[f64],
    den: Denominator,
    scale: f64,
    tile: &Tile,
    window: Window,
) {
    let (o, w) = (window.offset, window.shape);
    let centre = tile.data.slice(ndarray::s![
        o[0]..o[0] + w[0],
        o[1]..o[1] + w[1],
        o[2]..o[2] + w[2]
    ]);
    finish(
        num,
        den,
        scale,
        centre,
        out.as_slice_mut().expect("standard layout"),
    );
}

/// O of a centre amplitude `a` from its box sum (fixed point) with a constant divisor:
/// `f` = 2^-k / divisor, one multiplication; NaN where the centre is invalid.
#[inline(always)]
pub fn scaled(sum: f64, f: f64, a: f32) -> f32 {
    if is_valid(a) {
        (sum * f) as f32
    } else {
        f32::NAN
    }
}

/// O of a centre amplitude `a` from its box sum (fixed point, `inv` = 2^-k) and its own
/// divisor `d` (valid weight); NaN where the centre is invalid or nothing valid is around it.
#[inline(always)]
pub fn divided(sum: f64, inv: f64, a: f32, d: f64) -> f32 {
    if is_valid(a) && d > 0.0 {
        ((sum * inv) / d) as f32
    } else {
        f32::NAN
    }
}

/// Valid-voxel counts of a box: the product of per-axis in-volume counts when the tile holds
/// no invalid voxel inside the volume (exact integers either way), else `count`.
pub fn box_counts<E>(
    p: &Fields,
    tile: &Tile,
    window: Window,
    radii: [usize; 3],
    count: impl FnOnce() -> Result<Vec<f64>, E>,
) -> Result<Vec<f64>, E> {
    if p.invalid_inside > 0 {
        return count();
    }
    let c: Vec<Vec<f64>> = (0..3)
        .map(|a| {
            axis_counts(
                tile.origin[a] + window.offset[a] as isize,
                window.shape[a],
                radii[a],
                tile.volume[a],
            )
        })
        .collect();
    let mut out = Vec::with_capacity(window.shape.iter().product());
    for &cx in &c[0] {
        for &cy in &c[1] {
            for &cz in &c[2] {
                out.push(cx * cy * cz);
            }
        }
    }
    Ok(out)
}
