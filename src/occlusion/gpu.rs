//! Occlusion's box sums on the GPU, over the shared [`crate::gpu`] context: the running sums
//! of `shaders/occlusion_box.wgsl` (CPU twin [`super::occlusion_box`]) and the thesis's cached
//! sweep of `shaders/occlusion_cached.wgsl` (CPU twin [`super::occlusion_cached`]'s Integer
//! accumulator). Tiles too large for the adapter's limits or the `--vram` budget are split,
//! each part with its own halo.
//!
//! The visibility is quantised on the CPU as the CPU kernels do (round(M·2^k), an integer below
//! 2^53: the mapping runs in f64, which GPUs without SHADER_F64 lack), uploaded as 64-bit
//! integers emulated in pairs of u32 (no SHADER_INT64 needed), summed on the device and read
//! back; the CPU divides with the CPU kernels' own formulas ([`super::divide`]). The sums are
//! the same integers, so the result is the CPU's bit for bit.
//!
//! Several tiles run side by side, each on its own thread: each quantises its tile, waits for
//! room in the budget ([`Ledger`]), uploads, submits and waits for its own submission only, so
//! one tile's upload, quantisation or division overlaps another's compute.

use std::sync::Arc;
use std::time::Instant;

use ndarray::ArrayViewMut3;
use rayon::prelude::*;

use super::divide::{divided, scaled};
pub use super::gpu_dispatch::GpuTimings;
use super::gpu_dispatch::{groups, Dispatcher};
use super::gpu_masks::{MaskPipelines, MaskSums};
use super::occlusion_box::passes;
use super::occlusion_cached::Accumulator;
use super::occlusion_columns::Columns;
use super::params::{Algorithm, BoundaryMode, Params};
use super::pipeline::TileReport;
use super::prepare::{
    axis_counts, fixed_point_scale, is_linear, is_valid, round_fixed, visibility_of, Tile,
};
use crate::gpu::bind::{self, Binding};
use crate::gpu::shaders::{OCCLUSION_BOX, OCCLUSION_CACHED};
use crate::gpu::{AdapterReport, GpuContext, GpuError, Ledger, VramBudget};

/// The cached sweep's tile of output columns per workgroup (8×8), and the largest face that
/// fits its workgroup memory (as in the shader).
const CACHED_TILE: usize = 8;
const CACHED_FACE: usize = 1024;

/// Which GPU kernel computes a request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Running sums along the three axes: O(1) per voxel (the fast path).
    Box,
    /// The thesis's cached sweep: O(r²) per voxel (the baseline).
    Cached,
    /// Ellipsoids and spheres by column prefix sums (`occlusion_columns.wgsl`): exact.
    Columns,
    /// Gaussians and distance weights by three 1D convolutions (`occlusion_conv.wgsl`): f32.
    Conv,
    /// Bilateral masks: intensity levels, each summed by the mask's kernel above.
    Levels,
}

impl Kernel {
    /// The kernel for these parameters: box masks by the separable sweep (`auto`,
    /// `separable`) or the Integer cached sweep (`cached`), ellipsoids and spheres by columns,
    /// Gaussians and distance-weighted boxes by convolutions; the brute force and the thesis's
    /// float accumulators (and so an ellipsoid with a distance weight) are refused.
    pub fn of(params: &Params) -> Result<Kernel, GpuError> {
        let unsupported = |what: String| {
            GpuError::Unsupported(format!("--device gpu computes every mask by its fast kernel (separable, columns, or the Integer cached sweep), not {what}: use --device cpu"))
        };
        let algorithm = params
            .resolved_algorithm()
            .map_err(|e| unsupported(e.to_string()))?;
        match algorithm {
            a if params.is_box_sweep(a) => Ok(Kernel::Box),
            Algorithm::Cached(Accumulator::Integer) => Ok(Kernel::Cached),
            Algorithm::Columns => Ok(Kernel::Columns),
            Algorithm::Separable => Ok(Kernel::Conv),
            Algorithm::Levels(_) => Ok(Kernel::Levels),
            a => Err(unsupported(format!(
                "a {} mask by the {} kernel",
                params.mask.shape.name(),
                match a {
                    Algorithm::Cached(a) => format!("cached {a:?} accumulator"),
                    a => a.name().to_string(),
                }
            ))),
        }
    }

