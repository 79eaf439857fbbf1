//! `seisocc ingest`: a SEG-Y survey into a brick store, in one pass and bounded memory.
//!
//! Columns of bricks (brick × brick traces, all samples) are read from the file (a run of
//! consecutive traces at a time, by positioned reads) in Morton order by workers that never wait
//! for one another; each column is written to `amplitude/0`, its brick statistics, histogram
//! counts and half taken brick by brick as it is encoded, and its half fed to the LOD pyramid,
//! whose coarse columns are encoded by the worker that completes them; the store's writer thread
//! writes both. A journal records how many columns are done without a gap; the completion
//! marker is written last, after every file is synced. `--resume` reopens an unfinished store, rebuilds statistics, histogram and pending
//! coarse columns from what is stored, and continues, giving the values of an uninterrupted run.
//!
//! Quantised stores (i16, i8) span the survey's range, found by a first pass over the samples;
//! every value stored, at every level, is what reads back (`Encoding::round_trip`), so that the
//! pyramid and the statistics describe the store exactly.

pub mod columns;
pub mod journal;
pub mod pyramid;
pub mod raw;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use ndarray::{s, Array3};
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{
    halve, halve_brick_known, BrickCodec, BrickError, BrickGrid, BrickStats, Encoding, PlainSpec,
    ShardWrite, Store, Volume, VolumeSpec,
};

use crate::segy::{infer_geometry, Geometry, GeometryOptions, ReadOptions, SegyError, SegyFile};

use crate::store::levels::{
    brick_stats_into, cascade, column_stats, stats_grid, write_statistics, write_trace_mask,
    Histograms, Pyramid,
};
use crate::store::names;
use bricks::QuantisationError;
use columns::{columns_in_order, read_column};
use journal::Journal;
use pyramid::Progress;

/// Sample storage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Quantize {
    None,
    I16,
    I8,
}

/// What to ingest and how.
#[derive(Clone, Debug)]
pub struct IngestOptions {
    pub read: ReadOptions,
    pub geometry: GeometryOptions,
    pub brick: usize,
    pub quantize: Quantize,
    /// The bricks' byte shuffle and zstd level.
    pub codec: BrickCodec,
    /// Memory budget in bytes for columns in flight.
    pub memory: u64,
    pub resume: bool,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            read: ReadOptions::default(),
            geometry: GeometryOptions::default(),
            brick: 64,
            quantize: Quantize::None,
            codec: BrickCodec::default(),
            memory: 1 << 30,
            resume: false,
        }
    }
}

/// Errors of ingest.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Segy(#[from] SegyError),
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
}

impl IngestError {
    /// Whether the input (or the command) is at fault: exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            IngestError::Segy(e) => e.is_bad_input(),
            IngestError::Store(BrickError::Io(_)) => false,
            _ => true,
        }
    }
}

/// What an ingest did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IngestSummary {
    pub store: String,
    pub levels: usize,
    pub brick: usize,
    pub bricks_stored: u64,
    pub bricks_empty: u64,
    pub traces: u64,
    pub segy_sample_bytes: u64,
    pub store_bytes: u64,
    /// Uncompressed f32 bytes of every level over bytes on disk.
    pub compression_ratio: f64,
    pub quantisation: Option<QuantisationError>,
    pub resumed_at_column: Option<usize>,
    pub columns: usize,
    /// Columns in flight at once (what `--memory` and the threads allow).
    pub workers: usize,
    /// Whether level-0 shards went to the store's writer thread (`false`: each worker wrote
    /// its own, so that more workers fit the budget).
    pub write_behind: bool,
}

