//! `seisocc task run|status|finalize STORE`: the tasks of a store's plan (`seisocc plan`), one
//! at a time, from any engine (a shell loop, Slurm or Kubernetes array jobs, Dask).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use serde_json::json;

use seisocc::attributes::tasks::{finalize_attribute, run_attribute_task, STAGE as ATTRIBUTE};
use seisocc::ingest::tasks::{finalize_ingest, run_ingest_task, STAGE as INGEST};
use seisocc::occlusion::tasks::{
    finalize_occlusion, planned_job, run_occlusion_task, STAGE as OCCLUSION,
};
use seisocc::store::tasks::{record_key, Plan, TASKS_DIR};
use seisocc::store::working::{Push, Pushed, Target};

use super::args::RemoteArgs;

use super::ingest::parse_size;
use super::progress::{bytes_bar, count_bar};
use super::run::{with_threads, BadInput, IngestFailure};

#[derive(Args)]
pub struct TaskArgs {
    #[command(subcommand)]
    pub action: TaskAction,
}

#[derive(Subcommand)]
pub enum TaskAction {
    /// Compute one task of the store's plan (nothing when it is done already).
    Run(RunArgs),
    /// Which tasks of the store's plan are done.
    Status(StatusArgs),
    /// Merge the finished tasks: coarse levels, statistics, histogram; mark the store complete.
    Finalize(StatusArgs),
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc task run survey.zarr --task 3
  seisocc task run survey.zarr --task $SLURM_ARRAY_TASK_ID --threads 4 --memory 4GiB
  while seisocc task run survey.zarr --next --json | grep '\"ran\": true' > /dev/null; do :; done")]
pub struct RunArgs {
    /// The store a plan was made in (a path, or s3://BUCKET/PREFIX).
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// The task's index (0 to tasks − 1).
    #[arg(long, conflicts_with = "next", required_unless_present = "next")]
    pub task: Option<usize>,
    /// The first task that has no record and that no other runner holds.
    #[arg(long)]
    pub next: bool,
    /// On object storage: how long a --next claim holds off other runners (seconds; an older
    /// claim is taken to be a killed runner's, and its task claimed again).
    #[arg(long, default_value_t = 3600, value_name = "SECONDS")]
    pub lease: u64,
    /// Memory budget for columns in flight (e.g. 512MiB, 4GiB).
    #[arg(long, default_value = "1GiB", value_parser = parse_size)]
    pub memory: u64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the task's summary as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct StatusArgs {
    /// The store a plan was made in (a path, or s3://BUCKET/PREFIX).
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: TaskArgs) -> Result<()> {
    match args.action {
        TaskAction::Run(a) => run_task(a),
        TaskAction::Status(a) => status(a),
        TaskAction::Finalize(a) => finalize(a),
    }
}

fn load(target: &Target) -> Result<Plan> {
    let plan = Plan::load(target.path()).map_err(|e| match target.working() {
        // Named by the store's URL, not by its working copy's folder.
        Some(_) => anyhow::Error::from(BadInput(
            e.to_string()
                .replace(&target.path().display().to_string(), &target.name()),
        )),
        None => IngestFailure(e.into()).into(),
    })?;
    if ![INGEST, OCCLUSION, ATTRIBUTE].contains(&plan.stage.as_str()) {
        return Err(BadInput(format!(
            "{}: a plan of stage '{}', which this version cannot run",
            target.name(),
            plan.stage
        ))
        .into());
    }
    Ok(plan)
}

/// `summary` as JSON, with the store as its user named it and a remote store's requests.
fn with_store(
    summary: &impl serde::Serialize,
    target: &Target,
    pushed: Option<&Pushed>,
) -> Result<serde_json::Value> {
    let mut value = serde_json::to_value(summary)?;
    value["store"] = json!(target.name());
    if let Some(p) = pushed {
        value["remote"] = serde_json::to_value(p)?;
    }
    Ok(value)
}

fn run_task(args: RunArgs) -> Result<()> {
    let target = args.remote.open(&args.store)?;
    let plan = load(&target)?;
    // On object storage `--next` claims its task with a claim object on the server.
    let mut claim = None;
    let mut task = args.task;
    if let Some(copy) = target.working() {
        if task.is_none() {
            claim = copy.claim_next(plan.tasks, args.lease)?;
            match &claim {
                Some(c) => task = Some(c.task),
                None => {
                    let value = json!({"store": target.name(), "ran": false, "remaining": null});
                    if args.json {
                        println!("{}", serde_json::to_string_pretty(&value)?);
                    } else {
                        eprintln!("{}: every task is done or claimed", target.name());
                    }
                    return Ok(());
                }
            }
        }
        if let Some(i) = task {
            copy.pull(&record_key(i))?;
        }
    }
    let store = target.path().to_path_buf();
    let share = (plan.task_columns * plan.task_columns).min(plan.columns[0] * plan.columns[1])
        as f64
        / (plan.columns[0] * plan.columns[1]).max(1) as f64;
    let summary = if plan.stage == ATTRIBUTE {
        let bar = count_bar(0, "task");
        let work = || run_attribute_task(&store, &plan, task, &|n| bar.inc(n));
        let summary = with_threads(args.threads, work)??;
        bar.finish_and_clear();
        summary
    } else if plan.stage == OCCLUSION {
        // The task's share of the level's voxels, for the bar.
        let job = planned_job(&plan, args.memory)?;
        let voxels = bricks::Store::open_any(&store)
            .and_then(|s| s.volume(&job.input))
            .ok()
            .and_then(|v| {
                v.levels()
                    .get(job.level)
                    .map(|g| g.shape.iter().product::<usize>())
            })
            .unwrap_or(0);
        let bar = count_bar((voxels as f64 * share) as u64, "task");
        let work = || run_occlusion_task(&store, &job, &plan, task, &|n| bar.inc(n));
        let summary = with_threads(args.threads, work)??;
        bar.finish_and_clear();
        summary
    } else {
        // The task's share of the survey's bytes, for the bar.
        let survey = plan.parameters["source"]["bytes"].as_u64().unwrap_or(0);
        let bar = bytes_bar((survey as f64 * share) as u64, "task");
        let work = || {
            run_ingest_task(
                &store,
                &plan,
                task,
                args.memory,
                &|n| bar.inc(n),
                args.remote.endpoint.as_deref(),
            )
        };
        let summary = with_threads(args.threads, work)?.map_err(IngestFailure)?;
        bar.finish_and_clear();
        summary
    };
    let Some(summary) = summary else {
        // No task is free: every one is done, or held by another runner.
        let remaining = plan.missing(&store).len();
        if args.json {
            let value = json!({"store": target.name(), "ran": false, "remaining": remaining});
            println!("{}", serde_json::to_string_pretty(&value)?);
        } else if remaining == 0 {
            eprintln!(
                "{}: every task is done: run `seisocc task finalize`",
                target.name()
            );
        } else {
            eprintln!(
                "{}: no task is free: {remaining} are being run by other runners",
                target.name()
            );
        }
        return Ok(());
    };
    // The task's files, then its record: a record is never there without what it describes.
    let record = [record_key(summary.task)];
    let pushed = target.push(Push {
        last: &record,
        ..Push::default()
    })?;
    if let Some(c) = claim {
        c.release()?;
    }
    if args.json {
        let value = with_store(&summary, &target, pushed.as_ref())?;
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else if summary.ran {
        eprintln!(
            "task {} of {}: {} columns, {} traces written to {}",
            summary.task,
            summary.tasks,
            summary.columns,
            summary.traces,
            target.name()
        );
    } else {
        eprintln!(
            "task {} of {} was done already",
            summary.task, summary.tasks
        );
    }
    Ok(())
}

/// The store and its plan, with every record (a remote store's brought here): what finalize
/// merges.
fn with_records(args: &StatusArgs) -> Result<(Target, Plan)> {
    let target = args.remote.open(&args.store)?;
    let plan = load(&target)?;
    if let Some(copy) = target.working() {
        copy.pull_prefix(TASKS_DIR)?;
    }
    Ok((target, plan))
}

fn status(args: StatusArgs) -> Result<()> {
    let target = args.remote.open(&args.store)?;
    let plan = load(&target)?;
    // On S3 the records' names are enough: one listing, not a GET per record.
    let missing = match target.working() {
        Some(copy) => {
            let listed = copy.remote().list(TASKS_DIR)?;
            (0..plan.tasks)
                .filter(|&i| !listed.contains_key(&record_key(i)))
                .collect()
        }
        None => plan.missing(target.path()),
    };
    if args.json {
        let value = json!({
            "store": target.name(), "stage": plan.stage, "plan": plan.id, "tasks": plan.tasks,
            "task_columns": plan.task_columns, "done": plan.tasks - missing.len(), "missing": missing,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!(
        "{}: plan {} ({}), {} of {} tasks done",
        target.name(),
        plan.id,
        plan.stage,
        plan.tasks - missing.len(),
        plan.tasks
    );
    if !missing.is_empty() {
        let shown: Vec<String> = missing.iter().take(20).map(|i| i.to_string()).collect();
        let more = if missing.len() > 20 { " …" } else { "" };
        println!("missing: {}{more}", shown.join(" "));
    }
    Ok(())
}

fn finalize(args: StatusArgs) -> Result<()> {
    let (target, plan) = with_records(&args)?;
    let store = target.path();
    let summary = if plan.stage == ATTRIBUTE {
        finalize_attribute(store, &plan)?
    } else if plan.stage == OCCLUSION {
        finalize_occlusion(store, &planned_job(&plan, 1 << 30)?, &plan)?
    } else {
        finalize_ingest(store, &plan).map_err(IngestFailure)?
    };
    // A derived volume leaves its staging name for its own; the root document (the store's
    // completion marker) goes last, then the plan is removed.
    let moved = match plan.stage.as_str() {
        INGEST => vec![],
        _ => vec![(
            seisocc::store::names::staging(&plan.volume),
            plan.volume.clone(),
        )],
    };
    let last = [
        format!("{}/zarr.json", plan.volume),
        "zarr.json".to_string(),
    ];
    let pushed = target.push(Push {
        last: &last,
        moved: &moved,
        removed: &[TASKS_DIR.to_string()],
        ..Push::default()
    })?;
    let mut summary = summary;
    if let Some(copy) = target.working() {
        // The store's size is the server's, not the working copy's.
        summary.store_bytes = copy.remote().list("")?.values().sum();
    }
    if args.json {
        let value = with_store(&summary, &target, pushed.as_ref())?;
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    eprintln!(
        "finalized {}: {} tasks, {} levels ({} built here), {} bricks stored, {} empty, {} bytes",
        target.name(),
        summary.tasks,
        summary.levels,
        summary.levels_built,
        summary.bricks_stored,
        summary.bricks_empty,
        summary.store_bytes
    );
    Ok(())
}