    /// Bytes on the device per voxel of a dispatch's haloed input (buffers and readback).
    fn bytes_per_voxel(self) -> u64 {
        match self {
            Kernel::Box | Kernel::Cached => 24,
            // Values, prefix sums, sums and their readback.
            Kernel::Columns | Kernel::Levels => 32,
            // f32 values, a scratch buffer and the readback.
            Kernel::Conv => 12,
        }
    }
}

/// The occlusion pipelines on a device.
pub struct GpuOcclusion {
    /// The device, the `--vram` ledger and the stage times.
    dev: Dispatcher,
    box_sum: wgpu::ComputePipeline,
    cached: wgpu::ComputePipeline,
    cached_global: wgpu::ComputePipeline,
    /// The column and convolution kernels.
    masks: MaskPipelines,
    layout: wgpu::BindGroupLayout,
    pub adapter: AdapterReport,
    /// Workgroups a dispatch may have along one dimension.
    max_groups: usize,
}

impl GpuOcclusion {
    /// The pipelines on `ctx`'s device. `vram`: a cap on the bytes resident at once (by
    /// default [`VramBudget::DEFAULT`], and at most three storage bindings).
    pub fn new(ctx: Arc<GpuContext>, vram: Option<VramBudget>) -> GpuOcclusion {
        let layout = bind::layout(
            &ctx.device,
            "occlusion",
            &[
                Binding::Uniform,
                Binding::Storage { read_only: true },
                Binding::Storage { read_only: false },
            ],
        );
        let budget = match vram {
            Some(v) => v.bytes(),
            None => VramBudget::DEFAULT.bytes().min(3 * ctx.max_binding()),
        };
        GpuOcclusion {
            box_sum: ctx.compute_pipeline(&OCCLUSION_BOX, "running_sum", &layout),
            cached: ctx.compute_pipeline(&OCCLUSION_CACHED, "cached_sweep", &layout),
            cached_global: ctx.compute_pipeline(&OCCLUSION_CACHED, "cached_sweep_global", &layout),
            masks: MaskPipelines::new(&ctx),
            layout,
            adapter: ctx.adapter.clone(),
            max_groups: ctx.limits.max_compute_workgroups_per_dimension as usize,
            dev: Dispatcher::new(ctx, Ledger::new(budget)),
        }
    }

    /// The `--vram` budget in bytes.
    pub fn vram(&self) -> u64 {
        self.dev.ledger.budget()
    }

    /// The stage times since the last call, reset.
    pub fn take_timings(&self) -> GpuTimings {
        self.dev.take_timings()
    }

    /// Voxels of the largest haloed input one dispatch of `kernel` takes (its buffers and the
    /// readback under the budget, each buffer within a binding; a trace's prefix sums hold
    /// one value more than its samples, so the column kernel leaves a margin).
    pub fn max_voxels(&self, kernel: Kernel) -> usize {
        let binding = self.dev.ctx.max_binding() / 8;
        let binding = match kernel {
            Kernel::Columns => binding / 2,
            _ => binding,
        };
        binding.min(self.vram() / kernel.bytes_per_voxel()) as usize
    }

    /// Whether one dispatch of `kernel` takes an output of shape `n` (workgroups per dimension).
    fn dispatchable(&self, kernel: Kernel, n: [usize; 3]) -> bool {
        match kernel {
            // Lines and voxels run in up to 65535 × 65535 groups of 64: never the limit here.
            Kernel::Box | Kernel::Columns | Kernel::Conv | Kernel::Levels => true,
            Kernel::Cached => {
                n[1].div_ceil(CACHED_TILE) <= self.max_groups
                    && n[2].div_ceil(CACHED_TILE) <= self.max_groups
            }
        }
    }

    fn bind(
        &self,
        uniform: &wgpu::Buffer,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.dev.group(&self.layout, &[uniform, src, dst])
    }

