//! What every occlusion dispatch on the GPU shares: the device, the `--vram` ledger of the
//! bytes in flight, the stage times, and one submission's recording, wait and readback
//! ([`Dispatcher::submit`]). The kernels' hosts (`gpu.rs`, `gpu_masks.rs`) build
//! their buffers and passes on it.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::gpu::bind;
use crate::gpu::readback::read_back;
use crate::gpu::{GpuContext, GpuError, Ledger};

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

/// The device, the budget and the stage counters.
pub struct Dispatcher {
    pub ctx: Arc<GpuContext>,
    /// The bytes of every dispatch in flight, under `--vram`.
    pub ledger: Ledger,
    timings: Mutex<GpuTimings>,
}

/// Workgroups of 64 for `n` invocations: x up to 65535, the rest in y (as the shaders number
/// their invocations: x + y·65535·64).
pub fn groups(n: usize) -> [u32; 2] {
    let g = (n as u32).div_ceil(64);
    [g.min(65535), g.div_ceil(65535)]
}

impl Dispatcher {
    pub fn new(ctx: Arc<GpuContext>, ledger: Ledger) -> Dispatcher {
        Dispatcher {
            ctx,
            ledger,
            timings: Mutex::new(GpuTimings::default()),
        }
    }

    /// The stage times since the last call, reset.
    pub fn take_timings(&self) -> GpuTimings {
        std::mem::take(&mut *self.timings.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// A uniform buffer of `words`.
    pub fn uniform(&self, words: &[u32]) -> wgpu::Buffer {
        self.ctx.buffer_with(
            "parameters",
            bytemuck::cast_slice(words),
            wgpu::BufferUsages::UNIFORM,
        )
    }

    /// A storage buffer holding `bytes` (8 zero bytes if empty: a binding may not be).
    pub fn storage(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        let bytes = if bytes.is_empty() {
            &[0u8; 8][..]
        } else {
            bytes
        };
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        self.ctx.buffer_with(label, bytes, usage)
    }

    /// An empty storage buffer of `size` bytes.
    pub fn scratch(&self, label: &str, size: u64) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        self.ctx.buffer(label, size, usage)
    }

    /// A bind group of `buffers` in binding order.
    pub fn group(
        &self,
        layout: &wgpu::BindGroupLayout,
        buffers: &[&wgpu::Buffer],
    ) -> wgpu::BindGroup {
        let resources: Vec<_> = buffers.iter().map(|b| b.as_entire_binding()).collect();
        bind::group(&self.ctx.device, "occlusion", layout, &resources)
    }

    /// Records `dispatches` (pipeline, bind group, workgroups in x and y) in one pass each, then
    /// copies `out_bytes` of `result` to `readback`, submits, waits for this submission only
    /// and returns the bytes; the stage times (from `t0`, room in the budget at `t1`) join the
    /// counters.
    pub fn submit(
        &self,
        dispatches: &[(&wgpu::ComputePipeline, wgpu::BindGroup, [u32; 2])],
        (result, readback, out_bytes): (&wgpu::Buffer, &wgpu::Buffer, u64),
        t0: Instant,
        t1: Instant,
    ) -> Result<Vec<u8>, GpuError> {
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        for (pipeline, group, [gx, gy]) in dispatches {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(*gx, *gy, 1);
        }
        encoder.copy_buffer_to_buffer(result, 0, readback, 0, out_bytes);
        let t2 = Instant::now();
        let index = self.ctx.queue.submit([encoder.finish()]);
        let bytes = read_back(&self.ctx.device, readback, index)?;
        let t3 = Instant::now();
        let mut timings = self.timings.lock().unwrap_or_else(|e| e.into_inner());
        timings.wait += (t1 - t0).as_secs_f64();
        timings.upload += (t2 - t1).as_secs_f64();
        timings.compute += (t3 - t2).as_secs_f64();
        timings.download += t3.elapsed().as_secs_f64();
        timings.dispatches += 1;
        Ok(bytes)
    }
}
