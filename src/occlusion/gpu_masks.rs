//! Ellipsoids, spheres, Gaussians and distance-weighted boxes on the GPU: the column sums of
//! `shaders/occlusion_columns.wgsl` (CPU twin [`super::occlusion_columns`]) and the 1D
//! convolutions of `shaders/occlusion_conv.wgsl` (CPU twin [`super::occlusion_conv`]).
//!
//! The GPU takes only the sums: a tile runs the CPU pipeline ([`compute_with`]: the same
//! quantisation, the same divisors, the same division) with [`MaskSums`] in place of the CPU
//! kernels. The column sums are the CPU's integers, so ellipsoids and spheres come out the
//! CPU's bits; the convolutions sum in f32 (GPUs without SHADER_F64), within the error
//! `tests/occlusion_gpu.rs` measures of the CPU's f64.

use std::time::Instant;

use ndarray::ArrayViewMut3;

use super::gpu_dispatch::{groups, Dispatcher};
use super::mask::Mask;
use super::occlusion_box::passes;
use super::occlusion_columns::Columns;
use super::params::{Params, ParamsError};
use super::pipeline::{compute_with, haloed, TileReport};
use super::prepare::{Tile, Window};
use super::sums::Sums;
use crate::gpu::bind::{self, Binding};
use crate::gpu::shaders::{OCCLUSION_COLUMNS, OCCLUSION_CONV};
use crate::gpu::{GpuContext, GpuError};

impl From<ParamsError> for GpuError {
    fn from(e: ParamsError) -> GpuError {
        GpuError::Unsupported(e.to_string())
    }
}

/// The pipelines of the column and convolution kernels, over one layout: the uniform, the
/// input, the output, and the column list or the weights.
pub struct MaskPipelines {
    layout: wgpu::BindGroupLayout,
    prefix: wgpu::ComputePipeline,
    columns: wgpu::ComputePipeline,
    conv: wgpu::ComputePipeline,
}

impl MaskPipelines {
    pub fn new(ctx: &GpuContext) -> MaskPipelines {
        let read = Binding::Storage { read_only: true };
        let write = Binding::Storage { read_only: false };
        let layout = bind::layout(
            &ctx.device,
            "occlusion masks",
            &[Binding::Uniform, read, write, read],
        );
        MaskPipelines {
            prefix: ctx.compute_pipeline(&OCCLUSION_COLUMNS, "prefix_sum", &layout),
            columns: ctx.compute_pipeline(&OCCLUSION_COLUMNS, "column_sum", &layout),
            conv: ctx.compute_pipeline(&OCCLUSION_CONV, "convolve", &layout),
            layout,
        }
    }

