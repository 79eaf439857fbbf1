//! Command-line parsing and dispatch. Each subcommand lives in its own file; all of them turn
//! options into library calls and print what comes back.

mod args;
mod demo;
mod info;
mod ingest;
mod progress;
mod synth;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use bricks::BrickError;
use seisocc::ingest::IngestError;
use seisocc::segy::SegyError;

/// An ingest error, kept whole so that its exit code can be chosen.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct IngestFailure(pub IngestError);

/// Inspect and classify large 3D seismic surveys on ordinary machines.
#[derive(Parser)]
#[command(name = "seisocc", version, about, long_about = None, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

const EXAMPLES: &str = "Examples:
  seisocc demo                                   synthesise a survey and run the pipeline on it
  seisocc synth layers --dims 200,150,500 -o layers.sgy
  seisocc info survey.sgy                        headers, geometry, corners, amplitude statistics
  seisocc info survey.sgy --json | jq .stats     the same as one JSON object
  seisocc ingest survey.sgy -o survey.zarr       bricks, LODs and statistics for the later stages
  seisocc info survey.zarr                       what a store holds";

#[derive(Subcommand)]
enum Command {
    /// Describe a SEG-Y file (headers, geometry, world corners, amplitude statistics) or a store.
    Info(info::InfoArgs),
    /// Convert a SEG-Y survey into a brick store (Zarr v3: zstd bricks, LODs, statistics).
    Ingest(ingest::IngestArgs),
    /// Write a synthetic survey (channel, spheres or layers) as SEG-Y.
    Synth(synth::SynthArgs),
    /// Run the whole pipeline on a built-in synthetic survey.
    Demo(demo::DemoArgs),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Demo(a) => demo::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("seisocc: error: {e:#}");
            let bad_input = e.chain().any(|c| {
                c.downcast_ref::<SegyError>()
                    .is_some_and(SegyError::is_bad_input)
                    || c.downcast_ref::<IngestFailure>()
                        .is_some_and(|f| f.0.is_bad_input())
                    || c.downcast_ref::<BrickError>()
                        .is_some_and(|b| !matches!(b, BrickError::Io { .. }))
            });
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
