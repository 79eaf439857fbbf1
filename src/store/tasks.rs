//! A store's task plan and its tasks' records: a stage cut into independent tasks that any
//! engine runs (array jobs, Dask, a loop), each writing whole shards of its own, then merged
//! exactly by a finalize step.
//!
//! The plan (`seisocc_tasks/plan.json`) names the stage, the volume the tasks write, the
//! stage's parameters and the block size G: task i is the i-th block, in Morton order, of
//! G × G level-0 columns of bricks (G a power of two, so that a block holds whole columns of
//! every level up to log2 G, which the task builds too; finalize builds the levels above).
//! Its `id` is a hash of all of that, which every record carries: a record of another plan is
//! refused.
//!
//! A task's record (`seisocc_tasks/task-NNNNNN.json.zst`) is written last, after the task's
//! files are synced: per column its brick statistics, and the histogram accumulator, each
//! float as its bits and the sums exact, so that finalize's merge is the same in any order
//! and equals what one process would have accumulated. A task with a record is done; one
//! without is rerun whole (it writes the same bytes).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ndarray::Array3;
use rayon::prelude::*;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use bricks::durable::{write_whole, Durability};
use bricks::{
    BrickError, BrickGrid, BrickStats, FileError, QuantisationError, ShardWrite, Store, Volume,
    WriteLock,
};

use super::levels::{cascade, columns_in_order, morton, Pyramid};
use crate::util::stats::{AccumulatorRecord, StatsAccumulator};

/// The folder of the plan and the records, inside the store.
pub const TASKS_DIR: &str = "seisocc_tasks";

/// The plan's key in the store (a `/`-separated path under its folder).
pub fn plan_key() -> String {
    format!("{TASKS_DIR}/plan.json")
}

/// Task `i`'s record's key in the store.
pub fn record_key(i: usize) -> String {
    format!("{TASKS_DIR}/task-{i:06}.json.zst")
}

/// The most tasks a plan may have (the records' names have six digits).
pub const MAX_TASKS: usize = 1_000_000;

/// A stage cut into tasks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The stage: `ingest`, `occlusion` or `attribute`.
    pub stage: String,
    /// The volume the tasks write.
    pub volume: String,
    /// The stage's parameters, as its single-process run records them.
    pub parameters: Value,
    /// Level-0 columns of bricks along the inlines and crosslines.
    pub columns: [usize; 2],
    /// G: each task's block is G × G columns.
    pub task_columns: usize,
    pub tasks: usize,
    /// The hash of everything above, in hex.
    pub id: String,
}

impl Plan {
    /// The plan of `stage` writing `volume` over `grid` in blocks of `task_columns` (a power of
    /// two) columns a side.
    pub fn new(
        stage: &str,
        volume: &str,
        parameters: Value,
        grid: &BrickGrid,
        task_columns: usize,
    ) -> Result<Plan, BrickError> {
        if !task_columns.is_power_of_two() || task_columns > 1 << 16 {
            return Err(BrickError::Request(format!(
                "--task-columns {task_columns} is not a power of two up to 65536"
            )));
        }
        let [ni, nj, _] = grid.bricks();
        let columns = [ni, nj];
        let tasks = ni.div_ceil(task_columns) * nj.div_ceil(task_columns);
        if tasks > MAX_TASKS {
            return Err(BrickError::Request(format!(
                "{tasks} tasks of {task_columns}² columns: at most {MAX_TASKS}; give a larger --task-columns"
            )));
        }
        let mut plan = Plan {
            stage: stage.into(),
            volume: volume.into(),
            parameters,
            columns,
            task_columns,
            tasks,
            id: String::new(),
        };
        plan.id = plan.hash();
        Ok(plan)
    }

    /// The block size G for about `tasks` tasks: the smallest power of two with at most that
    /// many blocks.
    pub fn columns_for_tasks(grid: &BrickGrid, tasks: usize) -> usize {
        let [ni, nj, _] = grid.bricks();
        let mut g = 1usize;
        while ni.div_ceil(g) * nj.div_ceil(g) > tasks.max(1) {
            g *= 2;
        }
        g
    }

