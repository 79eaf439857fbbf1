//! Attributes as a plan of tasks (`seisocc plan attribute`, `seisocc task run`, `seisocc task
//! finalize`): the columns and bytes of one `seisocc attribute`, cut into blocks of G × G
//! level-0 columns (`crate::store::tasks`). A task computes its block's columns (a window's
//! lateral halo read from the neighbouring blocks' input), writes them and the coarse columns
//! inside its block, syncs them and writes its record; finalize merges the records, builds the
//! levels above, writes statistics and histogram and puts the volume in its name's place.

use std::path::Path;
use std::time::Instant;

use serde_json::{json, Value};

use bricks::BrickError;

use super::error::AttributeError;
use super::output::{open_input, prepare, refused, write_columns, Claim};
use super::Kind;
use crate::store::levels::columns_in_order;
use crate::store::staged::Staged;
use crate::store::tasks::{FinalizeSummary, Plan, PlanSummary, TaskRecord, TaskSize, TaskSummary};

/// The stage's name in a plan.
pub const STAGE: &str = "attribute";

/// What a plan records of an attribute: its kind, input and output.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Request {
    kind: Kind,
    input: String,
    name: String,
}

fn request_of(path: &Path, plan: &Plan) -> Result<Request, AttributeError> {
    serde_json::from_value(plan.parameters["request"].clone()).map_err(|e| {
        AttributeError::Store(BrickError::Format {
            path: Plan::path(path),
            problem: format!("not an attribute plan: {e}"),
        })
    })
}

/// Plans `kind` of `input` into volume `name` of the store at `path` in tasks: creates the
/// output's staging volume and the plan.
pub fn plan_attribute(
    path: &Path,
    kind: Kind,
    input: &str,
    name: &str,
    claim: Claim,
    size: TaskSize,
) -> Result<PlanSummary, AttributeError> {
    if Plan::path(path).exists() {
        return Err(refused(
            path,
            "the store has a plan already: finalize it (`seisocc task finalize`) first",
        ));
    }
    let prepared = prepare(path, input, name, claim)?;
    let levels = prepared.source.levels().to_vec();
    kind.check(path, levels[0].shape)?;
    let attrs = kind.attributes(input, prepared.dt_ms);
    let request = Request {
        kind,
        input: input.into(),
        name: name.into(),
    };
    let parameters = json!({"attributes": attrs, "request": request});
    let task_columns = match size {
        TaskSize::Columns(g) => g,
        TaskSize::Tasks(n) => Plan::columns_for_tasks(&levels[0], n),
    };
    let plan = Plan::new(STAGE, name, parameters, &levels[0], task_columns)?;
    let spec = bricks::VolumeSpec {
        name: name.into(),
        grid: levels[0],
        encoding: bricks::Encoding::F32,
        codec: bricks::BrickCodec::default(),
        attributes: attrs,
    };
    let store = &prepared.store;
    Staged::begin(store, &spec, 0, columns_in_order(&levels[0]), false)?;
    store.sync_volume(&crate::store::names::staging(name))?;
    plan.save(path)?;
    Ok(PlanSummary::new(path, &plan, 0, levels.len()))
}

/// The store, input and request of the plan, checked: the output's attributes are what the
/// request makes of the input now.
fn opened(
    path: &Path,
    plan: &Plan,
) -> Result<(bricks::Store, bricks::Volume, f64, Request), AttributeError> {
    let request = request_of(path, plan)?;
    let (store, source, dt_ms) = open_input(path, &request.input)?;
    let attrs = request.kind.attributes(&request.input, dt_ms);
    if Value::Object(attrs) != plan.parameters["attributes"] || plan.volume != request.name {
        return Err(refused(
            &Plan::path(path),
            "the plan was made with other attribute parameters than these",
        ));
    }
    Ok((store, source, dt_ms, request))
}

/// Runs task `task` of the plan (nothing when it has its record already), or with `None` the
/// first task without a record that no other runner holds (`None` back when there is none).
pub fn run_attribute_task(
    path: &Path,
    plan: &Plan,
    task: Option<usize>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Option<TaskSummary>, AttributeError> {
    let start = Instant::now();
    let (store, source, dt_ms, request) = opened(path, plan)?;
    let Some((task, _lock)) = plan.claim_task(&store, task)? else {
        return Ok(None);
    };
    let columns = plan.task_columns_of(task)?;
    let levels = source.levels().to_vec();
    if plan.is_done(path, task) {
        return Ok(Some(TaskSummary::new(
            path,
            plan,
            (task, columns.len()),
            start,
        )));
    }
    let top = plan.task_top_level().min(levels.len() - 1);
    let mut staged = Staged::for_task(&store, &request.name, 0, columns.clone(), top)?;
    let kind = request.kind;
    let column = |c: [usize; 2], grid: &bricks::BrickGrid| kind.column(&source, dt_ms, c, grid);
    write_columns(&mut staged, &levels[0], &column, progress)?;
    let (stats, total) = staged.task_output(top)?;
    TaskRecord::of_stats(plan, task, &stats, &total).save(path)?;
    Ok(Some(TaskSummary {
        ran: true,
        ..TaskSummary::new(path, plan, (task, columns.len()), start)
    }))
}

/// Merges the plan's records, builds the levels above the blocks, writes statistics and
/// histogram, and puts the volume in its name's place.
pub fn finalize_attribute(path: &Path, plan: &Plan) -> Result<FinalizeSummary, AttributeError> {
    let (store, source, dt_ms, request) = opened(path, plan)?;
    let _lock = store.lock_volume(&request.name, true)?;
    let attrs = request.kind.attributes(&request.input, dt_ms);
    let (counts, top) = Staged::finalize_plan(&store, plan, (&request.name, 0), attrs)?;
    let levels = source.levels().len();
    Ok(FinalizeSummary::new(
        &store,
        plan,
        (levels, top),
        counts,
        None,
    ))
}
