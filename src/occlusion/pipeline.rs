//! The kernel pipeline, in the order it runs, called from here only: the parameters resolved
//! ([`super::params`]), the tile's fields prepared ([`super::prepare`]: visibility in fixed
//! point, validity), the kernel's sums, and the division ([`super::divide`]). The box sweep
//! fuses the three for speed (it maps and divides as it sweeps, with the same formulas). One
//! entry point per unit of work: [`occlusion_tile`] computes the interior of a tile that
//! carries a halo of the mask's radii, [`occlusion_into`] a box of a volume from the voxels
//! around it (what the store driver feeds it brick by brick), [`occlusion_of`] a whole
//! in-memory volume.

use ndarray::{Array3, ArrayView3};
use rayon::prelude::*;

use super::bilateral;
use super::box_sweep::{box_sweep_into, Divisor, SweepSpec};
use super::brute::brute_sums;
use super::divide::{box_counts, finish_into, Denominator};
use super::mask::MaskShape;
use super::occlusion_cached::{cached_sums, Accumulator};
use super::params::{Algorithm, BoundaryMode, Params, ParamsError};
use super::prepare::{
    axis_counts, count_invalid, fixed_point_scale, is_valid, prepare, validity, Tile, Window,
};
use super::scratch;
use super::sums::{CpuSums, Sums};

/// Counters from one tile: what was computed, and what was skipped as invalid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct TileReport {
    /// Output voxels written (valid or NaN).
    pub voxels: u64,
    /// Output voxels whose centre is invalid (NaN/Inf samples, missing traces): NaN out.
    pub invalid: u64,
    /// Samples the kernel took (brute and cached: the thesis's "texture samples").
    pub samples: u64,
    /// Cached sweep: steps in each of the four phases.
    pub phases: [u64; 4],
}

/// Occlusion of the tile's interior: `tile.data` must carry a halo of the mask's radii on every
/// side (NaN outside the volume). Returns the interior (shape: tile − 2·radii).
/// Tiles are meant to run in parallel, so the box sweep cuts a tile into strips only where it
/// is wide (about 128 crosslines each); [`occlusion_tile_in`] asks for more.
pub fn occlusion_tile(
    tile: &Tile,
    params: &Params,
) -> Result<(Array3<f32>, TileReport), ParamsError> {
    occlusion_tile_in(tile, params, 1)
}

/// [`occlusion_tile`] with the box sweep cut into `strips` crossline strips (1 when tiles
/// already run in parallel: each strip re-reads its own halo rows).
pub fn occlusion_tile_in(
    tile: &Tile,
    params: &Params,
    strips: usize,
) -> Result<(Array3<f32>, TileReport), ParamsError> {
    let r = params.mask.radii;
    let window = Window {
        offset: r,
        shape: [0, 1, 2].map(|a| tile.data.shape()[a].saturating_sub(2 * r[a])),
    };
    compute(tile, params, window, strips)
}

/// Occlusion of the box `out_start .. out_start + out.shape()` of a volume (global indices),
/// written into `out`. `tile` holds the voxels around it: at least the part of the box grown
/// by the mask's radii that lies inside the volume (what lies outside is invalid, stored or
/// not). The same bits as [`occlusion_tile`] on the box with a NaN halo; the box sweep reads
/// the tile in place, other kernels get a NaN-haloed copy.
pub fn occlusion_into(
    tile: &Tile,
    params: &Params,
    out_start: [usize; 3],
    mut out: ndarray::ArrayViewMut3<f32>,
    strips: usize,
) -> Result<TileReport, ParamsError> {
    let algorithm = params.resolved_algorithm()?;
    if params.is_box_sweep(algorithm) {
        let scale = fixed_point_scale(params.mask.box_voxels());
        let has_invalid = || count_invalid(tile).0 > 0;
        return Ok(box_by_sweep(
            tile.data,
            tile.origin,
            out_start,
            tile.volume,
            params,
            scale,
            strips,
            has_invalid,
            out,
        ));
    }
    let n = [out.shape()[0], out.shape()[1], out.shape()[2]];
    let (haloed, origin) = haloed(tile, out_start, n, params.mask.radii);
    let t = Tile {
        data: haloed.view(),
        origin,
        volume: tile.volume,
    };
    let (o, report) = occlusion_tile_in(&t, params, strips)?;
    out.assign(&o);
    Ok(report)
}

