//! Occlusion on the GPU through wgpu: the exact integer box sums of `shaders/occlusion_box.wgsl`
//! (CPU twin: the box sweep of [`super::sweep`]) and the thesis's cached sweep of
//! `shaders/occlusion_cached.wgsl` (CPU twin: the Integer cached sweep of [`super::cached`]),
//! tiles split to fit the adapter's limits and `--vram`, the division done on the CPU.
//!
//! The visibility is quantised on the CPU exactly as the CPU kernels do (round(M·2^k), an
//! integer below 2^53: the mapping runs in f64, which GPUs without SHADER_F64 lack), uploaded as
//! 64-bit integers emulated in pairs of u32 (no SHADER_INT64 needed), summed on the device, and
//! downloaded; the CPU divides with the CPU kernel's own formulas. The sums are the same
//! integers, so the result is the CPU's bit for bit.
//!
//! Streaming: the store driver computes several tiles side by side, each on its own thread;
//! each thread quantises its tile, waits for room in the `--vram` budget, uploads, submits and
//! waits for its own submission only, so one tile's upload, quantisation or division overlaps
//! another's compute. A tile is many bricks (g×g brick columns × a slab), so small bricks are
//! batched into one dispatch by construction.

use std::sync::{Condvar, Mutex};

use ndarray::ArrayViewMut3;
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::mapping::Normalisation;
use super::prepare::{axis_counts, fixed_point_scale, is_linear, is_valid, visibility_of};
use super::sweep::{divided, round_fixed, scaled};
use super::{Accumulator, Algorithm, BoundaryMode, Params, Tile, TileReport};

const INT64: &str = include_str!("../../shaders/shared/int64.wgsl");
const BOX: &str = include_str!("../../shaders/occlusion_box.wgsl");
const CACHED: &str = include_str!("../../shaders/occlusion_cached.wgsl");
const WORKGROUP: u32 = 64;
/// The cached sweep's tile of output columns per workgroup (8×8), and the largest face that
/// fits its workgroup memory (as in the shader).
const CACHED_TILE: usize = 8;
const CACHED_FACE: usize = 1024;
/// `--vram` when not given: at most this, and at most three storage bindings. wgpu does not
/// report an adapter's memory; 2 GiB is resident on any GPU this tool targets.
const DEFAULT_VRAM: u64 = 2 << 30;

/// Every kernel's source as the device compiles it (the shared code prepended): what naga
/// validates in the tests.
pub fn shader_sources() -> Vec<(&'static str, String)> {
    vec![
        ("occlusion_box", format!("{INT64}\n{BOX}")),
        ("occlusion_cached", format!("{INT64}\n{CACHED}")),
        ("raycast", crate::render::gpu::SOURCE.to_string()),
    ]
}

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
        let algorithm = params
            .resolved_algorithm()
            .map_err(|e| GpuError::Unsupported(e.to_string()))?;
        if params.is_box_sweep(algorithm) {
            Ok(Kernel::Box)
        } else if algorithm == Algorithm::Cached(Accumulator::Integer) {
            Ok(Kernel::Cached)
        } else {
            Err(GpuError::Unsupported(format!(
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

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter{0}")]
    NoAdapter(String),
    #[error("GPU device: {0}")]
    Device(String),
    #[error("--device gpu computes box masks only, by the separable or the Integer cached kernel (this is {0}): use --device cpu")]
    Unsupported(String),
}

impl GpuError {
    /// Whether the request is at fault (exit code 2), not the device.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, GpuError::Device(_))
    }
}

/// An adapter as `seisocc gpu-info` lists it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
    pub shader_f64: bool,
    pub shader_int64: bool,
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// Vulkan, Metal, DX12 (not GL: compute through GL adds nothing, and probing it without a
/// display prints errors).
const BACKENDS: wgpu::Backends = wgpu::Backends::PRIMARY;

pub(crate) fn report(a: &wgpu::Adapter) -> AdapterReport {
    let i = a.get_info();
    let l = a.limits();
    let f = a.features();
    AdapterReport {
        name: i.name,
        backend: format!("{:?}", i.backend),
        device_type: format!("{:?}", i.device_type),
        driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
        max_buffer_size: l.max_buffer_size,
        max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
        shader_f64: f.contains(wgpu::Features::SHADER_F64),
        shader_int64: f.contains(wgpu::Features::SHADER_INT64),
    }
}

/// Every adapter wgpu finds.
pub fn adapters() -> Vec<AdapterReport> {
    pollster::block_on(instance().enumerate_adapters(BACKENDS))
        .iter()
        .map(report)
        .collect()
}

/// The first hardware adapter (discrete before integrated), or with `software` also a
/// software one (lavapipe, llvmpipe, WARP), and a device with its full limits.
pub(crate) fn open_device(
    software: bool,
) -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue), GpuError> {
    let mut found = pollster::block_on(instance().enumerate_adapters(BACKENDS));
    let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu | wgpu::DeviceType::Other => 2,
        wgpu::DeviceType::Cpu => 3,
    };
    found.retain(|a| software || rank(a) < 3);
    found.sort_by_key(|a| (rank(a), a.get_info().backend != wgpu::Backend::Vulkan));
    let adapter = found.into_iter().next().ok_or_else(|| {
        GpuError::NoAdapter(if software {
            String::new()
        } else {
            " (hardware; software adapters are used only when asked)".into()
        })
    })?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("seisocc"),
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .map_err(|e| GpuError::Device(e.to_string()))?;
    Ok((adapter, device, queue))
}

