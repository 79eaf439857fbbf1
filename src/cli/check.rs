//! `seisocc check STORE [--reseal] [--json]`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use seisocc::store::check::{check, voxel_count};

use super::progress::count_bar;
use super::run::BadInput;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc check survey.zarr                 verify every checksum: metadata, bricks, plain arrays
  seisocc check survey.zarr --json          the same as one JSON object
  seisocc check survey.zarr --reseal        after editing attributes with zarr-python: record the
                                            edit with new checksums, then verify everything

Exit code 0 when every checksum holds, 2 when something is corrupt (each listed).")]
pub struct CheckArgs {
    /// The store.
    pub store: PathBuf,
    /// Give metadata documents that fail their checksum (an intended edit by another program),
    /// or have none (a store of the older format), the checksum of what they hold now, before
    /// everything is verified.
    #[arg(long)]
    pub reseal: bool,
    /// Print one JSON object instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: CheckArgs) -> Result<()> {
    super::args::local_only(
        &args.store,
        "copy the store to disk to check every checksum",
    )?;
    let bar = count_bar(voxel_count(&args.store), "checking");
    let report = super::run::with_threads(args.threads, || {
        check(&args.store, args.reseal, &|n| bar.inc(n))
    })??;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.render());
    }
    if !report.problems.is_empty() {
        return Err(BadInput(format!(
            "{}: {} corrupt file(s) or brick(s)",
            args.store.display(),
            report.problems.len()
        ))
        .into());
    }
    Ok(())
}
