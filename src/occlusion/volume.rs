//! Occlusion of a stored volume, brick by brick: `seisocc occlusion STORE.zarr`.
//!
//! The unit of work is a *tile*: g × g columns of bricks of the chosen level (g = 2 when the
//! memory budget allows, since a larger tile reads relatively less halo), cut along the samples
//! into slabs of whole bricks. Each slab is read with a halo of the mask's radii through the
//! brick cache (`bricks::window`), clipped to the volume (outside it the kernel sees a virtual
//! invalid halo, never stored), computed by the pipeline's `occlusion_into` straight into the
//! tile's output columns; finished columns are written to `NAME/K` with their brick statistics,
//! fed to the histogram, and halved into the coarser levels (`crate::store::levels`). Tiles run
//! in parallel, a batch at a time, in Morton order.
//!
//! The exact kernels make the result independent of the tile and slab sizes (tests check it),
//! so the bricking is only a matter of memory and speed. A `--region` computes only the
//! columns and bricks it touches; `--level K` works on LOD level K with radii scaled by 2^-K.
//! The volume's attributes record every parameter; `state` is `computing` until the end.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use ndarray::{s, Array3};
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{
    window, Boundary, BrickCache, BrickError, BrickGrid, BrickSource, CachedSource, Encoding,
    Store, Volume, VolumeSpec,
};

use super::gpu::{occlusion_into_gpu, GpuOcclusion, Kernel};
use super::job::{record, refused, resolve, Device, Job, OcclusionError, Summary};
use super::params::Params;
use super::pipeline::occlusion_into;
use super::prepare::Tile;
use super::scratch;
use crate::gpu::{AdapterChoice, GpuContext, GpuError};
use crate::store::levels::{columns_in_order, morton};
use crate::store::names;
use crate::store::open::open_complete;
use crate::store::region::VoxelRegion;
use crate::store::staged::{Staged, Written};