/// The box `out_start .. out_start + n` of a volume grown by `r` on every side, copied from
/// `tile` (NaN where the tile or the volume has nothing), and the global index of its first
/// voxel: a tile for [`occlusion_tile_in`] from what [`occlusion_into`] is given.
pub fn haloed(
    tile: &Tile,
    out_start: [usize; 3],
    n: [usize; 3],
    r: [usize; 3],
) -> (Array3<f32>, [isize; 3]) {
    let origin = [0, 1, 2].map(|a| out_start[a] as isize - r[a] as isize);
    let mut haloed = Array3::from_elem([0, 1, 2].map(|a| n[a] + 2 * r[a]), f32::NAN);
    let span = |a: usize| {
        let lo = origin[a].max(tile.origin[a]).max(0);
        let hi = (origin[a] + (n[a] + 2 * r[a]) as isize)
            .min(tile.origin[a] + tile.data.shape()[a] as isize)
            .min(tile.volume[a] as isize)
            .max(lo);
        (lo, hi)
    };
    let [x, y, z] = [span(0), span(1), span(2)];
    let at = |(lo, hi): (isize, isize), o: isize| (lo - o) as usize..(hi - o) as usize;
    haloed
        .slice_mut(ndarray::s![
            at(x, origin[0]),
            at(y, origin[1]),
            at(z, origin[2])
        ])
        .assign(&tile.data.slice(ndarray::s![
            at(x, tile.origin[0]),
            at(y, tile.origin[1]),
            at(z, tile.origin[2])
        ]));
    (haloed, origin)
}

/// Occlusion of a whole in-memory volume (tests, benches, small surveys). The brute force and
/// the cached sweep read it as it is, as the thesis did (the mask starts outside the volume);
/// the other kernels get a NaN halo.
pub fn occlusion_of(
    volume: ArrayView3<f32>,
    params: &Params,
) -> Result<(Array3<f32>, TileReport), ParamsError> {
    let shape = [volume.shape()[0], volume.shape()[1], volume.shape()[2]];
    let algorithm = params.resolved_algorithm()?;
    if params.is_box_sweep(algorithm) {
        let scale = fixed_point_scale(params.mask.box_voxels());
        let has_invalid = || match volume.as_slice() {
            Some(v) => v.par_iter().any(|a| !is_valid(*a)),
            None => volume.iter().any(|a| !is_valid(*a)),
        };
        let strips = rayon::current_num_threads();
        let mut out = scratch::output_zeros(shape);
        let report = box_by_sweep(
            volume,
            [0; 3],
            [0; 3],
            shape,
            params,
            scale,
            strips,
            has_invalid,
            out.view_mut(),
        );
        return Ok((out, report));
    }
    match algorithm {
        // The histogram sweep reads its halo as virtual invalid voxels: no padded copy.
        Algorithm::Brute | Algorithm::Cached(_) | Algorithm::Histogram(_) => compute(
            &Tile {
                data: volume,
                origin: [0; 3],
                volume: shape,
            },
            params,
            Window {
                offset: [0; 3],
                shape,
            },
            rayon::current_num_threads(),
        ),
        _ => {
            let r = params.mask.radii;
            let mut padded = Array3::from_elem([0, 1, 2].map(|a| shape[a] + 2 * r[a]), f32::NAN);
            padded
                .slice_mut(ndarray::s![
                    r[0]..r[0] + shape[0],
                    r[1]..r[1] + shape[1],
                    r[2]..r[2] + shape[2]
                ])
                .assign(&volume);
            occlusion_tile(
                &Tile {
                    data: padded.view(),
                    origin: r.map(|r| -(r as isize)),
                    volume: shape,
                },
                params,
            )
        }
    }
}

fn compute(
    tile: &Tile,
    params: &Params,
    window: Window,
    strips: usize,
) -> Result<(Array3<f32>, TileReport), ParamsError> {
    compute_with(tile, params, window, strips, &CpuSums)
}

