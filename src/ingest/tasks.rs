//! Ingest as a plan of tasks (`seisocc plan ingest`, `seisocc task run`, `seisocc task
//! finalize`): the same columns, kernels and bytes as one `seisocc ingest`, cut into blocks of
//! G × G columns that separate processes or machines run in any order (`crate::store::tasks`).
//!
//! The plan creates the store as an ingest does (root attributes, amplitude volume, trace mask,
//! trace headers' array) and, for a quantised store, fixes the range from one pass over the
//! file, so that every task encodes alike. A task reads its block's traces, writes its level-0
//! columns and the coarse columns inside its block (levels up to log2 G), syncs them, then
//! writes its record. Finalize merges the records (exact: any order gives the same bits),
//! builds the levels above the blocks from the stored level log2 G, writes the statistics and
//! the histogram, and marks the store complete.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use serde_json::json;

use bricks::{BrickGrid, Encoding, QuantisationError, ShardWrite, Store};

use super::options::{IngestError, IngestOptions, Quantize};
use super::remote_survey::RemoteSurvey;
use super::setup::{
    create_headers, encoding_for, make_volume, open_survey, source_record, store_attributes,
};
use super::worker_budget;
use super::workers::{lock, Finished, Shared};
use crate::segy::{
    Domain, DuplicatePolicy, Endian, GeometryOptions, ReadOptions, SampleFormat, SegyFile,
};
use crate::store::levels::{columns_in_order, stats_grid, write_statistics, Histograms, Pyramid};
use crate::store::names;
use crate::store::remote::Requests;
use crate::store::tasks::{
    build_above, merge_records, task_columns_at_levels, ColumnRecord, FinalizeSummary, Plan,
    PlanSummary, TaskRecord, TaskSize, TaskSummary, TASKS_DIR,
};
use crate::store::working::Scratch;

/// The stage's name in a plan.
pub const STAGE: &str = "ingest";

/// What a plan records of an ingest's options: everything that decides the bytes (not the
/// memory budget or the threads, which each task's machine chooses).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct TaskOptions {
    /// The survey, as an absolute path (tasks run in other folders).
    survey: PathBuf,
    endian: Option<Endian>,
    format: Option<u16>,
    iline_byte: usize,
    xline_byte: usize,
    offset_byte: usize,
    duplicates: DuplicatePolicy,
    offset: Option<i32>,
    unstructured: bool,
    domain: Domain,
    brick: usize,
    quantize: Quantize,
    shuffle: bool,
    zstd_level: i32,
}

impl TaskOptions {
    fn new(survey: PathBuf, o: &IngestOptions) -> TaskOptions {
        let g = &o.geometry;
        TaskOptions {
            survey,
            endian: o.read.endian,
            format: o.read.format.map(SampleFormat::code),
            iline_byte: g.iline_byte,
            xline_byte: g.xline_byte,
            offset_byte: g.offset_byte,
            duplicates: g.duplicates,
            offset: g.offset,
            unstructured: g.unstructured,
            domain: g.domain,
            brick: o.brick,
            quantize: o.quantize,
            shuffle: o.codec.shuffle,
            zstd_level: o.codec.zstd_level,
        }
    }

    /// The ingest options these stand for, with this machine's memory budget.
    fn options(&self, memory: u64) -> Result<IngestOptions, IngestError> {
        let format =
            match self.format {
                Some(code) => Some(SampleFormat::from_code(code as i64).ok_or_else(|| {
                    IngestError::Refused {
                        path: self.survey.clone(),
                        problem: format!("the plan names sample format {code}, which is not one"),
                    }
                })?),
                None => None,
            };
        Ok(IngestOptions {
            read: ReadOptions {
                endian: self.endian,
                format,
                ..ReadOptions::default()
            },
            geometry: GeometryOptions {
                iline_byte: self.iline_byte,
                xline_byte: self.xline_byte,
                offset_byte: self.offset_byte,
                duplicates: self.duplicates,
                offset: self.offset,
                unstructured: self.unstructured,
                domain: self.domain,
            },
            brick: self.brick,
            quantize: self.quantize,
            codec: bricks::BrickCodec {
                shuffle: self.shuffle,
                zstd_level: self.zstd_level,
            },
            memory,
            resume: false,
        })
    }
}

