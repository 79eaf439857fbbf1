//! A derived volume (occlusion, an attribute) written column by column under its staging name
//! ([`names::staging`]) and put in its name's place only once complete, so that an interrupted
//! writer never leaves a half-written volume under the name readers open. Columns of the base
//! level arrive in batches; after each batch the coarse columns it completes are written and a
//! progress file in the staging volume (`seisocc_progress.json`: how many columns of the order
//! are done without a gap) is replaced whole. A writer that was killed can be resumed: the
//! staging volume is kept when it was started with the same attributes, the done columns'
//! statistics, histogram and pending coarse columns are rebuilt from what is stored
//! ([`super::resume`]), and only the remaining columns are computed, giving the bytes of an
//! uninterrupted run.

use std::collections::HashSet;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Mutex;

use ndarray::{Array3, ArrayView3};
use serde_json::{json, Map, Value};

use bricks::durable::{write_whole, Durability};
use bricks::{BrickError, BrickStats, FileError, ShardWrite, Store, Volume, VolumeSpec};

use super::levels::{cascade, column_stats, write_statistics, Histograms, Pyramid};
use super::names;
use super::resume::{rebuild_columns, rebuild_pyramid};
use crate::util::stats::StatsAccumulator;

/// The progress file's name, inside the staging volume's folder.
const PROGRESS: &str = "seisocc_progress.json";

/// The progress file: columns done without a gap, out of how many.
#[derive(serde::Serialize, serde::Deserialize)]
struct Progress {
    columns_done: usize,
    columns: usize,
}

/// Columns and each one's brick statistics down the samples.
pub type ColumnStats = Vec<([usize; 2], Vec<BrickStats>)>;

/// One column computed and written: its brick statistics and its half for the next level.
pub struct Written {
    column: [usize; 2],
    stats: Vec<BrickStats>,
    halved: Array3<f32>,
}

/// A volume being written under its staging name.
pub struct Staged<'a> {
    store: &'a Store,
    name: String,
    staging: String,
    out: Volume,
    base: usize,
    order: Vec<[usize; 2]>,
    /// Columns of `order` done without a gap.
    done: usize,
    /// Columns done beyond the gap.
    ahead: HashSet<[usize; 2]>,
    resumed_at: Option<usize>,
    histograms: Histograms,
    pyramid: Mutex<Pyramid>,
    stats: Array3<BrickStats>,
    /// A task of a plan (`super::tasks`): it writes no progress file (its record says it is
    /// done), and its pyramid stops at its block's top level.
    task: bool,
}