/// The pipeline over a tile with its halo ([`occlusion_tile_in`]'s contract), the column and
/// convolution sums taken by `sums`.
pub fn compute_with<S: Sums>(
    tile: &Tile,
    params: &Params,
    window: Window,
    strips: usize,
    sums: &S,
) -> Result<(Array3<f32>, TileReport), S::Error> {
    let algorithm = params.resolved_algorithm()?;
    if let Some(sigma) = params.mask.range_sigma {
        let o = match algorithm {
            Algorithm::Levels(b) => bilateral::levels(tile, params, window, sigma, b, sums)?,
            Algorithm::Histogram(b) => bilateral::histogram(tile, params, window, sigma, b, strips),
            _ => bilateral::brute(tile, params, window, sigma),
        };
        let invalid = o.iter().filter(|v| v.is_nan()).count() as u64;
        let out = Array3::from_shape_vec(window.shape, o).expect("the window's voxels");
        let report = TileReport {
            voxels: out.len() as u64,
            invalid,
            ..TileReport::default()
        };
        return Ok((out, report));
    }
    let mask = &params.effective_mask();
    let normalized = params.boundary == BoundaryMode::Normalized;
    let box_sweep = params.is_box_sweep(algorithm);
    let exact = box_sweep
        || matches!(
            algorithm,
            Algorithm::Columns | Algorithm::Cached(Accumulator::Integer)
        );
    let scale = exact.then(|| fixed_point_scale(mask.box_voxels()));
    if box_sweep {
        let start = [0, 1, 2].map(|a| (tile.origin[a] + window.offset[a] as isize).max(0) as usize);
        let has_invalid = || count_invalid(tile).0 > 0;
        let mut out = scratch::output_zeros(window.shape);
        let report = box_by_sweep(
            tile.data,
            tile.origin,
            start,
            tile.volume,
            params,
            scale.expect("exact"),
            strips,
            has_invalid,
            out.view_mut(),
        );
        return Ok((out, report));
    }
    let mut p = prepare(tile, params.norm, &params.mapping, scale);
    let gauss = matches!(mask.shape, MaskShape::Gauss { .. });
    if normalized
        && (matches!(algorithm, Algorithm::Brute | Algorithm::Cached(_))
            || gauss
            || p.invalid_inside > 0
            || p.outside > 0)
    {
        p.valid = validity(tile);
    }
    let mut report = TileReport {
        voxels: window.shape.iter().product::<usize>() as u64,
        invalid: 0,
        ..TileReport::default()
    };
    let mut den_field: Option<Vec<f64>> = None;
    // The constant divisor and the fixed-point scale the finish uses (the thesis's f32 sweep
    // changes both).
    let mut divide_by = mask.full_weight();
    let mut finish_scale = p.scale;
    let num: Vec<f64> = match algorithm {
        Algorithm::Brute => {
            let (num, den, samples) = brute_sums(
                &p.v,
                normalized.then_some(&p.valid[..]),
                p.shape,
                window,
                mask,
            );
            report.samples = samples;
            if normalized {
                den_field = Some(den);
            }
            num
        }
        Algorithm::Cached(acc) => {
            let (num, phases) =
                cached_sums(&p.v, p.shape, window, mask.radii, acc, mask.full_weight());
            report.samples = phases.samples;
            report.phases = phases.steps;
            let counts = || {
                let i = Accumulator::Integer;
                cached_sums(&p.valid, p.shape, window, mask.radii, i, 1.0).0
            };
            if acc == Accumulator::F32 {
                // The thesis's arithmetic already divided by N: undo it only to divide by the
                // valid count instead.
                divide_by = 1.0;
                finish_scale = if normalized {
                    1.0 / mask.full_weight()
                } else {
                    1.0
                };
                if normalized {
                    den_field = Some(counts());
                }
            } else if normalized {
                den_field = Some(box_counts(&p, tile, window, mask.radii, || {
                    Ok::<_, S::Error>(counts())
                })?);
            }
            num
        }
        Algorithm::Separable => {
            // Unweighted boxes went to the sweep above: these are Gaussians or distance weights.
            let w = params.weights_1d().expect("weighted separable mask");
            let num = sums.convolve(&p.v, p.shape, [&w[0][..], &w[1][..], &w[2][..]])?;
            if normalized {
                den_field = Some(match mask.shape {
                    MaskShape::Box => box_counts(&p, tile, window, mask.radii, || {
                        sums.running(&p.valid, p.shape, mask.radii)
                    })?,
                    // The divisor carries the mask's weights only, not the distance's.
                    MaskShape::Gauss { sigma } => {
                        let g = [0, 1, 2].map(|a| mask.axis_weights(a, sigma));
                        sums.convolve(&p.valid, p.shape, [&g[0][..], &g[1][..], &g[2][..]])?
                    }
                    MaskShape::Ellipsoid => unreachable!("not separable"),
                });
            }
            num
        }
        Algorithm::Columns => {
            let num = sums.columns(&p.v, p.shape, mask)?;
            if normalized {
                // Without invalid voxels in the tile, every count is the full weight.
                if p.invalid_inside > 0 || p.outside > 0 {
                    den_field = Some(sums.columns(&p.valid, p.shape, mask)?);
                }
            }
            num
        }
        Algorithm::Auto | Algorithm::Levels(_) | Algorithm::Histogram(_) => {
            unreachable!("resolved, or bilateral")
        }
    };
    let mut out = Array3::from_elem(window.shape, f32::NAN);
    let den = match &den_field {
        Some(d) => Denominator::Field(d),
        None => Denominator::Constant(divide_by),
    };
    finish_into(&mut out, &num, den, finish_scale, tile, window);
    report.invalid = out.iter().filter(|o| o.is_nan()).count() as u64;
    scratch::give(num);
    if let Some(d) = den_field {
        scratch::give(d);
    }
    scratch::give(std::mem::take(&mut p.v));
    scratch::give(std::mem::take(&mut p.valid));
    Ok((out, report))
}

