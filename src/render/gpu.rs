//! The GPU raycaster over the shared [`crate::gpu`] context: `shaders/raycast.wgsl`, whose CPU
//! twin is the march of [`super::raycast`], fed by a brick pool under a `--vram` budget.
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
//! completes. Because rays resume exactly where they stopped, the image is the same for any
//! pool size.
//!
//! The frame's setup is the CPU renderer's ([`super::setup`]); the shader repeats the CPU's
//! arithmetic in f32 where the CPU uses f64 for ray positions, so images agree to a few 1/255
//! at most (the tests bound it).

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use super::error::RenderError;
use super::gpu_frame::{
    entries_per_volume, frame_bytes, frame_words, FRAME_PASS, FRAME_TILE, ISO_HIT, ISO_NO_SIDE,
    MAX_LEVELS, MAX_PLANES, MIN_SLOTS, RAY_BYTES,
};
use super::lod::unflatten;
use super::options::{Image, RenderOptions, RenderStats};
use super::pool::{Pool, MISSING};
use super::raycast::{Mode, Tracer};
use super::reader::{load, Loaded};
use super::scene::{byte, Scene};
use super::setup::{cut_counts, setup_frame};
use super::tf::{Tables, BINS};
use crate::gpu::bind::{self, Binding};
use crate::gpu::readback::read_back;
use crate::gpu::shaders::RAYCAST;
use crate::gpu::{AdapterReport, GpuContext, VramBudget};

const WORKGROUP: u32 = 8;

/// The raycasting pipeline on a device.
pub struct GpuRenderer {
    ctx: Arc<GpuContext>,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    pub adapter: AdapterReport,
}

/// A frame's buffers on the device, in the shader's binding order, and the pool's atlas.
struct FrameBuffers {
    uniform: wgpu::Buffer,
    page: wgpu::Buffer,
    feedback: wgpu::Buffer,
    usage: wgpu::Buffer,
    rays: wgpu::Buffer,
    suspended: wgpu::Buffer,
    atlas: wgpu::Texture,
    group: wgpu::BindGroup,
    /// Where feedback, usage and the suspended count are copied to be read.
    feedback_back: wgpu::Buffer,
}

/// The pool's layout: slots per atlas axis, and the bookkeeping.
struct PoolShape {
    atlas: [usize; 3],
    /// A slot's edge: the brick size, plus one for the apron where every level drawn has
    /// stored faces ([`bricks::faces`]), so that a sample reads one brick.
    slot: usize,
    pool: Pool,
}

/// What the passes did.
struct Streamed {
    passes: u32,
    uploaded: u64,
    loaded: usize,
    faces: usize,
}

impl GpuRenderer {
    /// The pipeline on `ctx`'s device.
    pub fn new(ctx: Arc<GpuContext>) -> GpuRenderer {
        let storage = |read_only| Binding::Storage { read_only };
        let layout = bind::layout(
            &ctx.device,
            "raycast",
            &[
                Binding::Uniform,
                storage(true),
                storage(true),
                storage(true),
                storage(false),
                storage(false),
                storage(false),
                storage(false),
                Binding::Texture3d,
                storage(true),
            ],
        );
        GpuRenderer {
            pipeline: ctx.compute_pipeline(&RAYCAST, "trace", &layout),
            layout,
            adapter: ctx.adapter.clone(),
            ctx,
        }
    }

    /// A storage buffer holding `bytes` that the host writes and may copy out.
    fn storage(&self, label: &str, bytes: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra;
        self.ctx.buffer_with(label, bytes, usage)
    }