    /// FNV-1a (64 bits) of the plan's JSON without its id (serde_json's maps are sorted, so
    /// the text is canonical).
    fn hash(&self) -> String {
        let text = serde_json::to_string(&Plan {
            id: String::new(),
            ..self.clone()
        })
        .expect("serialisable");
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    /// The last level a task builds: log2 G (finalize builds those above).
    pub fn task_top_level(&self) -> usize {
        self.task_columns.trailing_zeros() as usize
    }

    /// Every task's block (block coordinates), task i's at i: the blocks in Morton order.
    pub fn blocks(&self) -> Vec<[usize; 2]> {
        let g = self.task_columns;
        let (bi, bj) = (self.columns[0].div_ceil(g), self.columns[1].div_ceil(g));
        let mut blocks: Vec<[usize; 2]> =
            (0..bi).flat_map(|i| (0..bj).map(move |j| [i, j])).collect();
        blocks.sort_by_key(|b| morton(b[0], b[1]));
        blocks
    }

    /// Task `i`'s level-0 columns, in Morton order; an error for an index outside the plan.
    pub fn task_columns_of(&self, i: usize) -> Result<Vec<[usize; 2]>, BrickError> {
        let block = *self.blocks().get(i).ok_or_else(|| {
            BrickError::Request(format!(
                "task {i} is outside the plan: its tasks are 0 to {}",
                self.tasks.saturating_sub(1)
            ))
        })?;
        Ok(self.block_columns(block))
    }

    /// The level-0 columns of `block` (one of [`Plan::blocks`]), in Morton order.
    pub fn block_columns(&self, block: [usize; 2]) -> Vec<[usize; 2]> {
        let g = self.task_columns;
        let (i0, j0) = (block[0] * g, block[1] * g);
        let mut cols: Vec<[usize; 2]> = (i0..(i0 + g).min(self.columns[0]))
            .flat_map(|i| (j0..(j0 + g).min(self.columns[1])).map(move |j| [i, j]))
            .collect();
        cols.sort_by_key(|c| morton(c[0], c[1]));
        cols
    }

    pub fn path(store: &Path) -> PathBuf {
        store.join(plan_key())
    }

    pub fn record_path(store: &Path, i: usize) -> PathBuf {
        store.join(record_key(i))
    }

    /// The lock a task's runner holds (one runner per task; a killed runner's is taken
    /// over): `None` while another runner that still runs holds it.
    pub fn claim(store: &Store, i: usize) -> Result<Option<WriteLock>, BrickError> {
        match store.lock_volume(&format!("{TASKS_DIR}-{i:06}"), true) {
            Ok(lock) => Ok(Some(lock)),
            Err(BrickError::Locked { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Task `task` claimed (refused while another runner holds it), or with `None` the first
    /// task without a record that no other runner holds (`None` back when there is none).
    pub fn claim_task(
        &self,
        store: &Store,
        task: Option<usize>,
    ) -> Result<Option<(usize, WriteLock)>, BrickError> {
        let Some(i) = task else {
            return self.claim_next(store);
        };
        self.task_columns_of(i)?;
        match Plan::claim(store, i)? {
            Some(lock) => Ok(Some((i, lock))),
            None => Err(BrickError::Locked {
                path: store.path().to_path_buf(),
                problem: format!("task {i} is being run by another runner"),
            }),
        }
    }

    /// The first task without a record that no other runner holds, claimed.
    pub fn claim_next(&self, store: &Store) -> Result<Option<(usize, WriteLock)>, BrickError> {
        for i in 0..self.tasks {
            if self.is_done(store.path(), i) {
                continue;
            }
            // Claimed, and not finished by its runner between the look and the lock.
            if let Some(lock) = Plan::claim(store, i)? {
                if !self.is_done(store.path(), i) {
                    return Ok(Some((i, lock)));
                }
            }
        }
        Ok(None)
    }

    /// Writes the plan into the store (synced: tasks on other machines read it).
    pub fn save(&self, store: &Path) -> Result<(), BrickError> {
        let dir = store.join(TASKS_DIR);
        std::fs::create_dir_all(&dir).map_err(FileError::at(&dir, "cannot create"))?;
        let text = serde_json::to_string_pretty(self).expect("serialisable");
        write_whole(&Plan::path(store), Durability::Synced, |f| {
            f.write_all(text.as_bytes())
        })?;
        Ok(())
    }

    /// The store's plan; an error naming the store when it has none.
    pub fn load(store: &Path) -> Result<Plan, BrickError> {
        let path = Plan::path(store);
        let text = bricks::durable::read_small_text(&path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => BrickError::Request(format!(
                "{}: the store has no task plan (make one with `seisocc plan`)",
                store.display()
            )),
            _ => FileError::at(&path, "cannot read the task plan")(e).into(),
        })?;
        let plan: Plan = serde_json::from_str(&text).map_err(|e| BrickError::Format {
            path: path.clone(),
            problem: format!("unreadable task plan: {e}"),
        })?;
        if plan.id != plan.hash() {
            return Err(BrickError::Format {
                path,
                problem: "the task plan was changed after it was made (its id does not match)"
                    .into(),
            });
        }
        Ok(plan)
    }

    /// Refuses (naming how many and the first) while tasks have no record: what finalize
    /// checks first.
    pub fn require_done(&self, store: &Path) -> Result<(), BrickError> {
        let missing = self.missing(store);
        match missing.first() {
            None => Ok(()),
            Some(first) => Err(BrickError::Request(format!(
                "{}: {} of {} tasks have no record yet (the first: task {first}): run them, e.g. `seisocc task run {} --next`",
                store.display(),
                missing.len(),
                self.tasks,
                store.display()
            ))),
        }
    }

    /// Every task's record, checked against the plan.
    pub fn records(&self, store: &Path) -> Result<Vec<TaskRecord>, BrickError> {
        (0..self.tasks)
            .into_par_iter()
            .map(|i| TaskRecord::load(store, self, i))
            .collect()
    }

    /// The tasks without a record, in order.
    pub fn missing(&self, store: &Path) -> Vec<usize> {
        (0..self.tasks)
            .filter(|&i| !self.is_done(store, i))
            .collect()
    }

    /// Whether task `i` has a record.
    pub fn is_done(&self, store: &Path, i: usize) -> bool {
        Plan::record_path(store, i).exists()
    }
}

/// One column's brick statistics, each brick as [min, max, valid, sum] bits and, where known,
/// its faces' 14 bounds' bits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColumnRecord {
    pub column: [usize; 2],
    pub bricks: Vec<Vec<u64>>,
    /// Stage-specific per-column data (ingest: its quantisation error).
    #[serde(default)]
    pub extra: Value,
}

impl ColumnRecord {
    pub fn new(column: [usize; 2], stats: &[BrickStats], extra: Value) -> ColumnRecord {
        let bricks = stats
            .iter()
            .map(|s| {
                let mut v = vec![
                    s.min.to_bits() as u64,
                    s.max.to_bits() as u64,
                    s.valid,
                    s.sum.to_bits(),
                ];
                if let Some(f) = s.faces {
                    v.extend(f.iter().flatten().map(|x| x.to_bits() as u64));
                }
                v
            })
            .collect();
        ColumnRecord {
            column,
            bricks,
            extra,
        }
    }

    /// The column's brick statistics; `None` for a malformed entry.
    pub fn stats(&self) -> Option<Vec<BrickStats>> {
        self.bricks
            .iter()
            .map(|v| {
                let f32_at = |i: usize| Some(f32::from_bits(u32::try_from(*v.get(i)?).ok()?));
                let faces = match v.len() {
                    4 => None,
                    18 => {
                        let mut f = [[0f32; 2]; 7];
                        for (n, x) in f.iter_mut().flatten().enumerate() {
                            *x = f32_at(4 + n)?;
                        }
                        Some(f)
                    }
                    _ => return None,
                };
                Some(BrickStats {
                    min: f32_at(0)?,
                    max: f32_at(1)?,
                    valid: v[2],
                    sum: f64::from_bits(v[3]),
                    faces,
                })
            })
            .collect()
    }
}

/// What a finished task leaves for finalize.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskRecord {
    /// The plan's id.
    pub plan: String,
    pub task: usize,
    /// Its level-0 columns, in Morton order.
    pub columns: Vec<ColumnRecord>,
    /// The histogram accumulator over its voxels.
    pub histogram: AccumulatorRecord,
}

impl TaskRecord {
    pub fn new(
        plan: &Plan,
        task: usize,
        columns: Vec<ColumnRecord>,
        acc: &StatsAccumulator,
    ) -> TaskRecord {
        TaskRecord {
            plan: plan.id.clone(),
            task,
            columns,
            histogram: acc.to_record(),
        }
    }

    /// The record of columns with only their brick statistics (no stage-specific data).
    pub fn of_stats(
        plan: &Plan,
        task: usize,
        columns: &[([usize; 2], Vec<BrickStats>)],
        acc: &StatsAccumulator,
    ) -> TaskRecord {
        let columns = columns
            .iter()
            .map(|(c, s)| ColumnRecord::new(*c, s, Value::Null))
            .collect();
        TaskRecord::new(plan, task, columns, acc)
    }

    /// Writes the record (zstd-compressed JSON, synced, renamed into place).
    pub fn save(&self, store: &Path) -> Result<(), BrickError> {
        let path = Plan::record_path(store, self.task);
        let json = serde_json::to_vec(self).expect("serialisable");
        let packed = zstd::bulk::compress(&json, 3)
            .map_err(|e| FileError::write(&path, "the task record", e.to_string()))?;
        write_whole(&path, Durability::Synced, |f| f.write_all(&packed))?;
        Ok(())
    }

    /// Task `i`'s record, checked against `plan`.
    pub fn load(store: &Path, plan: &Plan, i: usize) -> Result<TaskRecord, BrickError> {
        let path = Plan::record_path(store, i);
        let bad = |problem: String| BrickError::Format {
            path: path.clone(),
            problem,
        };
        let packed = std::fs::read(&path).map_err(FileError::at(&path, "cannot read"))?;
        // A record holds a few numbers per brick and the histogram's bins: 1 GiB is far past
        // any real one, and bounds what a corrupt frame can make this allocate.
        let json = zstd::bulk::decompress(&packed, 1 << 30)
            .map_err(|e| bad(format!("not a task record: {e}")))?;
        let record: TaskRecord = serde_json::from_slice(&json)
            .map_err(|e| bad(format!("unreadable task record: {e}")))?;
        if record.plan != plan.id || record.task != i {
            return Err(bad(format!(
                "a record of task {} of plan {}, not of task {i} of plan {}",
                record.task, record.plan, plan.id
            )));
        }
        Ok(record)
    }
}

/// The tasks' records merged: every column's brick statistics, the histogram accumulator
/// (exact: the same in any order) and each column's stage-specific data.
pub struct Merged {
    pub columns: Vec<([usize; 2], Vec<BrickStats>)>,
    pub total: StatsAccumulator,
    pub extra: HashMap<[usize; 2], Value>,
}

/// Merges `records` (one per task of `plan`, from the store at `store`), each checked: its
/// columns are its block's, each `depth` bricks deep.
pub fn merge_records(
    store: &Path,
    plan: &Plan,
    depth: usize,
    records: &[TaskRecord],
) -> Result<Merged, BrickError> {
    let mut merged = Merged {
        columns: Vec::new(),
        total: StatsAccumulator::new(),
        extra: HashMap::new(),
    };
    let blocks = plan.blocks();
    for r in records {
        let bad = |what: &str| BrickError::Format {
            path: Plan::record_path(store, r.task),
            problem: format!("a malformed task record: {what}"),
        };
        let block = *blocks
            .get(r.task)
            .ok_or_else(|| bad("a task outside the plan"))?;
        let expected = plan.block_columns(block);
        if r.columns
            .iter()
            .map(|c| c.column)
            .ne(expected.iter().copied())
        {
            return Err(bad("its columns are not its block's"));
        }
        for c in &r.columns {
            let stats = c.stats().ok_or_else(|| bad("brick statistics"))?;
            if stats.len() != depth {
                return Err(bad("a column of another depth"));
            }
            merged.extra.insert(c.column, c.extra.clone());
            merged.columns.push((c.column, stats));
        }
        let acc = StatsAccumulator::from_record(&r.histogram).ok_or_else(|| bad("histogram"))?;
        merged.total.merge(&acc);
    }
    Ok(merged)
}

/// Builds the levels above `top` from the stored level `top`, its columns in Morton order (a
/// batch at a time, read in parallel), as one process's pyramid builds them.
pub fn build_above(volume: &Volume, top: usize) -> Result<(), BrickError> {
    let levels = volume.levels().to_vec();
    if top + 1 >= levels.len() {
        return Ok(());
    }
    let base = levels[top];
    let order = columns_in_order(&base);
    let pyramid = Mutex::new(Pyramid::new(levels.clone()));
    let batch = 4 * rayon::current_num_threads();
    for part in order.chunks(batch) {
        let children: Vec<([usize; 2], Array3<f32>)> = part
            .par_iter()
            .map(|&c| {
                let e = base.extent([c[0], c[1], 0]);
                let data = volume.read_region(
                    top,
                    [e[0].0, e[1].0, 0],
                    [e[0].1 - e[0].0, e[1].1 - e[1].0, base.shape[2]],
                )?;
                Ok((c, bricks::halve(data.view())))
            })
            .collect::<Result<_, BrickError>>()?;
        cascade(volume, &pyramid, children, (top + 1, ShardWrite::Buffered))?;
    }
    Ok(())
}

/// The files a task over `columns` (of level `base`) writes: its columns at every level from
/// `base` to `top` ((level, column) pairs).
pub fn task_columns_at_levels(
    columns: &[[usize; 2]],
    base: usize,
    top: usize,
) -> Vec<(usize, [usize; 2])> {
    let mut out = Vec::new();
    for k in base..=top {
        let up = k - base;
        let mut at: Vec<[usize; 2]> = columns.iter().map(|c| [c[0] >> up, c[1] >> up]).collect();
        at.sort();
        at.dedup();
        out.extend(at.into_iter().map(|c| (k, c)));
    }
    out
}

/// What `seisocc plan` reports.
#[derive(Debug, Serialize)]
pub struct PlanSummary {
    pub store: String,
    pub stage: String,
    pub tasks: usize,
    pub task_columns: usize,
    /// Level-0 columns of bricks, in all.
    pub columns: usize,
    /// The levels each task builds (0 to this); finalize builds the rest.
    pub task_top_level: usize,
    pub levels: usize,
    pub plan: String,
}

impl PlanSummary {
    /// The summary of `plan`, made in the store at `store` for a volume of `levels` levels
    /// computed from level `base`.
    pub fn new(store: &Path, plan: &Plan, base: usize, levels: usize) -> PlanSummary {
        PlanSummary {
            store: store.display().to_string(),
            stage: plan.stage.clone(),
            tasks: plan.tasks,
            task_columns: plan.task_columns,
            columns: plan.columns[0] * plan.columns[1],
            task_top_level: (base + plan.task_top_level()).min(levels - 1),
            levels,
            plan: plan.id.clone(),
        }
    }
}

impl FinalizeSummary {
    /// The summary of finalizing `plan` in the store at `store`: a volume of `levels` levels
    /// whose tasks built up to level `top`, its bricks (stored, empty) and the store's bytes.
    pub fn new(
        store: &Store,
        plan: &Plan,
        (levels, top): (usize, usize),
        (stored, empty): (u64, u64),
        quantisation: Option<QuantisationError>,
    ) -> FinalizeSummary {
        FinalizeSummary {
            store: store.path().display().to_string(),
            stage: plan.stage.clone(),
            tasks: plan.tasks,
            levels,
            levels_built: levels - 1 - top,
            bricks_stored: stored,
            bricks_empty: empty,
            store_bytes: store.bytes_on_disk(),
            quantisation,
        }
    }
}

/// What a task reports.
#[derive(Debug, Serialize)]
pub struct TaskSummary {
    pub store: String,
    pub task: usize,
    pub tasks: usize,
    pub columns: usize,
    /// False when the task already had its record (nothing was run).
    pub ran: bool,
    /// Ingest: the SEG-Y traces read.
    pub traces: u64,
    /// Occlusion: the input bricks read (decoded, each once unless the brick cache was too
    /// small), against the bricks of its own columns (`own_bricks`): the halo's cost.
    pub input_bricks: u64,
    pub own_bricks: u64,
    /// Seconds the task took.
    pub seconds: f64,
    /// Ingest of a survey on S3: the requests that fetched its headers and the task's traces.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub survey_requests: Option<super::remote::Requests>,
}

impl TaskSummary {
    /// Task `task` of `plan` over `columns` columns, not run (yet), started at `start`.
    pub fn new(
        store: &Path,
        plan: &Plan,
        (task, columns): (usize, usize),
        start: std::time::Instant,
    ) -> TaskSummary {
        TaskSummary {
            store: store.display().to_string(),
            task,
            tasks: plan.tasks,
            columns,
            ran: false,
            traces: 0,
            input_bricks: 0,
            own_bricks: 0,
            seconds: start.elapsed().as_secs_f64(),
            survey_requests: None,
        }
    }
}

/// What finalize reports.
#[derive(Debug, Serialize)]
pub struct FinalizeSummary {
    pub store: String,
    pub stage: String,
    pub tasks: usize,
    pub levels: usize,
    /// The levels finalize built from the tasks' top level.
    pub levels_built: usize,
    pub bricks_stored: u64,
    pub bricks_empty: u64,
    pub store_bytes: u64,
    pub quantisation: Option<QuantisationError>,
}

/// How big a plan's blocks are: G columns a side, or about N tasks.
#[derive(Clone, Copy, Debug)]
pub enum TaskSize {
    Columns(usize),
    Tasks(usize),
}
