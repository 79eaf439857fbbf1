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

use std::sync::{Arc, Mutex};
use std::time::Instant;

use ndarray::ArrayViewMut3;
use rayon::prelude::*;

use super::divide::{divided, scaled};
use super::occlusion_box::passes;
use super::occlusion_cached::Accumulator;
use super::params::{Algorithm, BoundaryMode, Params};
use super::pipeline::TileReport;
use super::prepare::{
    axis_counts, fixed_point_scale, is_linear, is_valid, round_fixed, visibility_of, Tile,
};
use crate::gpu::bind::{self, Binding};
use crate::gpu::readback::read_back;
use crate::gpu::shaders::{OCCLUSION_BOX, OCCLUSION_CACHED};
use crate::gpu::{AdapterReport, GpuContext, GpuError, Ledger, VramBudget};

const WORKGROUP: u32 = 64;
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
}

impl Kernel {
    /// The kernel for these parameters: box masks by the separable sweep (`auto`,
    /// `separable`) or the Integer cached sweep (`cached`); anything else is refused.
    pub fn of(params: &Params) -> Result<Kernel, GpuError> {
        let unsupported = |what: String| {
            GpuError::Unsupported(format!("--device gpu computes box masks only, by the separable or the Integer cached kernel (this is {what}): use --device cpu"))
        };
        let algorithm = params
            .resolved_algorithm()
            .map_err(|e| unsupported(e.to_string()))?;
        if params.is_box_sweep(algorithm) {
            Ok(Kernel::Box)
        } else if algorithm == Algorithm::Cached(Accumulator::Integer) {
            Ok(Kernel::Cached)
        } else {
            Err(unsupported(format!(
                "{:?} mask, {} kernel",
                params.mask.shape,
                match algorithm {
                    Algorithm::Cached(a) => format!("cached {a:?} accumulator"),
                    a => a.name().to_string(),
                }
            )))
        }
    }
}

/// Seconds spent in the GPU stages (wall clock on the host, summed over dispatches).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct GpuTimings {
    /// Waiting for room in the `--vram` budget (other tiles in flight).
    pub wait: f64,
    /// Creating and filling the input buffer.
    pub upload: f64,
    /// Submitting the passes and the copy, until the device is done and the readback is
    /// mapped.
    pub compute: f64,
    /// Copying the sums out of the mapped readback.
    pub download: f64,
    pub dispatches: u64,
}

/// The occlusion pipelines on a device.
pub struct GpuOcclusion {
    ctx: Arc<GpuContext>,
    box_sum: wgpu::ComputePipeline,
    cached: wgpu::ComputePipeline,
    cached_global: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    pub adapter: AdapterReport,
    /// Workgroups a dispatch may have along one dimension.
    max_groups: usize,
    /// The bytes of every dispatch in flight, under `--vram`.
    ledger: Ledger,
    timings: Mutex<GpuTimings>,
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
            layout,
            adapter: ctx.adapter.clone(),
            max_groups: ctx.limits.max_compute_workgroups_per_dimension as usize,
            ledger: Ledger::new(budget),
            timings: Mutex::new(GpuTimings::default()),
            ctx,
        }
    }

    /// The `--vram` budget in bytes.
    pub fn vram(&self) -> u64 {
        self.ledger.budget()
    }

    /// The stage times since the last call, reset.
    pub fn take_timings(&self) -> GpuTimings {
        std::mem::take(&mut *self.timings.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// Voxels of the largest haloed input one dispatch takes (two buffers of 8 bytes per voxel
    /// and the readback).
    pub fn max_voxels(&self) -> usize {
        ((self.ctx.max_binding() / 8).min(self.vram() / 24)) as usize
    }

    /// Whether one dispatch of `kernel` takes an output of shape `n` (workgroups per dimension).
    fn dispatchable(&self, kernel: Kernel, n: [usize; 3]) -> bool {
        match kernel {
            // Lines run in up to 65535 × 65535 groups of 64: never the limit here.
            Kernel::Box => true,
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
        bind::group(
            &self.ctx.device,
            "occlusion",
            &self.layout,
            &[
                uniform.as_entire_binding(),
                src.as_entire_binding(),
                dst.as_entire_binding(),
            ],
        )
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
        let out = [0, 1, 2].map(|a| dims[a] - 2 * r[a]);
        let n_out: usize = out.iter().product();
        if n_out == 0 {
            return Ok(Vec::new());
        }
        let t0 = Instant::now();
        let bytes = (values.len() * 8) as u64;
        let out_bytes = (n_out * 8) as u64;
        let scratch = match kernel {
            Kernel::Box => bytes,
            Kernel::Cached => out_bytes,
        };
        let _held = self.ledger.hold(bytes + scratch + out_bytes);
        let t1 = Instant::now();
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let a = self
            .ctx
            .buffer_with("values", bytemuck::cast_slice(values), storage);
        let b = self.ctx.buffer("sums", scratch, storage);
        let readback = self.ctx.readback_buffer(out_bytes);
        let uniform = |words: &[u32]| {
            self.ctx.buffer_with(
                "parameters",
                bytemuck::cast_slice(words),
                wgpu::BufferUsages::UNIFORM,
            )
        };
        // (pipeline, bind group, workgroups in x and y) of each pass; the result ends in `b`.
        let mut dispatches = Vec::new();
        match kernel {
            Kernel::Box => {
                // The twin's passes, ping-ponging a → b → a → b.
                for (n, (pass, _)) in passes(dims, r).into_iter().enumerate() {
                    let (src, dst) = if n % 2 == 0 { (&a, &b) } else { (&b, &a) };
                    let groups = (pass.lines() as u32).div_ceil(WORKGROUP);
                    dispatches.push((
                        &self.box_sum,
                        self.bind(&uniform(&pass.words()), src, dst),
                        [groups.min(65535), groups.div_ceil(65535)],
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
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        for (pipeline, group, [gx, gy]) in &dispatches {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(*gx, *gy, 1);
        }
        encoder.copy_buffer_to_buffer(&b, 0, &readback, 0, out_bytes);
        let t2 = Instant::now();
        let index = self.ctx.queue.submit([encoder.finish()]);
        let bytes = read_back(&self.ctx.device, &readback, index)?;
        let t3 = Instant::now();
        let sums: Vec<u64> = bytemuck::pod_collect_to_vec(&bytes);
        let mut timings = self.timings.lock().unwrap_or_else(|e| e.into_inner());
        timings.wait += (t1 - t0).as_secs_f64();
        timings.upload += (t2 - t1).as_secs_f64();
        timings.compute += (t3 - t2).as_secs_f64();
        timings.download += t3.elapsed().as_secs_f64();
        timings.dispatches += 1;
        Ok(sums)
    }
}

/// [`super::pipeline::occlusion_into`] for box masks on the GPU (the kernel [`Kernel::of`]
/// picks): the same contract and the same bits.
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
    let r_sum = [0, 1, 2].map(|a| r[a].min(volume[a].saturating_sub(1)));
    let dims = [0, 1, 2].map(|a| n[a] + 2 * r_sum[a]);
    // Too large for one dispatch: halves along the longest axis, each with its own halo.
    if dims.iter().product::<usize>() > gpu.max_voxels() || !gpu.dispatchable(kernel, n) {
        let a = (0..3).max_by_key(|&a| n[a]).expect("three axes");
        if n[a] < 2 {
            return Err(GpuError::Device(format!(
                "a haloed voxel box of {dims:?} exceeds the GPU budget of {} voxels: raise --vram or use --device cpu",
                gpu.max_voxels()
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