/// Waits for submission `index`, maps `buffer` (MAP_READ) and returns its bytes. Safe beside
/// other threads polling the same device: the mapping callback may run in their poll.
pub(crate) fn read_back(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    index: wgpu::SubmissionIndex,
) -> Result<Vec<u8>, GpuError> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let err = |e: &dyn std::fmt::Display| GpuError::Device(e.to_string());
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        })
        .map_err(|e| err(&e))?;
    let mapped = loop {
        match rx.try_recv() {
            Ok(r) => break r,
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                device.poll(wgpu::PollType::Poll).map_err(|e| err(&e))?;
                std::thread::yield_now();
            }
            Err(e) => return Err(err(&e)),
        }
    };
    mapped.map_err(|e| err(&e))?;
    let view = slice.get_mapped_range().map_err(|e| err(&e))?;
    let bytes = view.to_vec();
    drop(view);
    buffer.unmap();
    Ok(bytes)
}

/// A device with the occlusion pipelines.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    box_sum: wgpu::ComputePipeline,
    cached: wgpu::ComputePipeline,
    cached_global: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    pub adapter: AdapterReport,
    /// Bytes one storage buffer may hold.
    binding: u64,
    /// Workgroups a dispatch may have along one dimension.
    max_groups: usize,
    /// Bytes the buffers of every dispatch in flight may hold together (`--vram`).
    pub vram: u64,
    /// Bytes now held by dispatches in flight.
    resident: Mutex<u64>,
    freed: Condvar,
    /// The time spent on each stage so far.
    timings: Mutex<GpuTimings>,
}

/// Room held in the `--vram` budget while a dispatch is in flight.
struct Held<'a> {
    gpu: &'a Gpu,
    bytes: u64,
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        let mut resident = self.gpu.resident.lock().unwrap_or_else(|e| e.into_inner());
        *resident -= self.bytes;
        self.gpu.freed.notify_all();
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