/// Ingests `segy` into a new store at `out` (or resumes it). `progress` receives bytes of SEG-Y
/// trace data done.
pub fn ingest(
    segy: &Path,
    out: &Path,
    options: &IngestOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<IngestSummary, IngestError> {
    if !bricks::grid::valid_brick_size(options.brick) {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: format!(
                "--brick {} is not a power of two from 16 to 256",
                options.brick
            ),
        });
    }
    let file = SegyFile::open(segy, &options.read)?;
    let geometry = infer_geometry(&file, &options.geometry)?;
    let grid = BrickGrid::new(
        [
            geometry.inlines.count,
            geometry.crosslines.count,
            geometry.samples.count,
        ],
        options.brick,
    );
    let order = columns_in_order(&grid);
    let source = source_record(segy, &file, options);

    let (store, volume, journal) = if options.resume {
        resume_store(out, &source)?
    } else {
        if out.exists() {
            return Err(IngestError::Refused { path: out.to_path_buf(), problem: "already exists: remove it, choose another name, or continue an unfinished ingest with --resume".into() });
        }
        let encoding = match options.quantize {
            Quantize::None => Encoding::F32,
            q => {
                let (min, max) = sample_range(&file)?;
                Encoding::quantised(if q == Quantize::I16 { 16 } else { 8 }, min, max)
            }
        };
        create_store(out, &file, &geometry, grid, encoding, options, &source)?
    };
    let levels = volume.levels().to_vec();
    let encoding = volume.encoding();

    // State rebuilt from the store (empty for a fresh ingest).
    let done = journal.columns_done.min(order.len());
    let mut brick_stats: Vec<Option<Vec<BrickStats>>> = vec![None; order.len()];
    let accumulators = Histograms::new();
    let mut pyramid = Pyramid::new(levels.clone());
    if done > 0 {
        rebuild(&volume, &order[..done], &mut brick_stats, &accumulators)?;
        rebuild_pyramid(&volume, &order, done, &mut pyramid)?;
    }
    let quant_error = journal.quantisation.unwrap_or_default();

    let headers = create_headers(&store, &grid, &file)?;
    let column_bytes = (grid.brick * grid.brick * grid.shape[2] * 4) as u64;
    // A column in flight holds about six column-sized buffers at its peak (its voxels, the encoded
    // shard and the one before it, queued for the store's writer thread with the coarse shards
    // it completes, its half and its share of the coarse columns waiting in the pyramid; its
    // traces are read into a small buffer, nothing of the file stays mapped): the number of
    // workers, each holding one column at a time, is what the budget allows, at most one per
    // thread.
    //
    // Shards a worker writes itself, with no queue behind it, leave about four per column
    // (measured on 1 GB at --memory 256MiB: peak RSS 193 MB with two such workers, against
    // 248 MB for two and 137 MB for one with the queue). When the budget allows more workers
    // that way than with the queue, they write their own shards: a tight budget buys a second
    // core's work with the disk's time on the worker's.
    let threads = rayon::current_num_threads();
    let workers_for = |per_column: u64| {
        ((options.memory / (per_column * column_bytes).max(1)) as usize).clamp(1, threads)
    };
    let (behind, direct) = (workers_for(6), workers_for(4));
    let budget_workers = behind.max(direct);
    let write_behind = behind >= direct;
    let pause_after = std::env::var("SEISOCC_INGEST_PAUSE_AFTER_COLUMNS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok());

    // Workers take columns in order and carry each one's halves up the pyramid themselves, so no
    // worker waits for another between columns. A column counts as done (and the journal moves
    // past it) only once every column before it is done: the journal's count stays a prefix whose
    // coarse columns are all written, which is what resume relies on.
    let limit = match pause_after {
        Some(n) if n < order.len() => n.max(done),
        _ => order.len(),
    };
    let shared = Shared {
        file: &file,
        geometry: &geometry,
        grid: &grid,
        volume: &volume,
        headers: &headers,
        encoding,
        write: if write_behind {
            ShardWrite::Behind
        } else {
            ShardWrite::Direct
        },
        accumulators: &accumulators,
        pyramid: Mutex::new(pyramid),
        failure: Mutex::new(None),
        finished: Mutex::new(Finished {
            next: done,
            done,
            quant: vec![None; order.len()],
            stats: brick_stats,
            quant_error,
        }),
        saved: Arc::new(AtomicUsize::new(done)),
    };
    let workers = budget_workers.min(limit.saturating_sub(done)).max(1);
    rayon::scope(|s| {
        for _ in 0..workers {
            s.spawn(|_| shared.work(&order, limit, out, &journal, progress));
        }
    });
    if let Some(e) = lock(&shared.failure).take() {
        return Err(e);
    }
    if limit < order.len() {
        // A test hook: stop here so that a test can kill the process part-way.
        loop {
            std::thread::sleep(std::time::Duration::from_secs(60));
        }
    }
    let Finished {
        stats: brick_stats,
        quant_error,
        ..
    } = shared
        .finished
        .into_inner()
        .unwrap_or_else(|p| p.into_inner());

    let grid0 = stats_grid(
        &grid,
        order
            .iter()
            .zip(brick_stats)
            .map(|(c, s)| (*c, s.unwrap_or_default())),
    );
    let (stored, empty) = write_statistics(&store, &volume, 0, grid0, &accumulators.total())?;
    store.mark_complete()?;
    let _ = std::fs::remove_file(Journal::path(out));
    let store_bytes = store.bytes_on_disk();
    let raw: u64 = levels
        .iter()
        .map(|l| l.shape.iter().product::<usize>() as u64 * 4)
        .sum();
    Ok(IngestSummary {
        store: out.display().to_string(),
        levels: levels.len(),
        brick: grid.brick,
        bricks_stored: stored,
        bricks_empty: empty,
        traces: geometry.traces,
        segy_sample_bytes: geometry.traces * (file.samples() * file.layout.format.size()) as u64,
        store_bytes,
        compression_ratio: raw as f64 / store_bytes.max(1) as f64,
        quantisation: (encoding != Encoding::F32).then_some(quant_error),
        resumed_at_column: options.resume.then_some(done),
        columns: order.len(),
        workers,
        write_behind,
    })
}

