//! The ingest's workers: each takes the next column in Morton order, reads its traces, writes
//! it brick by brick (statistics, histogram and half taken as each brick is encoded), feeds its
//! half to the pyramid and writes the coarse columns it completes; the journal moves on over
//! the prefix of columns done without a gap. Workers never wait for one another.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use ndarray::{s, Array3};

use bricks::{
    halve_brick_known, BrickGrid, BrickStats, Encoding, QuantisationError, ShardWrite, Volume,
};

use super::columns::read_column;
use super::journal::Journal;
use super::options::IngestError;
use crate::segy::{Geometry, SegyFile};
use crate::store::levels::{brick_stats_into, cascade, Histograms, Pyramid};

pub(super) struct ColumnResult {
    pub(super) stats: Vec<BrickStats>,
    pub(super) halved: Array3<f32>,
    pub(super) traces: u64,
    pub(super) quant_error: QuantisationError,
}

/// What the workers share.
pub(super) struct Shared<'a> {
    pub(super) file: &'a SegyFile,
    pub(super) geometry: &'a Geometry,
    pub(super) grid: &'a BrickGrid,
    pub(super) volume: &'a Volume,
    pub(super) headers: &'a bricks::PlainArray,
    pub(super) encoding: Encoding,
    /// How every level's shards are written: by the store's writer thread, or by the worker
    /// itself under a tight budget ([`Volume::write_shard`]).
    pub(super) write: ShardWrite,
    pub(super) accumulators: &'a Histograms,
    pub(super) pyramid: Mutex<Pyramid>,
    /// The first error; workers stop taking columns once it is set.
    pub(super) failure: Mutex<Option<IngestError>>,
    pub(super) finished: Mutex<Finished>,
    /// The count the journal on disk holds.
    pub(super) saved: Arc<AtomicUsize>,
}

/// Which columns are taken and done.
pub(super) struct Finished {
    /// The next column to take.
    pub(super) next: usize,
    /// Columns done without a gap from the first.
    pub(super) done: usize,
    /// Each finished column's quantisation error (None: not finished).
    pub(super) quant: Vec<Option<QuantisationError>>,
    pub(super) stats: Vec<Option<Vec<BrickStats>>>,
    /// Merged over the first `done` columns, in order (so a resumed ingest reports what an
    /// uninterrupted one does).
    pub(super) quant_error: QuantisationError,
}

pub(super) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared<'_> {
    /// A worker: takes columns in order until `limit`, each written with the coarse columns it
    /// completes, and moves the journal on.
    pub(super) fn work(
        &self,
        order: &[[usize; 2]],
        limit: usize,
        out: &Path,
        journal: Option<&Journal>,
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

    /// Records column `n` as finished, and saves the journal (where there is one: a task of a
    /// plan has none) when the done prefix grows.
    fn finish(
        &self,
        n: usize,
        stats: Vec<BrickStats>,
        quant_error: QuantisationError,
        out: &Path,
        journal: Option<&Journal>,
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
            let journal = journal.filter(|_| f.done > before);
            journal.map(|journal| Journal {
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