impl<'a> Staged<'a> {
    /// Starts volume `spec.name` (its writer's lock held by the caller) under its staging name,
    /// to be written at level `base`, the columns `order` in that order. With `resume`, a
    /// staging volume a killed writer left is continued when its attributes are
    /// `spec.attributes` (else refused: the caller asked for something else); without it, or
    /// when there is nothing to continue, any staging volume is deleted and a new one created.
    pub fn begin(
        store: &'a Store,
        spec: &VolumeSpec,
        base: usize,
        order: Vec<[usize; 2]>,
        resume: bool,
    ) -> Result<Staged<'a>, BrickError> {
        let name = spec.name.clone();
        let staging = names::staging(&name);
        let mut attrs = spec.attributes.clone();
        attrs.insert(names::STATE.into(), json!(names::COMPUTING));
        let kept = match resume && store.exists(&staging) {
            true => resumable(store, &staging, spec, order.len())?,
            false => None,
        };
        if kept.is_some() {
            // The killed writer's half-written files (never renamed into place).
            bricks::durable::remove_stale_partials(&store.path().join(&staging), None)?;
        }
        let (out, done) = match kept {
            Some(kept) => kept,
            None => {
                if store.path().join(&staging).exists() {
                    // A writer that was killed left it, perhaps half-created (the lock is ours
                    // now): it is nobody's.
                    store.remove_volume(&staging)?;
                }
                let spec = VolumeSpec {
                    name: staging.clone(),
                    attributes: attrs,
                    ..spec.clone()
                };
                (store.create_volume(&spec)?, 0)
            }
        };
        let levels = out.levels().to_vec();
        let histograms = Histograms::new();
        let mut pyramid = Pyramid::for_columns(levels.clone(), base, &order);
        let mut stats = Array3::from_elem(levels[base].bricks(), BrickStats::EMPTY);
        if done > 0 {
            let rebuilt = rebuild_columns(&out, base, &order[..done], &histograms)?;
            for (c, s) in order.iter().zip(rebuilt) {
                place(&mut stats, *c, s);
            }
            rebuild_pyramid(&out, base, &order, done, &mut pyramid)?;
        }
        Ok(Staged {
            store,
            name,
            staging,
            out,
            base,
            order,
            done,
            ahead: HashSet::new(),
            resumed_at: (resume && done > 0).then_some(done),
            histograms,
            pyramid: Mutex::new(pyramid),
            stats,
            task: false,
        })
    }

    /// Volume `name`'s staging volume, made by a plan, for a task that writes `columns` of
    /// level `base` and the coarse columns inside its block up to level `top`.
    pub fn for_task(
        store: &'a Store,
        name: &str,
        base: usize,
        columns: Vec<[usize; 2]>,
        top: usize,
    ) -> Result<Staged<'a>, BrickError> {
        let staging = names::staging(name);
        let out = planned(store, &staging)?;
        let levels = out.levels().to_vec();
        let pyramid = Pyramid::for_columns(levels.clone(), base, &columns).up_to(top);
        Ok(Staged {
            store,
            name: name.into(),
            staging,
            stats: Array3::from_elem(levels[base].bricks(), BrickStats::EMPTY),
            out,
            base,
            order: columns,
            done: 0,
            ahead: HashSet::new(),
            resumed_at: None,
            histograms: Histograms::new(),
            pyramid: Mutex::new(pyramid),
            task: true,
        })
    }

    /// Syncs a task's columns (up to level `top`) to disk and returns each one's brick
    /// statistics, in the task's order, with the histogram accumulator over them.
    pub fn task_output(self, top: usize) -> Result<(ColumnStats, StatsAccumulator), BrickError> {
        let written = super::tasks::task_columns_at_levels(&self.order, self.base, top);
        self.out.sync_columns(&written)?;
        let depth = self.stats.shape()[2];
        let columns = self
            .order
            .iter()
            .map(|c| {
                let s = (0..depth).map(|z| self.stats[[c[0], c[1], z]]).collect();
                (*c, s)
            })
            .collect();
        Ok((columns, self.histograms.total()))
    }

    /// Volume `name`'s staging volume, made by a plan, every task done: their columns'
    /// statistics and histogram accumulator merged, for [`Staged::finish`].
    pub fn merged(
        store: &'a Store,
        name: &str,
        base: usize,
        columns: ColumnStats,
        total: &StatsAccumulator,
    ) -> Result<Staged<'a>, BrickError> {
        let staging = names::staging(name);
        let out = planned(store, &staging)?;
        let levels = out.levels().to_vec();
        let mut stats = Array3::from_elem(levels[base].bricks(), BrickStats::EMPTY);
        let order = columns.iter().map(|(c, _)| *c).collect();
        for (c, s) in columns {
            place(&mut stats, c, s);
        }
        let histograms = Histograms::new();
        histograms.with(|a| a.merge(total));
        Ok(Staged {
            store,
            name: name.into(),
            staging,
            out,
            base,
            order,
            done: 0,
            ahead: HashSet::new(),
            resumed_at: None,
            histograms,
            pyramid: Mutex::new(Pyramid::new(levels)),
            stats,
            task: true,
        })
    }

    /// Finalizes `plan`, every task of which wrote columns of level `base` of volume `name`'s
    /// staging volume: merges the records, builds the levels above the tasks' top level,
    /// writes statistics and histogram with `attrs`, puts the volume in its name's place and
    /// removes the plan. Returns (bricks stored, bricks empty) and the tasks' top level.
    pub fn finalize_plan(
        store: &'a Store,
        plan: &super::tasks::Plan,
        (name, base): (&str, usize),
        attrs: Map<String, Value>,
    ) -> Result<((u64, u64), usize), BrickError> {
        use super::tasks::{build_above, merge_records, TASKS_DIR};
        let path = store.path();
        plan.require_done(path)?;
        let records = plan.records(path)?;
        let staging = names::staging(name);
        let out = planned(store, &staging)?;
        let levels = out.levels().len();
        let merged = merge_records(path, plan, out.levels()[base].bricks()[2], &records)?;
        drop(records);
        bricks::durable::remove_stale_partials(&path.join(&staging), None)?;
        let staged = Staged::merged(store, name, base, merged.columns, &merged.total)?;
        let top = (base + plan.task_top_level()).min(levels - 1);
        build_above(staged.volume(), top)?;
        let counts = staged.finish(attrs)?;
        // A finished plan is only clutter.
        let _ = std::fs::remove_dir_all(path.join(TASKS_DIR));
        Ok((counts, top))
    }

    /// The staging volume.
    pub fn volume(&self) -> &Volume {
        &self.out
    }

    /// The volume's levels.
    pub fn levels(&self) -> usize {
        self.out.levels().len()
    }

    /// The columns done (kept from a killed writer), in order.
    pub fn order_done(&self) -> &[[usize; 2]] {
        &self.order[..self.done]
    }

    /// The columns still to compute, in order.
    pub fn remaining(&self) -> &[[usize; 2]] {
        &self.order[self.done..]
    }

    /// When a killed writer's volume was continued: how many columns it had done.
    pub fn resumed_at(&self) -> Option<usize> {
        self.resumed_at
    }

    /// Writes column `c` of the base level (`data`: its extent, every sample) and takes its
    /// statistics, histogram counts and half. Columns of a batch may be written in parallel.
    pub fn write(&self, c: [usize; 2], data: ArrayView3<f32>) -> Result<Written, BrickError> {
        self.out.write_column(self.base, c, data)?;
        self.histograms.add(data);
        Ok(Written {
            column: c,
            stats: column_stats(&self.out.levels()[self.base], data),
            halved: bricks::halve(data),
        })
    }

    /// Records a batch of written columns: writes the coarse columns they complete, then the
    /// progress file.
    pub fn batch_done(&mut self, batch: Vec<Written>) -> Result<(), BrickError> {
        let mut children = Vec::with_capacity(batch.len());
        for w in batch {
            place(&mut self.stats, w.column, w.stats);
            self.ahead.insert(w.column);
            children.push((w.column, w.halved));
        }
        cascade(
            &self.out,
            &self.pyramid,
            children,
            (self.base + 1, ShardWrite::Buffered),
        )?;
        let before = self.done;
        while self.done < self.order.len() && self.ahead.remove(&self.order[self.done]) {
            self.done += 1;
        }
        if self.done > before && !self.task {
            let text = serde_json::to_string(&Progress {
                columns_done: self.done,
                columns: self.order.len(),
            })
            .expect("serialisable");
            write_whole(&self.progress_path(), Durability::Unsynced, |f| {
                f.write_all(text.as_bytes())
            })?;
        }
        Ok(())
    }

    /// Writes the statistics and histogram, then `attrs` with the state `complete` once every
    /// file is synced, and puts the volume in its name's place; returns (bricks stored, bricks
    /// empty). On an error the staging volume is deleted.
    pub fn finish(self, attrs: Map<String, Value>) -> Result<(u64, u64), BrickError> {
        let (store, staging) = (self.store, self.staging.clone());
        let finished = self.complete(attrs);
        if finished.is_err() {
            // Best effort: the error is what the caller needs to hear.
            let _ = store.remove_volume(&staging);
        }
        finished
    }

    fn complete(self, mut attrs: Map<String, Value>) -> Result<(u64, u64), BrickError> {
        let progress = self.progress_path();
        let total = self.histograms.total();
        let counts = write_statistics(self.store, &self.out, self.base, self.stats, &total)?;
        // A complete volume has no progress to resume.
        std::fs::remove_file(&progress)
            .or_else(|e| match e.kind() {
                std::io::ErrorKind::NotFound => Ok(()),
                _ => Err(e),
            })
            .map_err(FileError::at(&progress, "cannot remove"))?;
        // The volume's files reach the disk before its state says complete.
        self.store.sync_volume(&self.staging)?;
        attrs.insert(names::STATE.into(), json!(names::COMPLETE));
        self.store.set_volume_attributes(&self.staging, attrs)?;
        self.store.sync_volume(&self.staging)?;
        self.store.replace_volume(&self.staging, &self.name)?;
        Ok(counts)
    }

    /// Deletes the staging volume (a failed or cancelled writer: the store stays as it was).
    pub fn abandon(self) -> Result<(), BrickError> {
        self.store.remove_volume(&self.staging)
    }

    fn progress_path(&self) -> PathBuf {
        self.store.path().join(&self.staging).join(PROGRESS)
    }
}