impl Gpu {
    /// The first hardware adapter (discrete before integrated), or with `software` also a
    /// software one (lavapipe, llvmpipe, WARP). `vram`: a cap on the bytes resident at once.
    pub fn new(software: bool, vram: Option<u64>) -> Result<Gpu, GpuError> {
        let (adapter, device, queue) = open_device(software)?;
        let limits = adapter.limits();
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        };
        let storage = |read_only| wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion_box"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
                entry(1, storage(true)),
                entry(2, storage(false)),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("occlusion_box"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |name: &str, source: &str, entry: &str| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(format!("{INT64}\n{source}").into()),
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let box_sum = pipeline("occlusion_box", BOX, "running_sum");
        let cached = pipeline("occlusion_cached", CACHED, "cached_sweep");
        let cached_global = pipeline("occlusion_cached", CACHED, "cached_sweep_global");
        let binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        Ok(Gpu {
            device,
            queue,
            box_sum,
            cached,
            cached_global,
            layout,
            adapter: report(&adapter),
            binding,
            max_groups: limits.max_compute_workgroups_per_dimension as usize,
            vram: vram.unwrap_or(DEFAULT_VRAM.min(3 * binding)),
            resident: Mutex::new(0),
            freed: Condvar::new(),
            timings: Mutex::new(GpuTimings::default()),
        })
    }

    /// The stage times since the last call, reset.
    pub fn take_timings(&self) -> GpuTimings {
        std::mem::take(&mut *self.timings.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// Voxels of the largest haloed input one dispatch takes (two buffers of 8 bytes per voxel
    /// and the readback).
    pub fn max_voxels(&self) -> usize {
        ((self.binding / 8).min(self.vram / 24)) as usize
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

    /// Waits until `bytes` more fit the `--vram` budget (at once when nothing is in flight).
    fn hold(&self, bytes: u64) -> Held<'_> {
        let mut resident = self.resident.lock().unwrap_or_else(|e| e.into_inner());
        while *resident > 0 && *resident + bytes > self.vram {
            resident = self.freed.wait(resident).unwrap_or_else(|e| e.into_inner());
        }
        *resident += bytes;
        Held { gpu: self, bytes }
    }

    fn uniform(&self, words: &[u32]) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("parameters"),
                contents: bytemuck::cast_slice(words),
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    fn bind(
        &self,
        uniform: &wgpu::Buffer,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("occlusion"),
            layout: &self.layout,
            entries: &[entry(0, uniform), entry(1, src), entry(2, dst)],
        })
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
        let t0 = std::time::Instant::now();
        let bytes = (values.len() * 8) as u64;
        let out_bytes = (n_out * 8) as u64;
        let scratch = match kernel {
            Kernel::Box => bytes,
            Kernel::Cached => out_bytes,
        };
        let _held = self.hold(bytes + scratch + out_bytes);
        let t1 = std::time::Instant::now();
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let a = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("values"),
                contents: bytemuck::cast_slice(values),
                usage: storage,
            });
        let b = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sums"),
            size: scratch,
            usage: storage,
            mapped_at_creation: false,
        });
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: out_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        // (pipeline, bind group, workgroups in x and y) of each pass; the result ends in `b`.
        let mut passes = Vec::new();
        match kernel {
            Kernel::Box => {
                // Samples, then crosslines, then inlines; each line along its axis.
                let z = [dims[0], dims[1], out[2]];
                let y = [dims[0], out[1], out[2]];
                for (n, (gi, axis, go)) in [(dims, 2, z), (z, 1, y), (y, 0, out)]
                    .into_iter()
                    .enumerate()
                {
                    let si = [gi[1] * gi[2], gi[2], 1];
                    let so = [go[1] * go[2], go[2], 1];
                    let others: Vec<usize> = (0..3).filter(|&d| d != axis).collect();
                    let (u, v) = (others[1], others[0]); // u the faster of the two
                    let words = [
                        gi[u], gi[v], si[u], si[v], si[axis], so[u], so[v], so[axis], go[axis],
                        r[axis],
                    ]
                    .map(|w| w as u32);
                    let uniform = self.uniform(&words);
                    let (src, dst) = if n % 2 == 0 { (&a, &b) } else { (&b, &a) };
                    let groups = ((gi[u] * gi[v]) as u32).div_ceil(WORKGROUP);
                    passes.push((
                        &self.box_sum,
                        self.bind(&uniform, src, dst),
                        [groups.min(65535), groups.div_ceil(65535)],
                    ));
                }
            }
            Kernel::Cached => {
                let words = [
                    dims[0], dims[1], dims[2], out[0], out[1], out[2], r[0], r[1], r[2],
                ]
                .map(|w| w as u32);
                let uniform = self.uniform(&[&words[..], &[0; 3]].concat());
                let face = (CACHED_TILE + 2 * r[1]) * (CACHED_TILE + 2 * r[2]);
                let pipeline = if face <= CACHED_FACE {
                    &self.cached
                } else {
                    &self.cached_global
                };
                let groups = [out[2], out[1]].map(|n| n.div_ceil(CACHED_TILE) as u32);
                passes.push((pipeline, self.bind(&uniform, &a, &b), groups));
            }
        }
        for (pipeline, group, [gx, gy]) in &passes {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(*gx, *gy, 1);
        }
        // The box passes ping-pong a → b → a → b; the cached one writes b.
        encoder.copy_buffer_to_buffer(&b, 0, &readback, 0, out_bytes);
        let t2 = std::time::Instant::now();
        let index = self.queue.submit([encoder.finish()]);
        let bytes = read_back(&self.device, &readback, index)?;
        let t3 = std::time::Instant::now();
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