fn refused(path: &Path, problem: impl Into<String>) -> IngestError {
    IngestError::Refused {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// Creates the store at `out` for an ingest of `segy` in tasks, and its plan.
/// `segy` may be on S3 (`s3://bucket/key.sgy`, through `endpoint`): the plan then reads it
/// whole into a temporary copy once, and each task fetches its own traces.
pub fn plan_ingest(
    segy: &Path,
    out: &Path,
    options: &IngestOptions,
    size: TaskSize,
    endpoint: Option<&str>,
) -> Result<PlanSummary, IngestError> {
    let scratch;
    let (survey, local) = match super::remote_survey::url_of(segy)? {
        Some(url) => {
            scratch = Scratch::new().map_err(|e| refused(segy, e.to_string()))?;
            let remote = RemoteSurvey::open(&url, endpoint, &scratch.path().join("survey.sgy"))?;
            remote.fetch_all()?;
            (segy.to_path_buf(), remote.local)
        }
        None => {
            let survey = std::path::absolute(segy)
                .map_err(|e| refused(segy, format!("cannot resolve the path: {e}")))?;
            (survey.clone(), survey)
        }
    };
    let (file, geometry, grid) = open_survey(&local, out, options)?;
    if local != survey && geometry.record().is_none() {
        return Err(refused(
            segy,
            "its traces are not in a regular order (holes, or traces out of line order), so each task would read every header: copy it to a file system every runner sees",
        ));
    }
    let task_columns = match size {
        TaskSize::Columns(g) => g,
        TaskSize::Tasks(n) => Plan::columns_for_tasks(&grid, n),
    };
    let source = source_record(&survey, &file, options);
    // A regular survey's geometry, so that no task infers it from every trace header again.
    let parameters = json!({
        "source": source,
        "options": TaskOptions::new(survey.clone(), options),
        "geometry": geometry.record(),
    });
    let plan = Plan::new(STAGE, names::AMPLITUDE, parameters, &grid, task_columns)?;
    if out.exists() {
        return Err(refused(
            out,
            "already exists: remove it or choose another name (a plan starts a new store)",
        ));
    }
    // Before anything is created: a quantised store's range (a pass over the file).
    let encoding = encoding_for(&file, options.quantize)?;
    let store = Store::create(out, store_attributes(&file, &geometry, &source))?;
    let _lock = store.lock_volume(names::AMPLITUDE, false)?;
    let volume = make_volume(&store, &geometry, grid, options, &source, encoding)?;
    create_headers(&store, &grid, &file)?;
    store.flush()?;
    bricks::durable::sync_tree(out)?;
    plan.save(out)?;
    Ok(PlanSummary::new(out, &plan, 0, volume.levels().len()))
}

/// A task's survey: the file opened, its geometry and grid; for a survey on S3 the local copy
/// of its headers and the task's traces (deleted with this) and the requests that made it.
struct TaskSurvey {
    file: SegyFile,
    geometry: crate::segy::Geometry,
    grid: BrickGrid,
    requests: Option<Requests>,
    _scratch: Option<Scratch>,
}

/// The plan's options and survey, checked against the file as it is now; a survey on S3 is
/// fetched for `columns` only.
fn planned_survey(
    out: &Path,
    plan: &Plan,
    memory: u64,
    columns: &[[usize; 2]],
    endpoint: Option<&str>,
) -> Result<TaskSurvey, IngestError> {
    let bad = |e: serde_json::Error| refused(&Plan::path(out), format!("not an ingest plan: {e}"));
    let task: TaskOptions =
        serde_json::from_value(plan.parameters["options"].clone()).map_err(bad)?;
    let options = task.options(memory)?;
    let recorded: Option<crate::segy::GeometryRecord> =
        serde_json::from_value(plan.parameters["geometry"].clone()).map_err(bad)?;
    let url = super::remote_survey::url_of(&task.survey)?;
    let (mut requests, mut scratch) = (None, None);
    let (file, geometry, grid) = match (recorded, url) {
        (Some(r), url) => {
            let geometry = crate::segy::Geometry::from_record(&r);
            let file = match url {
                Some(url) => {
                    let dir = Scratch::new().map_err(|e| refused(&task.survey, e.to_string()))?;
                    let local = dir.path().join("survey.sgy");
                    let remote = RemoteSurvey::open(&url, endpoint, &local)?;
                    let file =
                        remote.fetch_columns(&options.read, &geometry, columns, options.brick)?;
                    requests = Some(remote.requests());
                    scratch = Some(dir);
                    file
                }
                None => SegyFile::open(&task.survey, &options.read)?,
            };
            let grid = BrickGrid::new(
                [r.inlines.count, r.crosslines.count, r.samples.count],
                options.brick,
            );
            (file, geometry, grid)
        }
        (None, Some(_)) => {
            return Err(refused(
                &task.survey,
                "a survey on S3 whose traces are not in a regular order (holes, or traces out of line order): its tasks would each read every header; copy it to a file system every runner sees",
            ))
        }
        (None, None) => open_survey(&task.survey, out, &options)?,
    };
    if source_record(&task.survey, &file, &options) != plan.parameters["source"] {
        return Err(refused(
            &task.survey,
            "the survey is not the file the plan was made from (its size or format changed)",
        ));
    }
    if [grid.bricks()[0], grid.bricks()[1]] != plan.columns {
        return Err(refused(&task.survey, "the survey's grid is not the plan's"));
    }
    Ok(TaskSurvey {
        file,
        geometry,
        grid,
        requests,
        _scratch: scratch,
    })
}

/// Runs task `task` of the plan in `out` (nothing when it has its record already), or with
/// `None` the first task without a record that no other runner holds (`None` back when there
/// is none).
pub fn run_ingest_task(
    out: &Path,
    plan: &Plan,
    task: Option<usize>,
    memory: u64,
    progress: &(dyn Fn(u64) + Sync),
    endpoint: Option<&str>,
) -> Result<Option<TaskSummary>, IngestError> {
    let store = Store::open_any(out)?;
    if store.state()? == "complete" {
        return Err(refused(
            out,
            "the store is complete: its plan has been finalized",
        ));
    }
    let Some((task, _lock)) = plan.claim_task(&store, task)? else {
        return Ok(None);
    };
    let columns = plan.task_columns_of(task)?;
    let start = std::time::Instant::now();
    if plan.is_done(out, task) {
        return Ok(Some(TaskSummary::new(
            out,
            plan,
            (task, columns.len()),
            start,
        )));
    }
    let survey = planned_survey(out, plan, memory, &columns, endpoint)?;
    let (file, geometry, grid) = (&survey.file, &survey.geometry, survey.grid);
    let volume = store.volume(names::AMPLITUDE)?;
    let levels = volume.levels().to_vec();
    let top = plan.task_top_level().min(levels.len() - 1);
    let headers = create_headers(&store, &grid, &file)?;
    let column_bytes = (grid.brick * grid.brick * grid.shape[2] * 4) as u64;
    let (budget_workers, write_behind) = worker_budget(memory, column_bytes);
    let accumulators = Histograms::new();
    let n = columns.len();
    let shared = Shared {
        file: &file,
        geometry: &geometry,
        grid: &grid,
        volume: &volume,
        headers: &headers,
        encoding: volume.encoding(),
        write: if write_behind {
            ShardWrite::Behind
        } else {
            ShardWrite::Direct
        },
        accumulators: &accumulators,
        pyramid: Mutex::new(Pyramid::for_columns(levels.clone(), 0, &columns).up_to(top)),
        failure: Mutex::new(None),
        finished: Mutex::new(Finished {
            next: 0,
            done: 0,
            quant: vec![None; n],
            stats: vec![None; n],
            quant_error: QuantisationError::default(),
        }),
        saved: Arc::new(AtomicUsize::new(0)),
    };
    let bytes = std::sync::atomic::AtomicU64::new(0);
    let counted = |b: u64| {
        bytes.fetch_add(b, std::sync::atomic::Ordering::Relaxed);
        progress(b)
    };
    // A test hook: stop after this many columns (of task SEISOCC_TASK_PAUSE_TASK only, where
    // it is set), so that a test can kill the task part-way.
    let env = |name| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
    };
    let paused = env("SEISOCC_TASK_PAUSE_TASK").is_none_or(|t| t == task);
    let limit = match env("SEISOCC_TASK_PAUSE_AFTER_COLUMNS") {
        Some(p) if paused => p.min(n),
        _ => n,
    };
    rayon::scope(|s| {
        for _ in 0..budget_workers.min(limit).max(1) {
            s.spawn(|_| shared.work(&columns, limit, out, None, &counted));
        }
    });
    if let Some(e) = lock(&shared.failure).take() {
        return Err(e);
    }
    if limit < n {
        volume.flush()?;
        eprintln!("paused after {limit} columns");
        loop {
            std::thread::sleep(std::time::Duration::from_secs(60));
        }
    }
    let finished = shared
        .finished
        .into_inner()
        .unwrap_or_else(|p| p.into_inner());
    // The task's files reach the disk before its record says it is done.
    volume.sync_columns(&task_columns_at_levels(&columns, 0, top))?;
    for c in &columns {
        headers.sync_chunk(&[c[0] as u64, c[1] as u64, 0])?;
    }
    let records = columns
        .iter()
        .zip(finished.stats.iter().zip(&finished.quant))
        .map(|(c, (s, q))| {
            let stats = s.as_deref().unwrap_or_default();
            ColumnRecord::new(*c, stats, json!({ "quantisation": q }))
        })
        .collect();
    let total = accumulators.total();
    TaskRecord::new(plan, task, records, &total).save(out)?;
    let traces = bytes.into_inner() / file.layout.trace_bytes.max(1) as u64;
    Ok(Some(TaskSummary {
        ran: true,
        traces,
        survey_requests: survey.requests,
        ..TaskSummary::new(out, plan, (task, columns.len()), start)
    }))
}

/// Merges the records of the plan in `out`, builds the levels above the tasks' blocks, writes
/// statistics and histogram and marks the store complete.
pub fn finalize_ingest(out: &Path, plan: &Plan) -> Result<FinalizeSummary, IngestError> {
    let store = Store::open_any(out)?;
    if store.state()? == "complete" {
        return Err(refused(
            out,
            "the store is complete: its plan has been finalized",
        ));
    }
    let _lock = store.lock_volume(names::AMPLITUDE, true)?;
    plan.require_done(out)?;
    let volume = store.volume(names::AMPLITUDE)?;
    let levels = volume.levels().to_vec();
    let records = plan.records(out)?;
    let merged = merge_records(out, plan, levels[0].bricks()[2], &records)?;
    drop(records);
    // The quantisation error merged in Morton order, as one ingest merges it.
    let mut quant = QuantisationError::default();
    for c in columns_in_order(&levels[0]) {
        let q = merged.extra.get(&c).map(|e| e["quantisation"].clone());
        let q: Option<QuantisationError> =
            serde_json::from_value(q.unwrap_or_default()).map_err(|_| {
                refused(
                    &Plan::path(out),
                    "a task record's quantisation error is malformed",
                )
            })?;
        if let Some(q) = q {
            quant.merge(&q);
        }
    }
    // A killed task's half-written files (never renamed into place).
    bricks::durable::remove_stale_partials(out, None)?;
    let top = plan.task_top_level().min(levels.len() - 1);
    build_above(&volume, top)?;
    let grid0 = stats_grid(&levels[0], merged.columns);
    let (stored, empty) = write_statistics(&store, &volume, 0, grid0, &merged.total)?;
    store.mark_complete()?;
    // A complete store needs no plan; what is left of it is only clutter.
    let _ = std::fs::remove_dir_all(out.join(TASKS_DIR));
    let quant = (volume.encoding() != Encoding::F32).then_some(quant);
    let levels = (levels.len(), top);
    Ok(FinalizeSummary::new(
        &store,
        plan,
        levels,
        (stored, empty),
        quant,
    ))
}
