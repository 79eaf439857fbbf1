//! The GPU raycaster (wgpu): `shaders/raycast.wgsl`, whose CPU twin is the reference tracer
//! of [`super::march`], fed by a brick pool under a `--vram` budget.
//!
//! The pool is a 3D texture atlas (r32float, one brick per slot) with a page table per volume
//! over the bricks of every level the frame's LOD cut draws ([`super::pool`]); bricks of all
//! levels share the slots. Rendering is ray-guided: every pass, each unfinished ray marches on
//! from where it stopped; a sample that needs a brick not resident marks it in a feedback
//! buffer and suspends the ray, keeping its colour, opacity, cell and sample index. The host
//! reads the feedback, decodes the marked bricks (through the scene's LRU cache, in parallel),
//! uploads them into free or least-recently-read slots, and dispatches again, until no ray is
//! suspended. A pass covers a tile of pixels, at first the whole image; when its rays want more
//! bricks than the pool can take beside those the pass read, the tile is halved (down to one
//! ray, whose next sample needs at most [`MIN_SLOTS`] bricks), so any pool of that many slots
//! completes. Only bricks a ray samples are loaded, and because rays resume exactly where they
//! stopped, the image is the same for any pool size, one that holds a small part of the working
//! set included (it takes more passes and uploads).
//!
//! The frame's setup (LOD cut, per level its tables and visible bricks, clip box) is the CPU
//! renderer's ([`super::raycast::prepare`]); the shader repeats the CPU's arithmetic in f32
//! where the CPU uses f64 for ray positions, so images agree to a few 1/255 at most (the tests
//! bound it).

use std::collections::HashSet;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::lod::unflatten;
use super::pool::{Pool, MISSING};
use super::raycast::{cut_counts, prepare, Image, Mode, Prepared, RenderOptions, RenderStats};
use super::tf::{Tables, BINS};
use super::{RenderError, Scene};
use crate::occlusion::gpu::{open_device, read_back, AdapterReport};

/// The shader as the device compiles it.
pub const SOURCE: &str = include_str!("../../shaders/raycast.wgsl");
/// Cutting planes the shader's frame holds.
pub const MAX_PLANES: usize = 8;
/// Levels one frame's cut may draw (the shader's frame describes each).
pub const MAX_LEVELS: usize = 16;
/// Bytes of one ray's state in the shader (`Ray`: a vec4 and six words, padded to 16).
const RAY_BYTES: usize = 48;
/// The fewest slots that let any ray take its next sample (8 corners of two volumes).
pub const MIN_SLOTS: usize = 16;
/// `--vram` when not given (wgpu does not report an adapter's memory).
pub const DEFAULT_VRAM: u64 = 1 << 30;
const WORKGROUP: u32 = 8;

/// A device with the raycasting pipeline.
pub struct GpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    pub adapter: AdapterReport,
    max_dim_3d: u32,
    max_binding: u64,
}

impl GpuRenderer {
    /// The first hardware adapter, or with `software` also lavapipe and its kind.
    pub fn new(software: bool) -> Result<GpuRenderer, RenderError> {
        let (adapter, device, queue) = open_device(software)?;
        let limits = adapter.limits();
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        };
        let buffer = |ty| wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let storage = |read_only| buffer(wgpu::BufferBindingType::Storage { read_only });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raycast"),
            entries: &[
                entry(0, buffer(wgpu::BufferBindingType::Uniform)),
                entry(1, storage(true)),
                entry(2, storage(true)),
                entry(3, storage(true)),
                entry(4, storage(false)),
                entry(5, storage(false)),
                entry(6, storage(false)),
                entry(7, storage(false)),
                entry(
                    8,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D3,
                        multisampled: false,
                    },
                ),
                entry(9, storage(true)),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("raycast"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("raycast"),
            source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("trace"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("trace"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(GpuRenderer {
            device,
            queue,
            pipeline,
            layout,
            adapter: crate::occlusion::gpu::report(&adapter),
            max_dim_3d: limits.max_texture_dimension_3d,
            max_binding: limits
                .max_storage_buffer_binding_size
                .min(limits.max_buffer_size),
        })
    }

    fn storage(&self, label: &str, bytes: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
            })
    }