/// [`super::occlusion_into`] for box masks on the GPU (the kernel [`Kernel::of`] picks): the
/// same contract and the same bits.
pub fn occlusion_into_gpu(
    gpu: &Gpu,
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
    let scale = fixed_point_scale(params.mask.box_voxels());
    let origin = [0, 1, 2].map(|a| out_start[a] as isize - r_sum[a] as isize);
    let at = |p: [usize; 3]| -> Option<f32> {
        let g = [0, 1, 2].map(|a| origin[a] + p[a] as isize);
        if (0..3).any(|a| g[a] < 0 || g[a] >= volume[a] as isize) {
            return None;
        }
        let l = [0, 1, 2].map(|a| g[a] - tile.origin[a]);
        if (0..3).any(|a| l[a] < 0 || l[a] >= tile.data.shape()[a] as isize) {
            return None;
        }
        Some(tile.data[[l[0] as usize, l[1] as usize, l[2] as usize]])
    };
    let linear = is_linear(&params.mapping);
    let norm: Normalisation = params.norm;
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
                    *v =
                        round_fixed(visibility_of(a, norm, &params.mapping, linear) * scale) as u64;
                    *ok = is_valid(a) as u64;
                    count += is_valid(a) as usize;
                }
            }
            count
        })
        .sum();
    let any_invalid = valid_count < in_volume;
    let sums = gpu.box_sums(kernel, &values, dims, r_sum)?;
    let counted = params.boundary == BoundaryMode::Normalized && any_invalid;
    let counts = if counted {
        Some(gpu.box_sums(kernel, &valid, dims, r_sum)?)
    } else {
        None
    };
    let axis = [0, 1, 2].map(|a| axis_counts(out_start[a] as isize, n[a], r[a], volume[a]));
    let inv = 1.0 / scale;
    let full = params.mask.full_weight();
    let f = inv * (1.0 / full);
    // Divided plane by plane in parallel (this CPU side is a GPU tile's longest serial part).
    let invalid: u64 = out
        .axis_iter_mut(ndarray::Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(x, mut plane)| {
            let mut invalid = 0u64;
            for y in 0..n[1] {
                let sep = axis[0][x] * axis[1][y];
                for z in 0..n[2] {
                    let idx = (x * n[1] + y) * n[2] + z;
                    let a = at([x + r_sum[0], y + r_sum[1], z + r_sum[2]]).unwrap_or(f32::NAN);
                    let sum = sums[idx] as f64;
                    invalid += !is_valid(a) as u64;
                    // The CPU sweep's own formulas, so that the bits agree.
                    plane[[y, z]] = match params.boundary {
                        BoundaryMode::Zero => scaled(sum, f, a),
                        BoundaryMode::Normalized => {
                            let d = match &counts {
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
        .sum();
    Ok(TileReport {
        voxels: n.iter().product::<usize>() as u64,
        invalid,
        ..TileReport::default()
    })
}