    /// Renders one frame, streaming bricks into a pool of at most `vram` bytes (with the
    /// frame's other buffers).
    pub fn render(
        &self,
        scene: &Scene,
        tables: &Tables,
        opts: &RenderOptions,
        vram: Option<VramBudget>,
    ) -> Result<(Image, RenderStats), RenderError> {
        let start = Instant::now();
        if opts.planes.len() > MAX_PLANES {
            return Err(RenderError::Request(format!(
                "--device gpu draws at most {MAX_PLANES} cutting planes ({} given): use --device cpu",
                opts.planes.len()
            )));
        }
        let setup = setup_frame(scene, tables, opts, false)?;
        let tracer = &setup.tracer;
        if tracer.views.len() > MAX_LEVELS {
            return Err(RenderError::Request(format!(
                "--device gpu draws at most {MAX_LEVELS} levels in one frame ({} here): use --device cpu",
                tracer.views.len()
            )));
        }
        let volumes: Vec<&bricks::Volume> = std::iter::once(&scene.amplitude)
            .chain(setup.occlusion)
            .collect();
        // Page entries: the bricks of every level drawn, level after level, per volume.
        let offsets: Vec<usize> = tracer
            .views
            .iter()
            .scan(0, |o, v| {
                let at = *o;
                *o += v.grid.brick_count();
                Some(at)
            })
            .collect();
        let pixels = opts.width * opts.height;
        let ray_bytes = (pixels * RAY_BYTES) as u64;
        let max_binding = self.ctx.max_binding();
        if ray_bytes > max_binding {
            return Err(RenderError::Request(format!(
                "--size {}x{}: the rays' state ({} MiB) exceeds this GPU's largest storage buffer ({} MiB): render smaller or with --device cpu",
                opts.width,
                opts.height,
                ray_bytes >> 20,
                max_binding >> 20
            )));
        }
        let apron = volumes
            .iter()
            .all(|v| tracer.views.iter().all(|view| v.has_faces(view.level)));
        let budget = (pixels, vram.unwrap_or_default(), apron);
        let mut shape = self.pool_shape(tracer, volumes.len(), budget)?;
        let atlas = (shape.atlas, shape.slot);
        let mut words = frame_words(scene, &setup, opts, volumes.len(), atlas, &offsets);
        let buffers = self.frame_buffers(tracer, &shape, &words, pixels);
        let frame = (scene, tracer, &volumes[..], &offsets[..]);
        let streamed = self.stream(frame, opts, &mut shape, &buffers, &mut words)?;
        let (image, taken, skipped) = self.image(&buffers, opts)?;
        let (bricks_total, bricks_visible, cells_per_level) =
            cut_counts(tracer, volumes.len() as u64);
        let stats = RenderStats {
            level: tracer.cut.kmin,
            cells_per_level,
            bricks_total,
            bricks_visible,
            bricks_loaded: streamed.loaded as u64,
            faces_loaded: streamed.faces as u64,
            bricks_selected: None,
            bricks_uploaded: streamed.uploaded,
            pool_slots: Some(shape.pool.slots() as u64),
            samples_taken: taken,
            samples_skipped: skipped,
            frames: streamed.passes as u64,
            seconds: start.elapsed().as_secs_f64(),
            device: self.ctx.describe(),
            occlusion_on_demand: None,
        };
        Ok((image, stats))
    }

    /// The pool: what the budget leaves beside the frame's buffers, no more than there are
    /// bricks, no more than the atlas's largest dimension allows.
    fn pool_shape(
        &self,
        tracer: &Tracer,
        volumes: usize,
        (pixels, vram, apron): (usize, VramBudget, bool),
    ) -> Result<PoolShape, RenderError> {
        let views = &tracer.views;
        let count = entries_per_volume(tracer);
        let entries = count * volumes;
        let b = views[0].grid.brick;
        let rows = views[0].tables.rows;
        let vram = vram.bytes();
        let fixed = frame_bytes(
            pixels,
            count,
            volumes,
            rows * views.len(),
            tracer.cut.leaf.len(),
        );
        let slot = b + apron as usize;
        let slot_bytes = (slot * slot * slot * 4) as u64;
        let per_axis = (self.ctx.limits.max_texture_dimension_3d as usize / slot).max(1);
        let slots = (vram.saturating_sub(fixed) / slot_bytes) as usize;
        if slots < MIN_SLOTS.min(entries) {
            return Err(RenderError::Request(format!(
                "--vram {vram}: beside the frame's buffers ({fixed} bytes) it holds {slots} bricks of {slot}³ f32 ({slot_bytes} bytes each); at least {MIN_SLOTS} are needed"
            )));
        }
        let slots = slots.min(entries).min(per_axis.pow(3));
        let ax = slots.min(per_axis);
        let ay = (slots / ax).min(per_axis);
        let az = (slots / (ax * ay)).min(per_axis);
        Ok(PoolShape {
            atlas: [ax, ay, az],
            slot,
            pool: Pool::new(ax * ay * az, entries),
        })
    }