    /// The column sums of `values` (fixed-point integers, C order, `c.dims`): `c.out()` of
    /// them, exact. Safe from several threads: each call holds its own room in the budget and
    /// waits for its own submission.
    pub fn column_sums(
        &self,
        dev: &Dispatcher,
        values: &[u64],
        c: &Columns,
    ) -> Result<Vec<u64>, GpuError> {
        let n_out: usize = c.out().iter().product();
        if n_out == 0 {
            return Ok(Vec::new());
        }
        let t0 = Instant::now();
        let (in_bytes, prefix_bytes, out_bytes) = (
            (values.len() * 8) as u64,
            (c.prefix_len() * 8) as u64,
            (n_out * 8) as u64,
        );
        let _held = dev.ledger.hold(in_bytes + prefix_bytes + 2 * out_bytes);
        let t1 = Instant::now();
        let input = dev.storage("values", bytemuck::cast_slice(values));
        let prefix = dev.scratch("prefix sums", prefix_bytes);
        let sums = dev.scratch("sums", out_bytes);
        let cols: Vec<i32> = c.cols.iter().flatten().copied().collect();
        let cols = dev.storage("columns", bytemuck::cast_slice(&cols));
        let readback = dev.ctx.readback_buffer(out_bytes);
        let uniform = dev.uniform(&c.words());
        let group = |b: [&wgpu::Buffer; 4]| dev.group(&self.layout, &b);
        let dispatches = [
            (
                &self.prefix,
                group([&uniform, &input, &prefix, &cols]),
                groups(c.rows()),
            ),
            (
                &self.columns,
                group([&uniform, &prefix, &sums, &cols]),
                groups(n_out),
            ),
        ];
        let bytes = dev.submit(&dispatches, (&sums, &readback, out_bytes), t0, t1)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// The separable sums of `values` (C order, `dims`) with these 1D weights (x, y, z; 2r + 1
    /// each): dims − 2r of them, in f32.
    pub fn conv_sums(
        &self,
        dev: &Dispatcher,
        values: &[f32],
        dims: [usize; 3],
        weights: [&[f32]; 3],
    ) -> Result<Vec<f32>, GpuError> {
        let r = weights.map(|w| w.len() / 2);
        let n_out: usize = (0..3).map(|a| dims[a] - 2 * r[a]).product();
        if n_out == 0 {
            return Ok(Vec::new());
        }
        let t0 = Instant::now();
        let (bytes, out_bytes) = ((values.len() * 4) as u64, (n_out * 4) as u64);
        let _held = dev.ledger.hold(2 * bytes + out_bytes);
        let t1 = Instant::now();
        let a = dev.storage("values", bytemuck::cast_slice(values));
        let b = dev.scratch("sums", bytes);
        let readback = dev.ctx.readback_buffer(out_bytes);
        // The twin's passes (samples, crosslines, inlines), ping-ponging a → b → a → b.
        let mut dispatches = Vec::new();
        for (k, ((pass, _), axis)) in passes(dims, r).into_iter().zip([2, 1, 0]).enumerate() {
            let (src, dst) = if k % 2 == 0 { (&a, &b) } else { (&b, &a) };
            let w = dev.storage("weights", bytemuck::cast_slice(weights[axis]));
            let group = dev.group(&self.layout, &[&dev.uniform(&pass.words()), src, dst, &w]);
            dispatches.push((&self.conv, group, groups(pass.lines())));
        }
        let bytes = dev.submit(&dispatches, (&b, &readback, out_bytes), t0, t1)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

/// The box sums of the box kernel's host (valid counts of distance-weighted boxes).
pub type BoxSums<'a> = dyn Fn(&[u64], [usize; 3], [usize; 3]) -> Result<Vec<u64>, GpuError> + 'a;

/// The sums of [`compute_with`] on the GPU.
pub struct MaskSums<'a> {
    pub dev: &'a Dispatcher,
    pub masks: &'a MaskPipelines,
    pub boxes: &'a BoxSums<'a>,
}

impl Sums for MaskSums<'_> {
    type Error = GpuError;

    fn columns(&self, field: &[f64], shape: [usize; 3], mask: &Mask) -> Result<Vec<f64>, GpuError> {
        let values: Vec<u64> = field.iter().map(|&v| v as u64).collect();
        let c = Columns::new(shape, mask);
        let sums = self.masks.column_sums(self.dev, &values, &c)?;
        Ok(sums.into_iter().map(|s| s as f64).collect())
    }

    fn convolve(
        &self,
        field: &[f64],
        shape: [usize; 3],
        weights: [&[f64]; 3],
    ) -> Result<Vec<f64>, GpuError> {
        let values: Vec<f32> = field.iter().map(|&v| v as f32).collect();
        let w = weights.map(|w| w.iter().map(|&x| x as f32).collect::<Vec<f32>>());
        let sums = self
            .masks
            .conv_sums(self.dev, &values, shape, [&w[0], &w[1], &w[2]])?;
        Ok(sums.into_iter().map(f64::from).collect())
    }

    fn running(
        &self,
        field: &[f64],
        shape: [usize; 3],
        r: [usize; 3],
    ) -> Result<Vec<f64>, GpuError> {
        let values: Vec<u64> = field.iter().map(|&v| v as u64).collect();
        let sums = (self.boxes)(&values, shape, r)?;
        Ok(sums.into_iter().map(|s| s as f64).collect())
    }
}

impl MaskSums<'_> {
    /// [`super::pipeline::occlusion_into`] by the column or convolution kernel: the output
    /// box's haloed tile through the CPU pipeline, its sums on the device.
    pub fn occlusion_into(
        &self,
        tile: &Tile,
        params: &Params,
        out_start: [usize; 3],
        mut out: ArrayViewMut3<f32>,
    ) -> Result<TileReport, GpuError> {
        let n = [out.shape()[0], out.shape()[1], out.shape()[2]];
        let r = params.mask.radii;
        let (data, origin) = haloed(tile, out_start, n, r);
        let t = Tile {
            data: data.view(),
            origin,
            volume: tile.volume,
        };
        let window = Window {
            offset: r,
            shape: n,
        };
        let (o, report) = compute_with(&t, params, window, 1, self)?;
        out.assign(&o);
        Ok(report)
    }
}
