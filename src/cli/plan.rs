//! `seisocc plan ingest SURVEY.sgy -o SURVEY.zarr --task-columns 8`: a stage cut into tasks
//! that `seisocc task run` computes, in any order and on any machine that sees the store.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};

use seisocc::attributes::tasks::plan_attribute;
use seisocc::ingest::tasks::plan_ingest;
use seisocc::occlusion::tasks::plan_occlusion;
use seisocc::store::tasks::{PlanSummary, TaskSize};

use seisocc::store::tasks::plan_key;
use seisocc::store::working::{Push, Target};

use super::args::RemoteArgs;
use super::attribute::AttributeArgs;
use super::ingest::StorageArgs;
use super::occlusion::OcclusionArgs;
use super::run::{BadInput, IngestFailure};

#[derive(Args)]
pub struct PlanArgs {
    #[command(subcommand)]
    pub stage: PlanStage,
}

#[derive(Subcommand)]
pub enum PlanStage {
    /// Create the store for an ingest in tasks of G × G columns of bricks.
    Ingest(PlanIngestArgs),
    /// Start an occlusion volume in tasks of G × G columns of bricks of its level.
    Occlusion(Box<PlanOcclusionArgs>),
    /// Start an attribute volume in tasks of G × G columns of bricks.
    Attribute(PlanAttributeArgs),
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc plan attribute survey.zarr coherence --window 1,1,5 --task-columns 4
  seisocc task run survey.zarr --next
  seisocc task finalize survey.zarr")]
pub struct PlanAttributeArgs {
    #[command(flatten)]
    pub attribute: AttributeArgs,
    #[command(flatten)]
    pub size: TaskSizeArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc plan occlusion survey.zarr --radius 8 --task-columns 4
  seisocc task run survey.zarr --next
  seisocc task finalize survey.zarr")]
pub struct PlanOcclusionArgs {
    #[command(flatten)]
    pub occlusion: OcclusionArgs,
    #[command(flatten)]
    pub size: TaskSizeArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
}

/// How big each task is.
#[derive(Args)]
#[group(required = false, multiple = false)]
pub struct TaskSizeArgs {
    /// Each task's block: G × G columns of bricks (a power of two; default 8).
    #[arg(long, value_name = "G")]
    pub task_columns: Option<usize>,
    /// About this many tasks (the smallest power-of-two block with at most as many).
    #[arg(long, value_name = "N")]
    pub tasks: Option<usize>,
}

impl TaskSizeArgs {
    fn size(&self) -> Result<TaskSize> {
        Ok(match (self.task_columns, self.tasks) {
            (_, Some(0)) => return Err(BadInput("--tasks must be at least 1".into()).into()),
            (_, Some(n)) => TaskSize::Tasks(n),
            (Some(g), None) => TaskSize::Columns(g),
            (None, None) => TaskSize::Columns(8),
        })
    }
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc plan ingest survey.sgy -o survey.zarr --task-columns 8
  seisocc task run survey.zarr --task 0          one task (e.g. --task $SLURM_ARRAY_TASK_ID)
  seisocc task run survey.zarr --next            the next task without a record
  seisocc task status survey.zarr                which tasks are done
  seisocc task finalize survey.zarr              merge them: levels, statistics, histogram")]
pub struct PlanIngestArgs {
    /// The SEG-Y survey (tasks read it by its absolute path).
    pub survey: PathBuf,
    /// The store to create (a directory NAME.zarr, or s3://BUCKET/PREFIX/NAME.zarr).
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub storage: StorageArgs,
    #[command(flatten)]
    pub size: TaskSizeArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print the plan's summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: PlanArgs) -> Result<()> {
    match args.stage {
        PlanStage::Ingest(a) => run_ingest(a),
        PlanStage::Occlusion(a) => run_occlusion(*a),
        PlanStage::Attribute(a) => run_attribute(a),
    }
}

fn run_occlusion(args: PlanOcclusionArgs) -> Result<()> {
    let o = &args.occlusion;
    if o.region.is_some() {
        return Err(BadInput(
            "a plan computes whole levels: run a --region with `seisocc occlusion`".into(),
        )
        .into());
    }
    let request = super::occlusion::request(o)?;
    let target = args.remote.open(&o.store)?;
    let summary = plan_occlusion(target.path(), &request, o.codec.codec(), args.size.size()?)?;
    print_plan(summary, &target, o.json)
}

fn run_attribute(args: PlanAttributeArgs) -> Result<()> {
    let a = &args.attribute;
    let (kind, name, claim) = super::attribute::request(a)?;
    let size = args.size.size()?;
    let target = args.remote.open(&a.store)?;
    let summary = plan_attribute(target.path(), kind, &a.input, &name, claim, size)?;
    print_plan(summary, &target, a.json)
}

/// Writes a remote store's plan back (its staging volume anew, the plan last) and prints the
/// plan's summary.
fn print_plan(mut summary: PlanSummary, target: &Target, json: bool) -> Result<()> {
    let plan = seisocc::store::tasks::Plan::load(target.path())?;
    let staging = match plan.stage.as_str() {
        seisocc::ingest::tasks::STAGE => vec![],
        _ => vec![seisocc::store::names::staging(&plan.volume)],
    };
    if let Some(copy) = target.working() {
        copy.write_documents()?;
    }
    target.push(Push {
        last: &[plan_key()],
        replaced: &staging,
        ..Push::default()
    })?;
    summary.store = target.name();
    if json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    eprintln!(
        "planned {} ({}): {} tasks of {}² columns ({} columns in all); each builds levels up to {} of {}, finalize the rest",
        summary.store, summary.stage, summary.tasks, summary.task_columns, summary.columns, summary.task_top_level, summary.levels
    );
    eprintln!(
        "next: seisocc task run {} --task I (0 ≤ I < {}), or --next; then seisocc task finalize {}",
        summary.store, summary.tasks, summary.store
    );
    Ok(())
}

fn run_ingest(args: PlanIngestArgs) -> Result<()> {
    let options = args.storage.options();
    let target = args.remote.open(&args.output)?;
    if target.path().join("zarr.json").exists() && target.working().is_some() {
        return Err(BadInput(format!(
            "{}: already exists: remove it or choose another name (a plan starts a new store)",
            target.name()
        ))
        .into());
    }
    let endpoint = args.remote.endpoint.as_deref();
    let summary = plan_ingest(
        &args.survey,
        target.path(),
        &options,
        args.size.size()?,
        endpoint,
    )
    .map_err(IngestFailure)?;
    print_plan(summary, &target, args.json)
}
