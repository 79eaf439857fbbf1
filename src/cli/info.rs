//! `seisocc info FILE [--json]`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use seisocc::segy::report::{survey_info, InfoOptions};

use super::args::SegyReadArgs;
use super::progress::bytes_bar;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc info survey.sgy
  seisocc info survey.sgy --json
  seisocc info gathers.sgy --offset 250          one offset of a pre-stack file
  seisocc info survey.sgy --iline-byte 9 --xline-byte 21")]
pub struct InfoArgs {
    /// The SEG-Y file, or a store written by `seisocc ingest` (a path or s3://BUCKET/PREFIX).
    pub file: PathBuf,
    #[command(flatten)]
    pub remote: super::args::RemoteArgs,
    /// Print one JSON object instead of the report.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub read: SegyReadArgs,
}

pub fn run(args: InfoArgs) -> Result<()> {
    let remote = args.file.to_string_lossy().starts_with("s3://");
    if remote || seisocc::store::report::is_store(&args.file) {
        let target = args.remote.open(&args.file)?;
        let mut report = seisocc::store::report::store_report(target.path())?;
        if let Some(copy) = target.working() {
            // The store's size is the server's, not the working copy's.
            report.path = target.name();
            report.set_size(copy.remote().list("")?.values().sum());
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            print!("{}", report.render());
        }
        return Ok(());
    }
    let options = InfoOptions {
        read: args.read.read_options(),
        geometry: args.read.geometry_options(),
    };
    let size = std::fs::metadata(&args.file).map(|m| m.len()).unwrap_or(0);
    let bar = bytes_bar(size, "scanning");
    let report = survey_info(&args.file, &options, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.render());
    }
    Ok(())
}