struct ColumnResult {
    stats: Vec<BrickStats>,
    halved: Array3<f32>,
    traces: u64,
    quant_error: QuantisationError,
}

/// What the workers share.
struct Shared<'a> {
    file: &'a SegyFile,
    geometry: &'a Geometry,
    grid: &'a BrickGrid,
    volume: &'a Volume,
    headers: &'a bricks::PlainArray,
    encoding: Encoding,
    /// How every level's shards are written: by the store's writer thread, or by the worker
    /// itself under a tight budget ([`Volume::write_shard`]).
    write: ShardWrite,
    accumulators: &'a Histograms,
    pyramid: Mutex<Pyramid>,
    /// The first error; workers stop taking columns once it is set.
    failure: Mutex<Option<IngestError>>,
    finished: Mutex<Finished>,
    /// The count the journal on disk holds.
    saved: Arc<AtomicUsize>,
}

/// Which columns are taken and done.
struct Finished {
    /// The next column to take.
    next: usize,
    /// Columns done without a gap from the first.
    done: usize,
    /// Each finished column's quantisation error (None: not finished).
    quant: Vec<Option<QuantisationError>>,
    stats: Vec<Option<Vec<BrickStats>>>,
    /// Merged over the first `done` columns, in order (so a resumed ingest reports what an
    /// uninterrupted one does).
    quant_error: QuantisationError,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared<'_> {
    /// A worker: takes columns in order until `limit`, each written with the coarse columns it
    /// completes, and moves the journal on.
    fn work(
        &self,
        order: &[[usize; 2]],
        limit: usize,
        out: &Path,
        journal: &Journal,
        progress: &(dyn Fn(u64) + Sync),
    ) {
        let mut buffer = None;
        loop {
            let n = {
                let mut f = lock(&self.finished);
                if f.next >= limit || lock(&self.failure).is_some() {
                    return;
                }
                f.next += 1;
                f.next - 1
            };
            let result = self.column(order[n], buffer.take()).and_then(|(r, reuse)| {
                buffer = Some(reuse);
                let children = vec![(order[n], r.halved)];
                cascade(self.volume, &self.pyramid, children, (1, self.write))?;
                progress(r.traces * self.file.layout.trace_bytes as u64);
                self.finish(n, r.stats, r.quant_error, out, journal)
            });
            if let Err(e) = result {
                lock(&self.failure).get_or_insert(e);
                return;
            }
        }
    }

    /// Reads, writes and summarises one level-0 column; returns its voxel buffer for reuse.
    fn column(
        &self,
        column: [usize; 2],
        reuse: Option<Vec<f32>>,
    ) -> Result<(ColumnResult, Vec<f32>), IngestError> {
        let mut data = read_column(self.file, self.geometry, self.grid, column, reuse)?;
        // Each brick's statistics, histogram counts and half are taken while the store has it
        // in cache for encoding: one pass over the column instead of four.
        let b = self.grid.brick;
        let depth = self.grid.bricks()[2] * b;
        let mut stats = vec![BrickStats::EMPTY; self.grid.bricks()[2]];
        let mut valid = Vec::new();
        let extent = data.extent;
        // Only the halves inside the volume (an edge column's others are outside it).
        let (hx, hy) = (extent[0].div_ceil(2), extent[1].div_ceil(2));
        let mut halved = Array3::from_elem([hx, hy, depth / 2], f32::NAN);
        // For a quantised volume they are taken over the values as stored.
        let quant_error = self.accumulators.with(|acc| {
            self.volume
                .write_shard((0, column), &mut data.voxels, self.write, |z, brick| {
                    stats[z] = brick_stats_into((brick, b, z), extent, acc, &mut valid);
                    let half = halved.slice_mut(s![.., .., z * b / 2..(z + 1) * b / 2]);
                    halve_brick_known(brick, b, half, &valid);
                })
        })?;
        if data.traces > 0 {
            self.headers.store_chunk(
                &[column[0] as u64, column[1] as u64, 0],
                std::mem::take(&mut data.headers),
            )?;
        }
        let halved = halved.slice(s![.., .., ..extent[2].div_ceil(2)]).to_owned();
        let result = ColumnResult {
            stats,
            halved,
            traces: data.traces,
            quant_error,
        };
        Ok((result, data.voxels))
    }

