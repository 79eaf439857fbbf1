//! `seisocc ingest`: a SEG-Y survey into a brick store, in one pass and bounded memory.
//!
//! Columns of bricks (brick × brick traces, all samples) are read from the file (a run of
//! consecutive traces at a time, by positioned reads) in Morton order by workers that never wait
//! for one another; each column is written to `amplitude/0`, its brick statistics, histogram
//! counts and half taken brick by brick as it is encoded, and its half fed to the LOD pyramid,
//! whose coarse columns are encoded by the worker that completes them; the store's writer thread
//! writes both. A journal records how many columns are done without a gap; the completion
//! marker is written last, after every file is synced. `--resume` reopens an unfinished store,
//! rebuilds statistics, histogram and pending coarse columns from what is stored, and continues,
//! giving the values of an uninterrupted run.
//!
//! Quantised stores (i16, i8) span the survey's range, found by a first pass over the samples;
//! every value stored, at every level, is what reads back (`Encoding::round_trip`), so that the
//! pyramid and the statistics describe the store exactly.

pub mod columns;
pub mod journal;
pub mod options;
pub mod raw;
pub mod remote_survey;
pub mod setup;
pub mod tasks;
pub mod workers;

use std::path::Path;
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex};

use bricks::{BrickStats, Encoding, ShardWrite};

use crate::store::levels::{stats_grid, write_statistics, Histograms, Pyramid};
use crate::store::resume::{rebuild_columns, rebuild_pyramid};
use columns::columns_in_order;
use journal::Journal;
use setup::{create_headers, encoding_for, open_or_create, open_survey, source_record};
use workers::{lock, Finished, Shared};

pub use options::{IngestError, IngestOptions, IngestSummary, Quantize};

/// Ingests `segy` into a new store at `out` (or resumes it). `progress` receives bytes of SEG-Y
/// trace data done.
pub fn ingest(
    segy: &Path,
    out: &Path,
    options: &IngestOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<IngestSummary, IngestError> {
    let (file, geometry, grid) = open_survey(segy, out, options)?;
    let order = columns_in_order(&grid);
    let source = source_record(segy, &file, options);

    // The lock is held until the store is complete.
    let (store, volume, journal, _lock) =
        open_or_create(out, &file, &geometry, grid, options, &source, || {
            encoding_for(&file, options.quantize)
        })?;
    let levels = volume.levels().to_vec();
    let encoding = volume.encoding();

    // State rebuilt from the store (empty for a fresh ingest).
    let done = journal.columns_done.min(order.len());
    let mut brick_stats: Vec<Option<Vec<BrickStats>>> = vec![None; order.len()];
    let accumulators = Histograms::new();
    let mut pyramid = Pyramid::new(levels.clone());
    if done > 0 {
        let rebuilt = rebuild_columns(&volume, 0, &order[..done], &accumulators)?;
        for (n, s) in rebuilt.into_iter().enumerate() {
            brick_stats[n] = Some(s);
        }
        rebuild_pyramid(&volume, 0, &order, done, &mut pyramid)?;
    }
    let quant_error = journal.quantisation.unwrap_or_default();

    let headers = create_headers(&store, &grid, &file)?;
    let column_bytes = (grid.brick * grid.brick * grid.shape[2] * 4) as u64;
    let (budget_workers, write_behind) = worker_budget(options.memory, column_bytes);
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
            s.spawn(|_| shared.work(&order, limit, out, Some(&journal), progress));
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
    // The journal goes first: a complete store holds none, and a kill between the two leaves
    // an unfinished store without one, which a resume starts again (the same bytes).
    let journal = Journal::path(out);
    std::fs::remove_file(&journal).map_err(|e| {
        bricks::BrickError::from(bricks::FileError::at(&journal, "cannot remove")(e))
    })?;
    store.mark_complete()?;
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
        resumed_at_column: (options.resume && done > 0).then_some(done),
        columns: order.len(),
        workers,
        write_behind,
    })
}

/// How many workers `memory` allows for columns of `column_bytes`, and whether their shards
/// are written behind them by the store's writer thread.
///
/// A column in flight holds about six column-sized buffers at its peak (its voxels, the encoded
/// shard and the one before it, queued for the store's writer thread with the coarse shards
/// it completes, its half and its share of the coarse columns waiting in the pyramid; its
/// traces are read into a small buffer, nothing of the file stays mapped): the number of
/// workers, each holding one column at a time, is what the budget allows, at most one per
/// thread.
///
/// Shards a worker writes itself, with no queue behind it, leave about four per column. When
/// the budget allows more workers that way than with the queue, they write their own shards:
/// a tight budget buys a second core's work with the disk's time on the worker's.
pub(crate) fn worker_budget(memory: u64, column_bytes: u64) -> (usize, bool) {
    let threads = rayon::current_num_threads();
    let workers_for = |per_column: u64| {
        ((memory / (per_column * column_bytes).max(1)) as usize).clamp(1, threads)
    };
    let (behind, direct) = (workers_for(6), workers_for(4));
    (behind.max(direct), behind >= direct)
}