    fn readback(&self, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Renders one frame, streaming bricks into a pool of at most `vram` bytes (with the
    /// frame's other buffers).
    pub fn render(
        &self,
        scene: &Scene,
        tables: &Tables,
        opts: &RenderOptions,
        vram: Option<u64>,
    ) -> Result<(Image, RenderStats), RenderError> {
        let start = Instant::now();
        if opts.planes.len() > MAX_PLANES {
            return Err(RenderError::Request(format!(
                "--device gpu draws at most {MAX_PLANES} cutting planes ({} given): use --device cpu",
                opts.planes.len()
            )));
        }
        let prepared = prepare(scene, tables, opts, false)?;
        let Prepared {
            occlusion,
            ref tracer,
            ..
        } = prepared;
        let views = &tracer.views;
        if views.len() > MAX_LEVELS {
            return Err(RenderError::Request(format!(
                "--device gpu draws at most {MAX_LEVELS} levels in one frame ({} here): use --device cpu",
                views.len()
            )));
        }
        let volumes: Vec<&bricks::Volume> =
            std::iter::once(&scene.amplitude).chain(occlusion).collect();
        // Page entries: the bricks of every level drawn, level after level, per volume.
        let offsets: Vec<usize> = views
            .iter()
            .scan(0, |o, v| {
                let at = *o;
                *o += v.grid.brick_count();
                Some(at)
            })
            .collect();
        let count = entries_per_volume(tracer);
        let entries = count * volumes.len();
        let b = views[0].grid.brick;
        let pixels = opts.width * opts.height;
        let ray_bytes = (pixels * RAY_BYTES) as u64;
        if ray_bytes > self.max_binding {
            return Err(RenderError::Request(format!(
                "--size {}x{}: the rays' state ({} MiB) exceeds this GPU's largest storage buffer ({} MiB): render smaller or with --device cpu",
                opts.width,
                opts.height,
                ray_bytes >> 20,
                self.max_binding >> 20
            )));
        }
        // The pool: what the budget leaves beside the frame's buffers, no more than there are
        // bricks, no more than the atlas's largest dimension allows.
        let vram = vram.unwrap_or(DEFAULT_VRAM);
        let rows = views[0].tables.rows;
        let fixed = frame_bytes(
            pixels,
            count,
            volumes.len(),
            rows * views.len(),
            tracer.cut.leaf.len(),
        );
        let slot_bytes = (b * b * b * 4) as u64;
        let per_axis = (self.max_dim_3d as usize / b).max(1);
        let slots = (vram.saturating_sub(fixed) / slot_bytes) as usize;
        if slots < MIN_SLOTS.min(entries) {
            return Err(RenderError::Request(format!(
                "--vram {vram}: beside the frame's buffers ({fixed} bytes) it holds {slots} bricks of {b}³ f32 ({slot_bytes} bytes each); at least {MIN_SLOTS} are needed"
            )));
        }
        let slots = slots.min(entries).min(per_axis.pow(3));
        let ax = slots.min(per_axis);
        let ay = (slots / ax).min(per_axis);
        let az = (slots / (ax * ay)).min(per_axis);
        let mut pool = Pool::new(ax * ay * az, entries);
        let atlas = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("brick pool"),
            size: wgpu::Extent3d {
                width: (ax * b) as u32,
                height: (ay * b) as u32,
                depth_or_array_layers: (az * b) as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let atlas_view = atlas.create_view(&Default::default());

        // The frame's constant inputs.
        let mut table: Vec<[f32; 4]> = views
            .iter()
            .flat_map(|v| v.tables.rgba.iter().copied())
            .collect();
        table.extend((0..BINS).map(|i| {
            let c = tracer.colormap.rgb(i as f64 / (BINS - 1) as f64);
            [c[0] as f32, c[1] as f32, c[2] as f32, 1.0]
        }));
        let info: Vec<[u32; 2]> = views
            .iter()
            .flat_map(|v| v.visible.iter().zip(&v.brick_max))
            .map(|(&visible, &m)| {
                [
                    visible as u32,
                    if m.is_finite() { m } else { f32::MIN }.to_bits(),
                ]
            })
            .collect();
        let leaf: Vec<u32> = tracer.cut.leaf.iter().map(|&l| l as u32).collect();
        let none = wgpu::BufferUsages::empty();
        let tables_buf = self.storage("tables", bytemuck::cast_slice(&table), none);
        let info_buf = self.storage("bricks", bytemuck::cast_slice(&info), none);
        let page_buf = self.storage("page", bytemuck::cast_slice(&pool.page), none);
        let cut_buf = self.storage("cut", bytemuck::cast_slice(&leaf), none);
        let zeros = vec![0u32; entries];
        let src = wgpu::BufferUsages::COPY_SRC;
        let feedback_buf = self.storage("feedback", bytemuck::cast_slice(&zeros), src);
        let usage_buf = self.storage("usage", bytemuck::cast_slice(&zeros), src);
        let mut ray0 = [0u32; RAY_BYTES / 4];
        // No sample index yet, no intensity yet (MIP), not yet in a cell.
        ray0[4] = u32::MAX;
        ray0[5] = (-3.0e38f32).to_bits();
        ray0[9] = (-1.0f32).to_bits();
        let rays: Vec<u32> = (0..pixels).flat_map(|_| ray0).collect();
        let rays_buf = self.storage("rays", bytemuck::cast_slice(&rays), src);
        let suspended_buf = self.storage("suspended", &[0u8; 4], src);
        let mut words = frame_words(
            scene,
            &prepared,
            opts,
            volumes.len(),
            [ax, ay, az],
            &offsets,
        );
        let uniform = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("frame"),
                contents: bytemuck::cast_slice(&words),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raycast"),
            layout: &self.layout,
            entries: &[
                bind(0, &uniform),
                bind(1, &tables_buf),
                bind(2, &info_buf),
                bind(3, &page_buf),
                bind(4, &feedback_buf),
                bind(5, &usage_buf),
                bind(6, &rays_buf),
                bind(7, &suspended_buf),
                wgpu::BindGroupEntry {
                    binding: 8,
                    resource: wgpu::BindingResource::TextureView(&atlas_view),
                },
                bind(9, &cut_buf),
            ],
        });
        let e4 = (entries * 4) as u64;
        let feedback_back = self.readback(2 * e4 + 4);

        let loaded = Mutex::new(HashSet::new());
        let (mut uploaded, mut passes) = (0u64, 0u32);
        // Tiles of pixels still to finish, the current one last: [x0, y0, x1, y1).
        let mut tiles = vec![[0, 0, opts.width, opts.height]];
        while let Some(&tile) = tiles.last() {
            passes += 1;
            words[FRAME_PASS] = passes;
            words[FRAME_TILE..FRAME_TILE + 4].copy_from_slice(&tile.map(|x| x as u32));
            self.queue
                .write_buffer(&uniform, 0, bytemuck::cast_slice(&words));
            self.queue
                .write_buffer(&page_buf, 0, bytemuck::cast_slice(&pool.page));
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.clear_buffer(&feedback_buf, 0, None);
            encoder.clear_buffer(&suspended_buf, 0, None);
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(
                    ((tile[2] - tile[0]) as u32).div_ceil(WORKGROUP),
                    ((tile[3] - tile[1]) as u32).div_ceil(WORKGROUP),
                    1,
                );
            }
            encoder.copy_buffer_to_buffer(&feedback_buf, 0, &feedback_back, 0, e4);
            encoder.copy_buffer_to_buffer(&usage_buf, 0, &feedback_back, e4, e4);
            encoder.copy_buffer_to_buffer(&suspended_buf, 0, &feedback_back, 2 * e4, 4);
            let index = self.queue.submit([encoder.finish()]);
            let bytes = read_back(&self.device, &feedback_back, index)?;
            let words_back: &[u32] = bytemuck::cast_slice(&bytes);
            let (feedback, rest) = words_back.split_at(entries);
            let (usage, suspended) = rest.split_at(entries);
            if suspended[0] == 0 {
                tiles.pop();
                continue;
            }
            pool.note_usage(usage);
            let wanted: Vec<usize> = (0..entries)
                .filter(|&e| feedback[e] != 0 && pool.page[e] == MISSING)
                .collect();
            let (tw, th) = (tile[2] - tile[0], tile[3] - tile[1]);
            if wanted.len() > pool.room(passes) && tw * th > 1 {
                // More than the pool holds beside what this pass read: fewer rays at a time.
                tiles.pop();
                let halves = if tw >= th {
                    let x = tile[0] + tw / 2;
                    [
                        [x, tile[1], tile[2], tile[3]],
                        [tile[0], tile[1], x, tile[3]],
                    ]
                } else {
                    let y = tile[1] + th / 2;
                    [
                        [tile[0], y, tile[2], tile[3]],
                        [tile[0], tile[1], tile[2], y],
                    ]
                };
                tiles.extend(halves);
                continue;
            }
            let placed = pool.place(&wanted, passes);
            if placed.is_empty() {
                // One ray's sample needs at most MIN_SLOTS bricks: not reached.
                return Err(RenderError::Request(format!(
                    "the brick pool ({} slots of {b}³) cannot hold the bricks one ray needs: raise --vram",
                    pool.slots()
                )));
            }
            let bricks = placed
                .par_iter()
                .map(|&(entry, _)| {
                    let (vol, at) = (entry / count, entry % count);
                    let view = offsets.partition_point(|&o| o <= at) - 1;
                    let level = views[view].level;
                    let idx = unflatten(at - offsets[view], views[view].grid.bricks());
                    let volume = volumes[vol];
                    let key = (Arc::<str>::from(volume.name()), level, idx);
                    scene.cache.get_or_load(key, || {
                        loaded
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .insert((vol, level, idx));
                        volume.read_brick(level, idx).map(|o| o.map(Arc::new))
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            for ((entry, slot), brick) in placed.into_iter().zip(bricks) {
                let Some(data) = brick else {
                    pool.set_empty(entry, slot);
                    continue;
                };
                let shape = data.shape();
                let origin =
                    [slot % ax, (slot / ax) % ay, slot / (ax * ay)].map(|s| (s * b) as u32);
                let values = data.as_slice().expect("bricks are in standard layout");
                self.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &atlas,
                        mip_level: 0,
                        origin: wgpu::Origin3d {
                            x: origin[0],
                            y: origin[1],
                            z: origin[2],
                        },
                        aspect: wgpu::TextureAspect::All,
                    },
                    bytemuck::cast_slice(values),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(shape[2] as u32 * 4),
                        rows_per_image: Some(shape[1] as u32),
                    },
                    wgpu::Extent3d {
                        width: shape[2] as u32,
                        height: shape[1] as u32,
                        depth_or_array_layers: shape[0] as u32,
                    },
                );
                uploaded += 1;
            }
        }
        // The rays' colours, over the background as the CPU composes them.
        let rays_back = self.readback(ray_bytes);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&rays_buf, 0, &rays_back, 0, ray_bytes);
        let index = self.queue.submit([encoder.finish()]);
        let bytes = read_back(&self.device, &rays_back, index)?;
        let state: &[u32] = bytemuck::cast_slice(&bytes);
        let mut image = Image {
            width: opts.width,
            height: opts.height,
            rgb: Vec::with_capacity(3 * pixels),
            alpha: Vec::with_capacity(pixels),
        };
        let (mut taken, mut skipped) = (0u64, 0u64);
        for ray in state.chunks_exact(RAY_BYTES / 4) {
            let f = |i: usize| f32::from_bits(ray[i]);
            let alpha = f(3);
            for ch in 0..3 {
                image
                    .rgb
                    .push(super::byte(f(ch) + (1.0 - alpha) * opts.background[ch]));
            }
            image.alpha.push(alpha);
            taken += ray[7] as u64;
            skipped += ray[8] as u64;
        }
        let (bricks_total, bricks_visible, cells_per_level) =
            cut_counts(tracer, volumes.len() as u64);
        let stats = RenderStats {
            level: tracer.cut.kmin,
            cells_per_level,
            bricks_total,
            bricks_visible,
            bricks_loaded: loaded.into_inner().unwrap_or_else(|e| e.into_inner()).len() as u64,
            bricks_uploaded: uploaded,
            pool_slots: Some(pool.slots() as u64),
            samples_taken: taken,
            samples_skipped: skipped,
            frames: passes as u64,
            seconds: start.elapsed().as_secs_f64(),
            device: format!("GPU: {} ({})", self.adapter.name, self.adapter.backend),
            occlusion_on_demand: None,
        };
        Ok((image, stats))
    }
}