/// Computes `job` on the store at `path`. `progress` receives output voxels as they finish.
pub fn run(
    path: &Path,
    job: &Job,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Summary, OcclusionError> {
    run_on(path, job, None, progress)
}

/// [`run`] on a device the caller has open (`context`), shared with its other GPU work,
/// where `job.device` asks for a GPU; without one, the device `job.device` names is opened.
pub fn run_on(
    path: &Path,
    job: &Job,
    context: Option<&Arc<GpuContext>>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Summary, OcclusionError> {
    run_until(path, job, context, progress, &AtomicBool::new(false))
}

/// [`run_on`], stopped with [`OcclusionError::Cancelled`] soon after `cancel` is set (at the
/// next slab). The output is written under a staging name and takes the place of an older
/// volume of its name only once complete, so a cancelled or failed job leaves the store as it
/// was (its staging volume deleted), and a job can always be started again.
pub fn run_until(
    path: &Path,
    job: &Job,
    context: Option<&Arc<GpuContext>>,
    progress: &(dyn Fn(u64) + Sync),
    cancel: &AtomicBool,
) -> Result<Summary, OcclusionError> {
    let start = Instant::now();
    let p = prepare(path, job)?;
    // One writer per volume: held until the staging volume has taken the old one's place.
    // Resuming takes over a killed writer's lock, which is what resuming is for.
    let lock = p
        .store
        .lock_volume(&job.name, job.break_lock || job.resume)?;
    let mut staged = Staged::begin(
        &p.store,
        &p.spec(job),
        job.level,
        p.needed.clone(),
        job.resume,
    )?;
    let took_over = lock.broke.as_ref().map(|o| o.describe());
    let run = Run {
        path,
        job,
        context,
        progress,
        cancel,
        start,
    };
    match compute(&run, &p, &mut staged, took_over) {
        Ok(summary) => {
            let mut attrs = p.attrs.clone();
            attrs.insert(
                "summary".into(),
                serde_json::to_value(&summary).unwrap_or(Value::Null),
            );
            staged.finish(attrs)?;
            Ok(summary)
        }
        Err(e) => {
            // Best effort: the error is what the caller needs to hear.
            let _ = staged.abandon();
            Err(e)
        }
    }
}

/// A job resolved against its store: what every way of running it needs.
pub(crate) struct Prepared {
    pub(crate) store: Store,
    input: Volume,
    pub(crate) levels: Vec<BrickGrid>,
    params: Params,
    mask: super::mask::Mask,
    range: (f64, f64),
    algorithm: super::params::Algorithm,
    region: Option<VoxelRegion>,
    region_k: VoxelRegion,
    /// The columns to compute, in Morton order (a region's only).
    pub(crate) needed: Vec<[usize; 2]>,
    /// The output's attributes: the parameters recorded, the base level.
    pub(crate) attrs: Map<String, Value>,
}

impl Prepared {
    /// Brings the input's files for `columns` of `level` and the ring of halo columns around
    /// them from a remote store's origin, 16 at a time (nothing to do for a local store):
    /// the reads that follow find them on disk.
    pub(crate) fn prefetch(&self, level: usize, columns: &[[usize; 2]]) -> std::io::Result<()> {
        let grid = self.levels[level];
        let ring = self.mask.radii[0]
            .max(self.mask.radii[1])
            .div_ceil(grid.brick);
        let [nx, ny, _] = grid.bricks();
        let mut wanted = std::collections::BTreeSet::new();
        for c in columns {
            for i in c[0].saturating_sub(ring)..(c[0] + ring + 1).min(nx) {
                for j in c[1].saturating_sub(ring)..(c[1] + ring + 1).min(ny) {
                    wanted.insert([i, j]);
                }
            }
        }
        let files: Vec<_> = wanted
            .into_iter()
            .map(|c| self.input.column_file(level, c))
            .collect();
        bricks::origin::prefetch(&files, 16)
    }

    /// The output volume's spec.
    pub(crate) fn spec(&self, job: &Job) -> VolumeSpec {
        VolumeSpec {
            name: job.name.clone(),
            grid: self.levels[0],
            encoding: Encoding::F32,
            codec: job.codec,
            attributes: self.attrs.clone(),
        }
    }
}

/// Opens the store at `path` and resolves `job` against it (levels, parameters, range,
/// region, the columns to compute, the attributes to record), refusing what cannot run.
pub(crate) fn prepare(path: &Path, job: &Job) -> Result<Prepared, OcclusionError> {
    let store = open_complete(path)?;
    let input = store.volume(&job.input)?;
    let levels = input.levels().to_vec();
    let k = job.level;
    if k >= levels.len() {
        return Err(refused(
            path,
            format!(
                "--level {k}: '{}' has levels 0 to {}",
                job.input,
                levels.len() - 1
            ),
        ));
    }
    let (params, mask, range) = resolve(&store, job)?;
    // On the GPU a bilateral mask takes the level kernel: recorded as what runs.
    let params = match job.device {
        Device::Gpu => params.on_gpu(),
        _ => params,
    };
    let algorithm = params.resolved_algorithm()?;
    let grid = levels[k];
    let region = match &job.region {
        Some(spec) => Some(
            spec.resolve(
                &store
                    .root_attributes()?
                    .get(names::GEOMETRY)
                    .cloned()
                    .unwrap_or(Value::Null),
                levels[0].shape,
            )?,
        ),
        None => None,
    };
    let region_k = region
        .map(|r| r.at_level(k))
        .unwrap_or(VoxelRegion::all(grid.shape));

    if store.exists(&job.name) {
        if !job.overwrite {
            return Err(refused(
                path,
                format!(
                    "a volume '{}' exists: choose another --name, or --overwrite",
                    job.name
                ),
            ));
        }
        if job.name == job.input {
            return Err(refused(path, "--name must differ from --input"));
        }
    }
    let needed: Vec<[usize; 2]> = columns_in_order(&grid)
        .into_iter()
        .filter(|c| {
            let e = grid.extent([c[0], c[1], 0]);
            region_k.overlaps(
                [e[0].0, e[1].0, region_k.lo[2]],
                [e[0].1, e[1].1, region_k.hi[2]],
            )
        })
        .collect();
    let mut record = record(job, &params, &mask, range)?;
    record["region"] = json!(region);
    let mut attrs = Map::new();
    attrs.insert(names::OCCLUSION.into(), record);
    attrs.insert(names::BASE_LEVEL.into(), json!(k));
    Ok(Prepared {
        store,
        input,
        levels,
        params,
        mask,
        range,
        algorithm,
        region,
        region_k,
        needed,
        attrs,
    })
}

/// How a computation is run: where, for whom, and when to stop.
pub(crate) struct Run<'a> {
    pub(crate) path: &'a Path,
    pub(crate) job: &'a Job,
    pub(crate) context: Option<&'a Arc<GpuContext>>,
    pub(crate) progress: &'a (dyn Fn(u64) + Sync),
    pub(crate) cancel: &'a AtomicBool,
    pub(crate) start: Instant,
}

/// Computes the columns `staged` has still to do, tile by tile, and writes them.
pub(crate) fn compute(
    run: &Run,
    p: &Prepared,
    staged: &mut Staged,
    took_over_lock: Option<String>,
) -> Result<Summary, OcclusionError> {
    let Run {
        path,
        job,
        context,
        progress,
        cancel,
        start,
    } = *run;
    let (params, mask, algorithm) = (&p.params, &p.mask, p.algorithm);
    let (grid, region_k, (lo, hi)) = (p.levels[job.level], p.region_k, p.range);
    let (input, k) = (&p.input, job.level);
    // Tiles: g × g columns, slabs of whole bricks, sized by the memory budget.
    let b = grid.brick;
    let r = mask.radii;
    let threads = rayon::current_num_threads().max(1);
    let cache = BrickCache::new((job.memory / 4) as usize);
    let budget = (job.memory as f64 * 0.6).max(1.0);
    // Bytes per haloed voxel in flight: the window (f32) and its slab of output for the box
    // sweep; the fixed-point fields and passes of the other kernels.
    let sweep = params.is_box_sweep(algorithm);
    let per_voxel = if sweep { 12.0 } else { 48.0 };
    // Tiles in flight at once: a wide tile's crossline strips (~128 each, box sweep) already
    // share the threads, so fewer tiles run side by side.
    let in_flight = |g: usize| {
        let strips = if sweep { (g * b).div_ceil(128) } else { 1 };
        threads.div_ceil(strips).max(1)
    };
    let cost = |g: usize, h: usize| -> f64 {
        let halo = ((g * b + 2 * r[0]) * (g * b + 2 * r[1]) * (h + 2 * r[2])) as f64;
        // The tile's output columns (f32), their halves and copies on the way to the store.
        (halo * per_voxel + (g * b * g * b * grid.shape[2]) as f64 * 8.0) * in_flight(g) as f64
    };
    let depth = grid.shape[2].div_ceil(b) * b;
    // The tile (g columns square, slabs of h samples) that fits and reads the least halo per
    // voxel: (gB + 2r)²(h + 2r) / ((gB)² h), no wider than the level nor deeper than it.
    let widest = grid.bricks()[0].max(grid.bricks()[1]).next_power_of_two();
    let overhead = |g: usize, h: usize| {
        let w = (g * b) as f64;
        (w + 2.0 * r[0] as f64) * (w + 2.0 * r[1] as f64) * (h + 2 * r[2]) as f64
            / (w * w * h as f64)
    };
    let mut best = (1, b);
    for g in [1, 2, 4, 8].into_iter().filter(|&g| g <= widest) {
        let mut h = b;
        while h < depth && cost(g, h + b) <= budget {
            h += b;
        }
        if cost(g, h) <= budget && overhead(g, h) < overhead(best.0, best.1) {
            best = (g, h);
        }
    }
    let (g, h) = best;
    let batch_size = in_flight(g);

    // Tiles of the columns still to compute (all of them, unless a killed run is resumed).
    let remaining = staged.remaining();
    let mut tiles: Vec<[usize; 2]> = remaining.iter().map(|c| [c[0] / g, c[1] / g]).collect();
    tiles.sort_by_key(|t| morton(t[0], t[1]));
    tiles.dedup();
    let remaining_set: std::collections::HashSet<[usize; 2]> = remaining.iter().copied().collect();
    let z_bricks = (region_k.lo[2] / b, region_k.hi[2].div_ceil(b));

    let source = input.level(k);
    let cached = CachedSource {
        source: &source,
        cache: &cache,
        array: job.input.as_str().into(),
        level: k,
    };
    let open = |choice| {
        let ctx = match context {
            Some(ctx) => ctx.clone(),
            None => GpuContext::open(choice)?,
        };
        Ok::<_, GpuError>(GpuOcclusion::new(ctx, job.vram))
    };
    let gpu = match job.device {
        Device::Cpu => None,
        Device::Gpu => {
            Kernel::of(params)?;
            Some(open(AdapterChoice::AnyIncludingSoftware)?)
        }
        Device::Auto if Kernel::of(params).is_ok() => open(AdapterChoice::Hardware).ok(),
        Device::Auto => None,
    };
    let device = match &gpu {
        Some(g) => format!(
            "GPU: {} ({}, {})",
            g.adapter.name, g.adapter.backend, g.adapter.device_type
        ),
        None => format!("CPU ({threads} threads)"),
    };
    let ctx = TileContext {
        cancel,
        gpu: gpu.as_ref(),
        grid,
        params,
        input,
        source: &cached,
        g,
        slab: h,
        z_bricks,
        in_flight: batch_size,
    };
    let (mut voxels, mut invalid, mut read) = (0u64, 0u64, 0u64);
    for batch in tiles.chunks(batch_size) {
        // Per column, in parallel: write it, take its statistics and histogram, halve it.
        let staged_ref = &staged;
        let results: Vec<(TileOutput, Vec<Written>)> = batch
            .par_iter()
            .map(|&t| {
                let mut o = compute_tile(&ctx, t, &remaining_set)?;
                let done = std::mem::take(&mut o.columns)
                    .into_par_iter()
                    .map(|(c, data)| Ok(staged_ref.write(c, data.view())?))
                    .collect::<Result<Vec<_>, OcclusionError>>()?;
                progress(o.voxels);
                Ok((o, done))
            })
            .collect::<Result<_, OcclusionError>>()?;
        let mut written = Vec::new();
        for (o, done) in results {
            voxels += o.voxels;
            invalid += o.invalid;
            read += o.read;
            written.extend(done);
        }
        staged.batch_done(written)?;
    }
    Ok(Summary {
        store: path.display().to_string(),
        name: job.name.clone(),
        input: job.input.clone(),
        level: k,
        shape: grid.shape,
        radii: r,
        mask: *mask,
        mapping: params.mapping.describe(),
        boundary: job.boundary,
        algorithm: algorithm.name(),
        range: [lo, hi],
        region: p.region,
        tile_columns: g,
        slab_samples: h,
        columns: staged.order_done().len() + staged.remaining().len(),
        resumed_at_column: staged.resumed_at(),
        voxels,
        invalid_voxels: invalid,
        read_per_output: read as f64 / voxels.max(1) as f64,
        bricks_decoded: cache.stats().misses,
        device,
        gpu_stages: gpu.as_ref().map(|g| g.take_timings()),
        took_over_lock,
        seconds: start.elapsed().as_secs_f64(),
    })
}

struct TileContext<'a> {
    /// Set when the job is to stop.
    cancel: &'a AtomicBool,
    /// The GPU the box sums run on, if any.
    gpu: Option<&'a GpuOcclusion>,
    grid: BrickGrid,
    params: &'a Params,
    input: &'a Volume,
    source: &'a CachedSource<'a, bricks::LevelSource<'a>>,
    g: usize,
    slab: usize,
    /// Bricks along the samples to compute: [first, end).
    z_bricks: (usize, usize),
    /// Tiles computed side by side.
    in_flight: usize,
}