    /// The frame's constant inputs, its state and the atlas, bound in the shader's order.
    fn frame_buffers(
        &self,
        tracer: &Tracer,
        shape: &PoolShape,
        words: &[u32],
        pixels: usize,
    ) -> FrameBuffers {
        let views = &tracer.views;
        let entries = shape.pool.page.len();
        let ([ax, ay, az], e) = (shape.atlas, shape.slot);
        let atlas = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("brick pool"),
            size: wgpu::Extent3d {
                width: (ax * e) as u32,
                height: (ay * e) as u32,
                depth_or_array_layers: (az * e) as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let atlas_view = atlas.create_view(&Default::default());
        // Per level drawn, its rows × 256 RGBA; then 256 colours of the colour map.
        let mut table: Vec<[f32; 4]> = views
            .iter()
            .flat_map(|v| v.tables.rgba.iter().copied())
            .collect();
        table.extend((0..BINS).map(|i| {
            let c = tracer.colormap.rgb(i as f64 / (BINS - 1) as f64);
            [c[0] as f32, c[1] as f32, c[2] as f32, 1.0]
        }));
        // The brick flag: visible (0/1), or in iso mode its side of the iso value.
        let iso = tracer.mode == Mode::Iso;
        let info: Vec<[u32; 2]> = views
            .iter()
            .flat_map(|v| {
                (0..v.visible.len()).map(move |i| {
                    let m = v.brick_max[i];
                    [
                        if iso {
                            v.iso_side[i] as u32
                        } else {
                            v.visible[i] as u32
                        },
                        if m.is_finite() { m } else { f32::MIN }.to_bits(),
                    ]
                })
            })
            .collect();
        let leaf: Vec<u32> = tracer.cut.leaf.iter().map(|&l| l as u32).collect();
        let none = wgpu::BufferUsages::empty();
        let src = wgpu::BufferUsages::COPY_SRC;
        let tables = self.storage("tables", bytemuck::cast_slice(&table), none);
        let bricks = self.storage("bricks", bytemuck::cast_slice(&info), none);
        let page = self.storage("page", bytemuck::cast_slice(&shape.pool.page), none);
        let cut = self.storage("cut", bytemuck::cast_slice(&leaf), none);
        let zeros = vec![0u32; entries];
        let feedback = self.storage("feedback", bytemuck::cast_slice(&zeros), src);
        let usage = self.storage("usage", bytemuck::cast_slice(&zeros), src);
        let mut ray0 = [0u32; RAY_BYTES / 4];
        // No sample index yet, no intensity yet (MIP), not yet in a cell, no previous iso
        // sample.
        ray0[4] = u32::MAX;
        ray0[11] = ISO_NO_SIDE;
        ray0[5] = (-3.0e38f32).to_bits();
        ray0[9] = (-1.0f32).to_bits();
        let rays_init: Vec<u32> = (0..pixels).flat_map(|_| ray0).collect();
        let rays = self.storage("rays", bytemuck::cast_slice(&rays_init), src);
        let suspended = self.storage("suspended", &[0u8; 4], src);
        let uniform = self.ctx.buffer_with(
            "frame",
            bytemuck::cast_slice(words),
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let group = bind::group(
            &self.ctx.device,
            "raycast",
            &self.layout,
            &[
                uniform.as_entire_binding(),
                tables.as_entire_binding(),
                bricks.as_entire_binding(),
                page.as_entire_binding(),
                feedback.as_entire_binding(),
                usage.as_entire_binding(),
                rays.as_entire_binding(),
                suspended.as_entire_binding(),
                wgpu::BindingResource::TextureView(&atlas_view),
                cut.as_entire_binding(),
            ],
        );
        let e4 = (entries * 4) as u64;
        FrameBuffers {
            uniform,
            page,
            feedback,
            usage,
            rays,
            suspended,
            atlas,
            group,
            feedback_back: self.ctx.readback_buffer(2 * e4 + 4),
        }
    }

    /// The passes: each dispatches a tile of rays, reads back which bricks they wait for, and
    /// uploads those (or halves the tile when they are more than the pool can take), until
    /// every tile's rays are done.
    fn stream(
        &self,
        (scene, tracer, volumes, offsets): (&Scene, &Tracer, &[&bricks::Volume], &[usize]),
        opts: &RenderOptions,
        shape: &mut PoolShape,
        buffers: &FrameBuffers,
        words: &mut [u32],
    ) -> Result<Streamed, RenderError> {
        let views = &tracer.views;
        let b = views[0].grid.brick;
        let count = entries_per_volume(tracer);
        let entries = count * volumes.len();
        let e4 = (entries * 4) as u64;
        let pool = &mut shape.pool;
        let loaded: Vec<Loaded> = volumes.iter().map(|_| Loaded::default()).collect();
        let apron = shape.slot > b;
        let (mut uploaded, mut passes) = (0u64, 0u32);
        // Tiles of pixels still to finish, the current one last: [x0, y0, x1, y1).
        let mut tiles = vec![[0, 0, opts.width, opts.height]];
        while let Some(&tile) = tiles.last() {
            passes += 1;
            words[FRAME_PASS] = passes;
            words[FRAME_TILE..FRAME_TILE + 4].copy_from_slice(&tile.map(|x| x as u32));
            let queue = &self.ctx.queue;
            queue.write_buffer(&buffers.uniform, 0, bytemuck::cast_slice(words));
            queue.write_buffer(&buffers.page, 0, bytemuck::cast_slice(&pool.page));
            let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
            encoder.clear_buffer(&buffers.feedback, 0, None);
            encoder.clear_buffer(&buffers.suspended, 0, None);
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &buffers.group, &[]);
                pass.dispatch_workgroups(
                    ((tile[2] - tile[0]) as u32).div_ceil(WORKGROUP),
                    ((tile[3] - tile[1]) as u32).div_ceil(WORKGROUP),
                    1,
                );
            }
            let back = &buffers.feedback_back;
            encoder.copy_buffer_to_buffer(&buffers.feedback, 0, back, 0, e4);
            encoder.copy_buffer_to_buffer(&buffers.usage, 0, back, e4, e4);
            encoder.copy_buffer_to_buffer(&buffers.suspended, 0, back, 2 * e4, 4);
            let index = queue.submit([encoder.finish()]);
            let bytes = read_back(&self.ctx.device, back, index)?;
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
                tiles.extend(halves(tile));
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
                    let grid = (&views[view].grid, level);
                    load(scene, volumes[vol], grid, idx, apron, &loaded[vol])
                })
                .collect::<Result<Vec<_>, _>>()?;
            for ((entry, slot), brick) in placed.into_iter().zip(bricks) {
                match brick {
                    None => pool.set_empty(entry, slot),
                    Some(data) => {
                        self.upload(&buffers.atlas, (shape.atlas, shape.slot), slot, &data);
                        uploaded += 1;
                    }
                }
            }
        }
        let (bricks, faces) = loaded
            .into_iter()
            .map(Loaded::counts)
            .fold((0, 0), |(b, f), (x, y)| (b + x, f + y));
        Ok(Streamed {
            passes,
            uploaded,
            loaded: bricks,
            faces,
        })
    }

    /// Writes a brick's values into its slot of the atlas.
    fn upload(
        &self,
        atlas: &wgpu::Texture,
        ([ax, ay, _], edge): ([usize; 3], usize),
        slot: usize,
        data: &ndarray::Array3<f32>,
    ) {
        let shape = data.shape();
        let origin = [slot % ax, (slot / ax) % ay, slot / (ax * ay)].map(|s| (s * edge) as u32);
        let values = data.as_slice().expect("bricks are in standard layout");
        self.ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: atlas,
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
    }

    /// The rays' colours over the background as the CPU composes them, and the samples they
    /// took and skipped.
    fn image(
        &self,
        buffers: &FrameBuffers,
        opts: &RenderOptions,
    ) -> Result<(Image, u64, u64), RenderError> {
        let pixels = opts.width * opts.height;
        let ray_bytes = (pixels * RAY_BYTES) as u64;
        let rays_back = self.ctx.readback_buffer(ray_bytes);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&buffers.rays, 0, &rays_back, 0, ray_bytes);
        let index = self.ctx.queue.submit([encoder.finish()]);
        let bytes = read_back(&self.ctx.device, &rays_back, index)?;
        let state: &[u32] = bytemuck::cast_slice(&bytes);
        let mut image = Image {
            width: opts.width,
            height: opts.height,
            rgb: Vec::with_capacity(3 * pixels),
            alpha: Vec::with_capacity(pixels),
            depth: Vec::new(),
        };
        let iso = opts.mode == Mode::Iso;
        let (mut taken, mut skipped) = (0u64, 0u64);
        for ray in state.chunks_exact(RAY_BYTES / 4) {
            let f = |i: usize| f32::from_bits(ray[i]);
            let alpha = f(3);
            for ch in 0..3 {
                image
                    .rgb
                    .push(byte(f(ch) + (1.0 - alpha) * opts.background[ch]));
            }
            image.alpha.push(alpha);
            if iso {
                // A ray that met the surface holds its distance in word 10.
                let hit = ray[11] == ISO_HIT;
                image.depth.push(if hit { f(10) } else { f32::INFINITY });
            }
            taken += ray[7] as u64;
            skipped += ray[8] as u64;
        }
        Ok((image, taken, skipped))
    }
}

/// A tile of pixels [x0, y0, x1, y1) cut in two along its longer side, the second half first
/// (the last one is drawn next).
fn halves(tile: [usize; 4]) -> [[usize; 4]; 2] {
    let (tw, th) = (tile[2] - tile[0], tile[3] - tile[1]);
    if tw >= th {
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
    }
}