fn bind(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// Bytes of a frame's buffers beside the pool: the rays' state, the page table, feedback and
/// usage per entry, the bricks' flags, the cut's map, the tables (`rows` over all levels).
fn frame_bytes(pixels: usize, bricks: usize, volumes: usize, rows: usize, leaf: usize) -> u64 {
    (pixels * RAY_BYTES + bricks * volumes * 12 + bricks * 8 + leaf * 4 + (rows + 1) * BINS * 16)
        as u64
}

/// The `--vram` that holds a pool of `slots` bricks of `brick`³ beside the buffers of a frame
/// of `pixels` drawn at one level of `bricks` bricks per volume, `volumes` volumes and a 2D TF.
pub fn vram_for(slots: usize, brick: usize, pixels: usize, bricks: usize, volumes: usize) -> u64 {
    frame_bytes(pixels, bricks, volumes, BINS, bricks) + (slots * brick.pow(3) * 4) as u64
}

/// The words of the frame's uniform that hold the pass number (`image.z`) and the tile.
const FRAME_PASS: usize = 4 * 9 + 2;
const FRAME_TILE: usize = 4 * 12;

/// The shader's `Frame` uniform, word by word.
fn frame_words(
    scene: &Scene,
    prepared: &Prepared,
    opts: &RenderOptions,
    volumes: usize,
    atlas: [usize; 3],
    offsets: &[usize],
) -> Vec<u32> {
    let (f, t) = (&prepared.frame, &prepared.tracer);
    let (lo, inv) = scene.intensity_map();
    let v4 = |v: [f64; 3], w: f32| [v[0] as f32, v[1] as f32, v[2] as f32, w].map(f32::to_bits);
    let u4 = |v: [usize; 4]| v.map(|x| x as u32);
    let cut = &t.cut;
    let brick = t.views[0].grid.brick;
    let mut words = Vec::with_capacity(4 * (14 + MAX_PLANES + 3 * MAX_LEVELS));
    for w in [
        v4(f.eye, f.tan as f32),
        v4(f.forward, f.aspect as f32),
        v4(f.right, t.eps as f32),
        v4(f.up, lo),
        v4(t.clip.map(|c| c[0]), inv),
        v4(t.clip.map(|c| c[1]), 0.0),
        v4(t.spacing, 0.0),
        v4(cut.cell, 0.0),
        u4([cut.bricks[0], cut.bricks[1], cut.bricks[2], t.views.len()]),
        u4([opts.width, opts.height, 0, t.planes.len()]),
        u4([
            (t.mode == Mode::Mip) as usize,
            t.shading as usize,
            t.skip as usize,
            volumes,
        ]),
        u4([atlas[0], atlas[1], atlas[2], t.views[0].tables.rows]),
        u4([0, 0, opts.width, opts.height]),
        u4([brick, entries_per_volume(t), 0, 0]),
    ] {
        words.extend(w);
    }
    for p in 0..MAX_PLANES {
        words.extend(match t.planes.get(p) {
            Some(pl) => [pl.axis as f32, pl.at as f32, 0.0, 0.0].map(f32::to_bits),
            None => [0; 4],
        });
    }
    for (v, &offset) in t.views.iter().zip(offsets) {
        let (s, nb) = (v.grid.shape, v.grid.bricks());
        words.extend(u4([s[0], s[1], s[2], v.grid.brick_count()]));
        words.extend(u4([nb[0], nb[1], nb[2], offset]));
        words.extend(v4(v.vs, v.step as f32));
    }
    words.resize(4 * (14 + MAX_PLANES + 3 * MAX_LEVELS), 0);
    words
}

/// Page entries per volume: the bricks of every level the cut draws.
fn entries_per_volume(t: &super::march::Tracer) -> usize {
    t.views.iter().map(|v| v.grid.brick_count()).sum()
}