/// The staging volume `staging` and its columns done, when a killed writer left it with a
/// progress file (and `spec`'s attributes, grid and codec, else refused); `None` when there is
/// nothing to continue.
fn resumable(
    store: &Store,
    staging: &str,
    spec: &VolumeSpec,
    columns: usize,
) -> Result<Option<(Volume, usize)>, BrickError> {
    // A complete one is a finished volume that was not renamed, or the older volume swapped
    // out (`replace_volume`); one without a progress file was killed before its first batch:
    // neither has columns to keep.
    let path = store.path().join(staging).join(PROGRESS);
    let text = match bricks::durable::read_small_text(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(FileError::at(&path, "cannot read")(e).into()),
    };
    let out = store.volume(staging)?;
    if out.attributes().get(names::STATE) == Some(&json!(names::COMPLETE)) {
        return Ok(None);
    }
    let refuse = |what: &str| {
        BrickError::Request(format!(
            "{}: the unfinished volume '{}' was started with {what}: give the same parameters \
             to --resume it, or leave out --resume to start over",
            store.path().display(),
            spec.name
        ))
    };
    let same = spec
        .attributes
        .iter()
        .filter(|(k, _)| *k != names::STATE)
        .all(|(k, v)| out.attributes().get(k) == Some(v));
    if !same {
        return Err(refuse("other parameters"));
    }
    if out.levels()[0] != spec.grid || out.codec() != spec.codec {
        return Err(refuse("another grid or codec"));
    }
    let progress: Progress = serde_json::from_str(&text).map_err(|e| BrickError::Format {
        path: path.clone(),
        problem: format!("unreadable progress file: {e}"),
    })?;
    if progress.columns != columns || progress.columns_done > columns {
        return Err(refuse("another region or level"));
    }
    Ok(Some((out, progress.columns_done)))
}

/// The staging volume `staging` a plan made, still being computed.
fn planned(store: &Store, staging: &str) -> Result<Volume, BrickError> {
    let missing = || {
        BrickError::Request(format!(
            "{}: there is no volume '{staging}' being computed by a plan (was it finalized?)",
            store.path().display()
        ))
    };
    if !store.exists(staging) {
        return Err(missing());
    }
    let out = store.volume(staging)?;
    if out.attributes().get(names::STATE) != Some(&json!(names::COMPUTING)) {
        return Err(missing());
    }
    Ok(out)
}

/// A column's brick statistics into the level's grid of them.
fn place(stats: &mut Array3<BrickStats>, c: [usize; 2], column: Vec<BrickStats>) {
    for (kz, s) in column.into_iter().enumerate() {
        stats[[c[0], c[1], kz]] = s;
    }
}