    /// Records column `n` as finished, and saves the journal when the done prefix grows.
    fn finish(
        &self,
        n: usize,
        stats: Vec<BrickStats>,
        quant_error: QuantisationError,
        out: &Path,
        journal: &Journal,
    ) -> Result<(), IngestError> {
        let moved = {
            let mut f = lock(&self.finished);
            f.stats[n] = Some(stats);
            f.quant[n] = Some(quant_error);
            let before = f.done;
            while let Some(Some(e)) = f.quant.get(f.done).copied() {
                f.quant_error.merge(&e);
                f.done += 1;
            }
            (f.done > before).then(|| Journal {
                columns_done: f.done,
                quantisation: (self.encoding != Encoding::F32).then_some(f.quant_error),
                ..journal.clone()
            })
        };
        // Saved by the store's writer thread once the shards queued before it are written (so
        // that the journal never counts a column whose data is not in the files yet), outside
        // the lock that hands out columns, newest count only (jobs run one at a time, in order).
        if let Some(moved) = moved {
            let (out, saved) = (out.to_path_buf(), self.saved.clone());
            self.volume.after_writes(move || {
                if moved.columns_done > saved.load(Ordering::Relaxed) {
                    moved.save(&out).map_err(|e| e.to_string())?;
                    saved.store(moved.columns_done, Ordering::Relaxed);
                }
                Ok(())
            });
        }
        Ok(())
    }
}

/// Finite min and max of every sample (the quantisation range).
fn sample_range(file: &SegyFile) -> Result<(f64, f64), IngestError> {
    let parts = file.scan(
        0..file.traces(),
        || (f32::INFINITY, f32::NEG_INFINITY),
        |(lo, hi), _, _, s| {
            for &v in s {
                if v.is_finite() {
                    *lo = lo.min(v);
                    *hi = hi.max(v);
                }
            }
        },
        &|_| {},
    )?;
    let (lo, hi) = parts
        .into_iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        });
    if lo > hi {
        return Err(IngestError::Refused {
            path: file.path().to_path_buf(),
            problem: "no finite sample to set a quantisation range from".into(),
        });
    }
    Ok((lo as f64, hi as f64))
}

fn source_record(segy: &Path, file: &SegyFile, options: &IngestOptions) -> Value {
    json!({
        "path": segy.display().to_string(),
        "bytes": file.len(),
        "format": file.layout.format.code(),
        "byte_order": file.layout.endian.name(),
        "brick": options.brick,
        "quantize": options.quantize,
        "zstd_level": options.codec.zstd_level,
        "shuffle": options.codec.shuffle,
        "iline_byte": options.geometry.iline_byte,
        "xline_byte": options.geometry.xline_byte,
    })
}

fn create_store(
    out: &Path,
    file: &SegyFile,
    geometry: &Geometry,
    grid: BrickGrid,
    encoding: Encoding,
    options: &IngestOptions,
    source: &Value,
) -> Result<(Store, Volume, Journal), IngestError> {
    let mut attrs = Map::new();
    attrs.insert(
        "seisocc".into(),
        json!({"version": env!("CARGO_PKG_VERSION"), "source": source}),
    );
    attrs.insert(names::GEOMETRY.into(), geometry_json(geometry, file));
    attrs.insert("textual_header".into(), json!(file.text[0].lines()));
    // The source's own headers, for `seisocc export --format segy`.
    let text_encoding = match file.text[0].encoding {
        crate::segy::TextEncoding::Ebcdic => "ebcdic",
        crate::segy::TextEncoding::Ascii => "ascii",
    };
    attrs.insert(
        names::SEGY_HEADERS.into(),
        json!({
            "text_encoding": text_encoding,
            "binary_hex": crate::segy::hex(file.binary.raw()),
            "byte_order": file.layout.endian.name(),
            "format": file.layout.format.code(),
        }),
    );
    let store = Store::create(out, attrs)?;
    let mut produced = Map::new();
    produced.insert(
        "produced_by".into(),
        json!({"command": "ingest", "source": source}),
    );
    let volume = store.create_volume(&VolumeSpec {
        name: names::AMPLITUDE.into(),
        grid,
        encoding,
        codec: options.codec,
        attributes: produced,
    })?;
    write_trace_mask(&store, &grid, geometry.trace_mask().map(u8::from).collect())?;
    let journal = Journal {
        columns_done: 0,
        quantisation: None,
        source: source.clone(),
    };
    journal.save(out)?;
    Ok((store, volume, journal))
}