    /// The column sums of `values` (fixed-point integers, C order, `c.dims`): `c.out()` of
    /// them, exact (`occlusion_columns.wgsl`).
    pub fn column_sums(&self, values: &[u64], c: &Columns) -> Result<Vec<u64>, GpuError> {
        self.masks.column_sums(&self.dev, values, c)
    }

    /// The separable sums of `values` (C order, `dims`) with these 1D weights (x, y, z; 2r + 1
    /// each): dims − 2r of them, in f32 (`occlusion_conv.wgsl`).
    pub fn conv_sums(
        &self,
        values: &[f32],
        dims: [usize; 3],
        weights: [&[f32]; 3],
    ) -> Result<Vec<f32>, GpuError> {
        self.masks.conv_sums(&self.dev, values, dims, weights)
    }

    /// The box sums (radii `r`) of `values` (C order, `dims`) by `kernel`: dims − 2r of them,
    /// exact. Safe to call from several threads: each call waits for its own room in the
    /// budget and its own submission, so calls overlap.
    pub fn box_sums(
        &self,
        kernel: Kernel,
        values: &[u64],
        dims: [usize; 3],
        r: [usize; 3],
    ) -> Result<Vec<u64>, GpuError> {
        if matches!(kernel, Kernel::Columns | Kernel::Conv | Kernel::Levels) {
            return Err(GpuError::Unsupported(format!(
                "{kernel:?} sums are not box sums"
            )));
        }
        let out = [0, 1, 2].map(|a| dims[a] - 2 * r[a]);
        let n_out: usize = out.iter().product();
        if n_out == 0 {
            return Ok(Vec::new());
        }
        let t0 = Instant::now();
        let bytes = (values.len() * 8) as u64;
        let out_bytes = (n_out * 8) as u64;
        let scratch = match kernel {
            Kernel::Cached => out_bytes,
            _ => bytes,
        };
        let _held = self.dev.ledger.hold(bytes + scratch + out_bytes);
        let t1 = Instant::now();
        let a = self.dev.storage("values", bytemuck::cast_slice(values));
        let b = self.dev.scratch("sums", scratch);
        let readback = self.dev.ctx.readback_buffer(out_bytes);
        let uniform = |words: &[u32]| self.dev.uniform(words);
        // (pipeline, bind group, workgroups in x and y) of each pass; the result ends in `b`.
        let mut dispatches = Vec::new();
        match kernel {
            Kernel::Box | Kernel::Columns | Kernel::Conv | Kernel::Levels => {
                // The twin's passes, ping-ponging a → b → a → b.
                for (n, (pass, _)) in passes(dims, r).into_iter().enumerate() {
                    let (src, dst) = if n % 2 == 0 { (&a, &b) } else { (&b, &a) };
                    dispatches.push((
                        &self.box_sum,
                        self.bind(&uniform(&pass.words()), src, dst),
                        groups(pass.lines()),
                    ));
                }
            }
            Kernel::Cached => {
                let words = [
                    dims[0], dims[1], dims[2], out[0], out[1], out[2], r[0], r[1], r[2], 0, 0, 0,
                ]
                .map(|w| w as u32);
                let face = (CACHED_TILE + 2 * r[1]) * (CACHED_TILE + 2 * r[2]);
                let pipeline = if face <= CACHED_FACE {
                    &self.cached
                } else {
                    &self.cached_global
                };
                let groups = [out[2], out[1]].map(|n| n.div_ceil(CACHED_TILE) as u32);
                dispatches.push((pipeline, self.bind(&uniform(&words), &a, &b), groups));
            }
        }
        let bytes = self
            .dev
            .submit(&dispatches, (&b, &readback, out_bytes), t0, t1)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

/// [`super::pipeline::occlusion_into`] on the GPU, by the kernel [`Kernel::of`] picks: the same
/// contract, and the same bits for the exact kernels (boxes, the cached sweep, ellipsoids).
pub fn occlusion_into_gpu(
    gpu: &GpuOcclusion,
    tile: &Tile,
    params: &Params,
    out_start: [usize; 3],
    mut out: ArrayViewMut3<f32>,
) -> Result<TileReport, GpuError> {
    let kernel = Kernel::of(params)?;
    let n = [out.shape()[0], out.shape()[1], out.shape()[2]];
    let r = params.mask.radii;
    let volume = tile.volume;
    // The box kernels sum no more of an axis than the volume holds; the others take the full
    // halo (their weights are not a window's).
    let r_sum = match kernel {
        Kernel::Box | Kernel::Cached => [0, 1, 2].map(|a| r[a].min(volume[a].saturating_sub(1))),
        Kernel::Columns | Kernel::Conv | Kernel::Levels => r,
    };
    let dims = [0, 1, 2].map(|a| n[a] + 2 * r_sum[a]);
    // Too large for one dispatch: halves along the longest axis, each with its own halo.
    if dims.iter().product::<usize>() > gpu.max_voxels(kernel) || !gpu.dispatchable(kernel, n) {
        let a = (0..3).max_by_key(|&a| n[a]).expect("three axes");
        if n[a] < 2 {
            return Err(GpuError::Device(format!(
                "a haloed voxel box of {dims:?} exceeds the GPU budget of {} voxels: raise --vram or use --device cpu",
                gpu.max_voxels(kernel)
            )));
        }
        let h = n[a] / 2;
        let (first, second) = out.view_mut().split_at(ndarray::Axis(a), h);
        let mut start2 = out_start;
        start2[a] += h;
        let x = occlusion_into_gpu(gpu, tile, params, out_start, first)?;
        let y = occlusion_into_gpu(gpu, tile, params, start2, second)?;
        return Ok(TileReport {
            voxels: x.voxels + y.voxels,
            invalid: x.invalid + y.invalid,
            ..TileReport::default()
        });
    }
    if matches!(kernel, Kernel::Columns | Kernel::Conv | Kernel::Levels) {
        let sums = MaskSums {
            dev: &gpu.dev,
            masks: &gpu.masks,
            boxes: &|values: &[u64], dims, r| gpu.box_sums(Kernel::Box, values, dims, r),
        };
        return sums.occlusion_into(tile, params, out_start, out);
    }
    let origin = [0, 1, 2].map(|a| out_start[a] as isize - r_sum[a] as isize);
    let scale = fixed_point_scale(params.mask.box_voxels());
    let quantised = quantise(tile, params, origin, dims, scale);
    let sums = gpu.box_sums(kernel, &quantised.values, dims, r_sum)?;
    let counted = params.boundary == BoundaryMode::Normalized && quantised.any_invalid;
    let counts = if counted {
        Some(gpu.box_sums(kernel, &quantised.valid, dims, r_sum)?)
    } else {
        None
    };
    let invalid = divide(
        tile,
        params,
        (origin, r_sum),
        out_start,
        scale,
        (&sums, counts.as_deref()),
        out,
    );
    Ok(TileReport {
        voxels: n.iter().product::<usize>() as u64,
        invalid,
        ..TileReport::default()
    })
}

/// A haloed box's fixed-point visibility and validity (0 outside the volume and the tile).
struct Quantised {
    values: Vec<u64>,
    valid: Vec<u64>,
    /// Whether any voxel of the box inside the volume is invalid.
    any_invalid: bool,
}

/// The box of `dims` at global `origin`, quantised as the CPU kernels quantise it.
fn quantise(
    tile: &Tile,
    params: &Params,
    origin: [isize; 3],
    dims: [usize; 3],
    scale: f64,
) -> Quantised {
    let volume = tile.volume;
    let linear = is_linear(&params.mapping);
    let total: usize = dims.iter().product();
    let mut values = vec![0u64; total];
    let mut valid = vec![0u64; total];
    // The part of each haloed row that lies in the tile's data (outside it: 0, invalid).
    let kspan = {
        let lo = (0isize.max(tile.origin[2]) - origin[2]).max(0) as usize;
        let hi = ((volume[2] as isize).min(tile.origin[2] + tile.data.shape()[2] as isize)
            - origin[2])
            .clamp(lo as isize, dims[2] as isize) as usize;
        lo..hi
    };
    let row_of = |i: usize, j: usize| -> Option<ndarray::ArrayView1<'_, f32>> {
        let g = [origin[0] + i as isize, origin[1] + j as isize];
        if (0..2).any(|a| g[a] < 0 || g[a] >= volume[a] as isize) {
            return None;
        }
        let l = [0, 1].map(|a| g[a] - tile.origin[a]);
        if (0..2).any(|a| l[a] < 0 || l[a] >= tile.data.shape()[a] as isize) {
            return None;
        }
        let k0 = (origin[2] + kspan.start as isize - tile.origin[2]) as usize;
        Some(tile.data.slice(ndarray::s![
            l[0] as usize,
            l[1] as usize,
            k0..k0 + kspan.len()
        ]))
    };
    // Every voxel of the box inside the volume is valid data, or the box holds invalid voxels.
    let inside = |a: usize, lo: isize| {
        let start = lo.max(0);
        let end = (lo + dims[a] as isize).min(volume[a] as isize);
        (end - start).max(0) as usize
    };
    let in_volume = inside(0, origin[0]) * inside(1, origin[1]) * inside(2, origin[2]);
    let plane = dims[1] * dims[2];
    let valid_count: usize = values
        .par_chunks_mut(plane)
        .zip(valid.par_chunks_mut(plane))
        .enumerate()
        .map(|(i, (vals, oks))| {
            let mut count = 0;
            for j in 0..dims[1] {
                let Some(row) = row_of(i, j) else { continue };
                let at = j * dims[2] + kspan.start;
                for ((v, ok), &a) in vals[at..at + kspan.len()]
                    .iter_mut()
                    .zip(&mut oks[at..at + kspan.len()])
                    .zip(row.iter())
                {
                    let m = visibility_of(a, params.norm, &params.mapping, linear);
                    *v = round_fixed(m * scale) as u64;
                    *ok = is_valid(a) as u64;
                    count += is_valid(a) as usize;
                }
            }
            count
        })
        .sum();
    Quantised {
        values,
        valid,
        any_invalid: valid_count < in_volume,
    }
}

/// O of the output box from its sums (and valid counts, where counted), with the CPU sweep's
/// own formulas so that the bits agree; returns the invalid centres. Divided plane by plane in
/// parallel (this CPU side is a GPU tile's longest serial part).
fn divide(
    tile: &Tile,
    params: &Params,
    (origin, r_sum): ([isize; 3], [usize; 3]),
    out_start: [usize; 3],
    scale: f64,
    (sums, counts): (&[u64], Option<&[u64]>),
    mut out: ArrayViewMut3<f32>,
) -> u64 {
    let n = [out.shape()[0], out.shape()[1], out.shape()[2]];
    let (r, volume) = (params.mask.radii, tile.volume);
    let at = |p: [usize; 3]| -> f32 {
        let g = [0, 1, 2].map(|a| origin[a] + p[a] as isize);
        let l = [0, 1, 2].map(|a| g[a] - tile.origin[a]);
        let outside = (0..3).any(|a| g[a] < 0 || g[a] >= volume[a] as isize)
            || (0..3).any(|a| l[a] < 0 || l[a] >= tile.data.shape()[a] as isize);
        if outside {
            f32::NAN
        } else {
            tile.data[[l[0] as usize, l[1] as usize, l[2] as usize]]
        }
    };
    let axis = [0, 1, 2].map(|a| axis_counts(out_start[a] as isize, n[a], r[a], volume[a]));
    let inv = 1.0 / scale;
    let f = inv * (1.0 / params.mask.full_weight());
    out.axis_iter_mut(ndarray::Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(x, mut plane)| {
            let mut invalid = 0u64;
            for y in 0..n[1] {
                let sep = axis[0][x] * axis[1][y];
                for z in 0..n[2] {
                    let idx = (x * n[1] + y) * n[2] + z;
                    let a = at([x + r_sum[0], y + r_sum[1], z + r_sum[2]]);
                    let sum = sums[idx] as f64;
                    invalid += !is_valid(a) as u64;
                    plane[[y, z]] = match params.boundary {
                        BoundaryMode::Zero => scaled(sum, f, a),
                        BoundaryMode::Normalized => {
                            let d = match counts {
                                Some(c) => c[idx] as f64,
                                None => sep * axis[2][z],
                            };
                            divided(sum, inv, a, d)
                        }
                    };
                }
            }
            invalid
        })
        .sum()
}