/// The box sweep over the output box `out_start .. out_start + out.shape()` (global indices,
/// inside the volume) from `data`, whose first voxel is global index `data_origin`. The data
/// need hold only the part of the output's haloed box that lies inside the volume: the rest
/// is invalid, and the sweep sees it as a virtual halo (never stored, summed as zeros), which
/// gives the same sums as a stored halo of NaN.
#[allow(clippy::too_many_arguments)]
fn box_by_sweep(
    data: ArrayView3<f32>,
    data_origin: [isize; 3],
    out_start: [usize; 3],
    volume: [usize; 3],
    params: &Params,
    scale: f64,
    strips: usize,
    has_invalid: impl FnOnce() -> bool,
    out: ndarray::ArrayViewMut3<f32>,
) -> TileReport {
    let r = params.mask.radii;
    let n = [out.shape()[0], out.shape()[1], out.shape()[2]];
    // Sums never need more of an axis than the volume holds.
    let r_sum = [0, 1, 2].map(|a| r[a].min(volume[a].saturating_sub(1)));
    let mut keep = [(0usize, 0usize); 3];
    let mut lo = [0usize; 3];
    let mut hi = [0usize; 3];
    for a in 0..3 {
        let need = (
            out_start[a] as isize - r_sum[a] as isize,
            (out_start[a] + n[a] + r_sum[a]) as isize,
        );
        let end = data_origin[a] + data.shape()[a] as isize;
        let k = (
            need.0.max(0).max(data_origin[a]),
            need.1.min(volume[a] as isize).min(end),
        );
        debug_assert!(
            need.0.max(0) >= data_origin[a] && need.1.min(volume[a] as isize) <= end,
            "the data hold the output's haloed box inside the volume"
        );
        keep[a] = (
            (k.0 - data_origin[a]) as usize,
            (k.1 - data_origin[a]).max(k.0 - data_origin[a]) as usize,
        );
        lo[a] = (k.0 - need.0) as usize;
        hi[a] = (need.1 - k.1.max(k.0)) as usize;
    }
    let data = data.slice_move(ndarray::s![
        keep[0].0..keep[0].1,
        keep[1].0..keep[1].1,
        keep[2].0..keep[2].1
    ]);
    let start = out_start.map(|s| s as isize);
    let counts: [Vec<f64>; 3] = [0, 1, 2].map(|a| axis_counts(start[a], n[a], r[a], volume[a]));
    let divisor = match params.boundary {
        BoundaryMode::Zero => Divisor::Constant(params.mask.full_weight()),
        BoundaryMode::Normalized if !has_invalid() => Divisor::Separable(&counts),
        BoundaryMode::Normalized => Divisor::Counted,
    };
    let spec = SweepSpec {
        norm: params.norm,
        mapping: &params.mapping,
        scale,
        radii: r_sum,
        divisor,
    };
    let invalid = box_sweep_into(data, lo, hi, &spec, strips, out);
    TileReport {
        voxels: n.iter().product::<usize>() as u64,
        invalid,
        ..TileReport::default()
    }
}