fn resume_store(out: &Path, source: &Value) -> Result<(Store, Volume, Journal), IngestError> {
    let store = Store::open_any(out)?;
    if store.state()? == "complete" {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: "the store is complete: nothing to resume".into(),
        });
    }
    let journal = Journal::load(out)?;
    if &journal.source != source {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: format!(
                "was started from {} with other options; resume with the same file and options",
                journal.source
            ),
        });
    }
    let volume = store.volume(names::AMPLITUDE)?;
    Ok((store, volume, journal))
}

/// The raw trace headers, one chunk per column (re-creating the metadata on resume keeps the
/// chunks already written).
fn create_headers(
    store: &Store,
    grid: &BrickGrid,
    file: &SegyFile,
) -> Result<bricks::PlainArray, IngestError> {
    let hb = file.layout.header_bytes;
    let attrs = json!({"note": "raw trace header bytes (standard and additional), zeros where a trace is missing", "byte_order": file.layout.endian.name()});
    let spec = PlainSpec {
        path: names::TRACE_HEADERS,
        shape: &[grid.shape[0], grid.shape[1], hb],
        chunks: &[grid.brick, grid.brick, hb],
        dims: &["inline", "crossline", "header_byte"],
        attrs: attrs.as_object().cloned().unwrap_or_default(),
    };
    Ok(store.create_plain::<u8>(&spec, 0)?)
}

/// Statistics and histogram of the columns already stored (resume).
fn rebuild(
    volume: &Volume,
    done: &[[usize; 2]],
    brick_stats: &mut [Option<Vec<BrickStats>>],
    accumulators: &Histograms,
) -> Result<(), IngestError> {
    let grid = volume.levels()[0];
    let rebuilt: Vec<Vec<BrickStats>> = done
        .par_iter()
        .map(|&c| {
            let e = grid.extent([c[0], c[1], 0]);
            let voxels = volume.read_region(
                0,
                [e[0].0, e[1].0, 0],
                [e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]],
            )?;
            accumulators.add(voxels.view());
            Ok(column_stats(&grid, voxels.view()))
        })
        .collect::<Result<_, BrickError>>()?;
    for (n, s) in rebuilt.into_iter().enumerate() {
        brick_stats[n] = Some(s);
    }
    Ok(())
}

/// Pending coarse columns of a partly done ingest, from the stored complete children.
fn rebuild_pyramid(
    volume: &Volume,
    order: &[[usize; 2]],
    done: usize,
    pyramid: &mut Pyramid,
) -> Result<(), IngestError> {
    let levels = volume.levels();
    let progress = Progress::new(levels.len(), order, done);
    for k in 1..levels.len() {
        for parent in progress.partial(k) {
            for child in pyramid.children(k, parent) {
                if progress.is_complete(k - 1, child) {
                    let g = levels[k - 1];
                    let e = g.extent([child[0], child[1], 0]);
                    let data = volume.read_region(
                        k - 1,
                        [e[0].0, e[1].0, 0],
                        [e[0].1 - e[0].0, e[1].1 - e[1].0, g.shape[2]],
                    )?;
                    let completed = pyramid.feed(k, child, halve(data.view()));
                    debug_assert!(
                        completed.is_none(),
                        "a partial parent cannot complete from stored children"
                    );
                }
            }
        }
    }
    Ok(())
}

/// Geometry under the same keys as `info` on a SEG-Y file.
pub fn geometry_json(g: &Geometry, file: &SegyFile) -> Value {
    json!({
        "kind": g.kind,
        "sorting": g.sorting,
        "inlines": g.inlines,
        "crosslines": g.crosslines,
        "samples": g.samples,
        "traces": g.traces,
        "missing_traces": g.missing,
        "offsets": g.offsets,
        "selected_offset": g.selected_offset,
        "affine": g.affine,
        "corners": g.corners().map(|cs| cs.iter().map(|&(il, xl, x, y)| json!({"inline": il, "crossline": xl, "x": x, "y": y})).collect::<Vec<_>>()),
        "header_bytes": file.layout.header_bytes,
    })
}