struct TileOutput {
    columns: Vec<([usize; 2], Array3<f32>)>,
    voxels: u64,
    invalid: u64,
    read: u64,
}

/// One tile: its needed columns, computed slab by slab.
fn compute_tile(
    ctx: &TileContext,
    tile: [usize; 2],
    needed: &std::collections::HashSet<[usize; 2]>,
) -> Result<TileOutput, OcclusionError> {
    let grid = ctx.grid;
    let b = grid.brick;
    let [ni, nj, nk] = grid.bricks();
    let cols: Vec<[usize; 2]> = (tile[0] * ctx.g..((tile[0] + 1) * ctx.g).min(ni))
        .flat_map(|i| (tile[1] * ctx.g..((tile[1] + 1) * ctx.g).min(nj)).map(move |j| [i, j]))
        .filter(|c| needed.contains(c))
        .collect();
    let lo = [0, 1].map(|a| cols.iter().map(|c| c[a]).min().unwrap_or(0) * b);
    let hi =
        [0, 1].map(|a| ((cols.iter().map(|c| c[a]).max().unwrap_or(0) + 1) * b).min(grid.shape[a]));
    let r = ctx.params.mask.radii;
    let mut data = scratch::output_filled([hi[0] - lo[0], hi[1] - lo[1], grid.shape[2]], f32::NAN);
    let (mut voxels, mut invalid, mut read) = (0u64, 0u64, 0u64);
    let slab_bricks = ctx.slab / b;
    let mut kz = ctx.z_bricks.0;
    while kz < ctx.z_bricks.1.min(nk) {
        let kz_end = (kz + slab_bricks).min(ctx.z_bricks.1).min(nk);
        let (z0, z1) = (kz * b, (kz_end * b).min(grid.shape[2]));
        kz = kz_end;
        if ctx.cancel.load(Ordering::Relaxed) {
            return Err(OcclusionError::Cancelled);
        }
        // Nothing stored in or around the slab: every output is invalid.
        if !any_stored(ctx, lo, hi, (z0, z1))? {
            continue;
        }
        // The slab grown by the radii, clipped to the volume: outside it every voxel is
        // invalid, which the kernel takes as a virtual halo rather than stored NaN.
        let want = [(lo[0], hi[0]), (lo[1], hi[1]), (z0, z1)];
        let span = |a: usize| {
            let a0 = want[a].0.saturating_sub(r[a]);
            let a1 = (want[a].1 + r[a]).min(grid.shape[a]);
            (a0, a1 - a0)
        };
        let [(x0, sx), (y0, sy), (w0, sz)] = [span(0), span(1), span(2)];
        let origin = [x0 as isize, y0 as isize, w0 as isize];
        let shape = [sx, sy, sz];
        prefetch(ctx, origin, shape)?;
        let halo = window(ctx.source, &grid, origin, shape, Boundary::Invalid)?;
        let t = Tile {
            data: halo.data.view(),
            origin,
            volume: grid.shape,
        };
        let view = data.slice_mut(s![.., .., z0..z1]);
        let report = match ctx.gpu {
            Some(g) => occlusion_into_gpu(g, &t, ctx.params, [lo[0], lo[1], z0], view)?,
            None => occlusion_into(
                &t,
                ctx.params,
                [lo[0], lo[1], z0],
                view,
                threads_per_tile(ctx),
            )?,
        };
        voxels += report.voxels;
        invalid += report.invalid;
        read += shape.iter().product::<usize>() as u64;
    }
    let columns = cols
        .iter()
        .map(|c| {
            let e = grid.extent([c[0], c[1], 0]);
            let v = data.slice(s![
                e[0].0 - lo[0]..e[0].1 - lo[0],
                e[1].0 - lo[1]..e[1].1 - lo[1],
                ..
            ]);
            (*c, v.to_owned())
        })
        .collect();
    Ok(TileOutput {
        columns,
        voxels,
        invalid,
        read,
    })
}

