//! Occlusion as a plan of tasks (`seisocc plan occlusion`, `seisocc task run`, `seisocc task
//! finalize`): the columns, kernels and bytes of one `seisocc occlusion`, cut into blocks of
//! G × G columns of the job's level (`crate::store::tasks`).
//!
//! The plan creates the output's staging volume. A task computes its block's columns tile by
//! tile like one run, each tile read with its halo from the complete input (the neighbouring
//! blocks' bricks; the virtual invalid halo only at the survey's faces), writes them and the
//! coarse columns inside its block, syncs them, then writes its record. Finalize merges the
//! records, builds the levels above the blocks, writes statistics and histogram, marks the
//! volume complete and puts it in its name's place.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde_json::{json, Value};

use bricks::{BrickCodec, BrickError, FileError};

use super::job::{refused, Job, OcclusionError};
use super::request::JobRequest;
use super::volume::{compute, prepare, Prepared, Run};
use crate::store::staged::Staged;
use crate::store::tasks::{FinalizeSummary, Plan, PlanSummary, TaskRecord, TaskSize, TaskSummary};

/// The stage's name in a plan.
pub const STAGE: &str = "occlusion";

/// `job` prepared, and checked against the plan's record of it: the same parameters, resolved
/// the same way (a plan of other parameters is refused).
fn prepared_for(path: &Path, job: &Job, plan: &Plan) -> Result<Prepared, OcclusionError> {
    let p = prepare(path, job)?;
    if Value::Object(p.attrs.clone()) != plan.parameters["attributes"] || plan.volume != job.name {
        return Err(refused(
            &Plan::path(path),
            "the plan was made with other occlusion parameters than these",
        ));
    }
    Ok(p)
}

/// The job a request asks for, its bricks encoded by `codec`.
fn job_of(request: &JobRequest, codec: BrickCodec) -> Result<Job, OcclusionError> {
    let mut job = request.job().map_err(|e| OcclusionError::Refused {
        path: "the occlusion request".into(),
        problem: format!("--{}: {}", e.field, e.message),
    })?;
    job.codec = codec;
    Ok(job)
}

/// The job the plan's tasks run, with this machine's memory budget.
pub fn planned_job(plan: &Plan, memory: u64) -> Result<Job, OcclusionError> {
    let bad = |e: serde_json::Error| {
        OcclusionError::Store(BrickError::Format {
            path: "seisocc_tasks/plan.json".into(),
            problem: format!("not an occlusion plan: {e}"),
        })
    };
    let mut request: JobRequest =
        serde_json::from_value(plan.parameters["request"].clone()).map_err(bad)?;
    request.memory = memory;
    let codec: BrickCodec =
        serde_json::from_value(plan.parameters["codec"].clone()).map_err(bad)?;
    job_of(&request, codec)
}

/// Plans `request` (its mapping resolved: not `auto`) on the store at `path` in tasks, its
/// bricks encoded by `codec`: creates the output's staging volume and the plan.
pub fn plan_occlusion(
    path: &Path,
    request: &JobRequest,
    codec: BrickCodec,
    size: TaskSize,
) -> Result<PlanSummary, OcclusionError> {
    let job = &job_of(request, codec)?;
    if job.region.is_some() || request.region.is_some() {
        return Err(refused(
            path,
            "a plan computes whole levels: run a --region with `seisocc occlusion`",
        ));
    }
    if Plan::path(path).exists() {
        return Err(refused(
            path,
            "the store has a plan already: finalize it (`seisocc task finalize`) first",
        ));
    }
    let p = prepare(path, job)?;
    let grid = p.levels[job.level];
    let task_columns = match size {
        TaskSize::Columns(g) => g,
        TaskSize::Tasks(n) => Plan::columns_for_tasks(&grid, n),
    };
    let parameters = json!({"attributes": p.attrs, "request": request, "codec": codec});
    let plan = Plan::new(STAGE, &job.name, parameters, &grid, task_columns)?;
    {
        // The staging volume, made as one run makes it (its lock only while it is made).
        let _lock = p.store.lock_volume(&job.name, job.break_lock)?;
        Staged::begin(&p.store, &p.spec(job), job.level, p.needed.clone(), false)?;
        p.store
            .sync_volume(&crate::store::names::staging(&job.name))?;
    }
    plan.save(path)?;
    Ok(PlanSummary::new(path, &plan, job.level, p.levels.len()))
}

/// Runs task `task` of the plan (nothing when it has its record already), or with `None` the
/// first task without a record that no other runner holds (`None` back when there is none).
pub fn run_occlusion_task(
    path: &Path,
    job: &Job,
    plan: &Plan,
    task: Option<usize>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Option<TaskSummary>, OcclusionError> {
    let start = Instant::now();
    let p = prepared_for(path, job, plan)?;
    let Some((task, _lock)) = plan.claim_task(&p.store, task)? else {
        return Ok(None);
    };
    let columns = plan.task_columns_of(task)?;
    if plan.is_done(path, task) {
        return Ok(Some(TaskSummary::new(
            path,
            plan,
            (task, columns.len()),
            start,
        )));
    }
    p.prefetch(job.level, &columns)
        .map_err(|e| BrickError::from(FileError::at(path, "cannot fetch the task's input")(e)))?;
    let top = (job.level + plan.task_top_level()).min(p.levels.len() - 1);
    let mut staged = Staged::for_task(&p.store, &job.name, job.level, columns.clone(), top)?;
    let run = Run {
        path,
        job,
        context: None,
        progress,
        cancel: &AtomicBool::new(false),
        start,
    };
    let computed = compute(&run, &p, &mut staged, None)?;
    let (stats, total) = staged.task_output(top)?;
    TaskRecord::of_stats(plan, task, &stats, &total).save(path)?;
    let depth = p.levels[job.level].bricks()[2];
    Ok(Some(TaskSummary {
        ran: true,
        input_bricks: computed.bricks_decoded,
        own_bricks: (columns.len() * depth) as u64,
        ..TaskSummary::new(path, plan, (task, columns.len()), start)
    }))
}

/// Merges the plan's records, builds the levels above the blocks, writes statistics and
/// histogram, and puts the volume in its name's place.
pub fn finalize_occlusion(
    path: &Path,
    job: &Job,
    plan: &Plan,
) -> Result<FinalizeSummary, OcclusionError> {
    let p = prepared_for(path, job, plan)?;
    let _lock = p.store.lock_volume(&job.name, true)?;
    let mut attrs = p.attrs.clone();
    attrs.insert(
        "summary".into(),
        json!({"plan": plan.id, "tasks": plan.tasks, "task_columns": plan.task_columns}),
    );
    let (counts, top) = Staged::finalize_plan(&p.store, plan, (&job.name, job.level), attrs)?;
    let levels = p.levels.len();
    Ok(FinalizeSummary::new(
        &p.store,
        plan,
        (levels, top),
        counts,
        None,
    ))
}