/// Decodes the bricks a window touches in parallel, into the cache (the window's assembly
/// then copies from there).
fn prefetch(ctx: &TileContext, origin: [isize; 3], shape: [usize; 3]) -> Result<(), BrickError> {
    let grid = ctx.grid;
    let b = grid.brick as isize;
    let range = |a: usize| {
        let lo = origin[a].max(0);
        let hi = (origin[a] + shape[a] as isize).min(grid.shape[a] as isize);
        (lo / b) as usize..((hi + b - 1) / b).max(lo / b) as usize
    };
    let bricks: Vec<[usize; 3]> = range(0)
        .flat_map(|i| range(1).flat_map(move |j| range(2).map(move |k| [i, j, k])))
        .collect();
    bricks
        .par_iter()
        .try_for_each(|&bi| ctx.source.brick(&grid, bi).map(|_| ()))
}

/// Strips a tile asks for: its share of the threads.
fn threads_per_tile(ctx: &TileContext) -> usize {
    (rayon::current_num_threads() / ctx.in_flight).max(1)
}

/// Whether any brick of the slab holds data (where none does, every centre is invalid).
fn any_stored(
    ctx: &TileContext,
    lo: [usize; 2],
    hi: [usize; 2],
    z: (usize, usize),
) -> Result<bool, BrickError> {
    let grid = ctx.grid;
    let b = grid.brick;
    let range = |l: usize, h: usize| (l / b, h.div_ceil(b));
    let (x0, x1) = range(lo[0], hi[0]);
    let (y0, y1) = range(lo[1], hi[1]);
    let (z0, z1) = range(z.0, z.1);
    for i in x0..x1 {
        for j in y0..y1 {
            for kz in z0..z1 {
                if ctx.input.is_stored(ctx.source.level, [i, j, kz])? {
                    return Ok(true);
                }
            }
        }
    }
    Ok(false)
}
