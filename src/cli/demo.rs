//! `seisocc demo`: the whole pipeline on a built-in synthetic survey. For now: synthesise a
//! `channel` survey as SEG-Y, report it as `info` does, and ingest it into a brick store; later
//! stages join as they land.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use seisocc::info::{survey_info, InfoOptions};
use seisocc::ingest::{ingest, IngestOptions};
use seisocc::segy::{Endian, SampleFormat};
use seisocc::synth::{write_survey, SynthKind, SynthSpec};

use super::progress::bytes_bar;
use super::synth::parse_dims;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc demo
  seisocc demo --dims 256,256,512 --dir /tmp/demo")]
pub struct DemoArgs {
    /// Folder for the demo's files.
    #[arg(long, default_value = "seisocc-demo")]
    pub dir: PathBuf,
    /// Size of the synthetic survey.
    #[arg(long, default_value = "128,128,256", value_name = "IL,XL,NS", value_parser = parse_dims)]
    pub dims: [usize; 3],
}

pub fn run(args: DemoArgs) -> Result<()> {
    std::fs::create_dir_all(&args.dir)
        .with_context(|| format!("cannot create {}", args.dir.display()))?;
    let survey = args.dir.join("channel.sgy");
    let spec = SynthSpec {
        kind: SynthKind::Channel,
        dims: args.dims,
        seed: 1,
        format: SampleFormat::Ibm32,
        endian: Endian::Big,
    };
    let [ni, nx, ns] = args.dims;
    eprintln!(
        "[1/2] synthesising a {ni} × {nx} × {ns} meandering-channel survey (IBM floats) -> {}",
        survey.display()
    );
    let bar = bytes_bar(ni as u64 * nx as u64 * (240 + 4 * ns as u64), "writing");
    write_survey(&survey, &spec, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    eprintln!("[2/3] reading it back: headers, geometry, statistics");
    let bar = bytes_bar(std::fs::metadata(&survey)?.len(), "scanning");
    let report = survey_info(&survey, &InfoOptions::default(), &|n| bar.inc(n))?;
    bar.finish_and_clear();
    print!("{}", report.render());
    let store = args.dir.join("channel.zarr");
    if store.exists() {
        std::fs::remove_dir_all(&store)
            .with_context(|| format!("cannot replace {}", store.display()))?;
    }
    eprintln!(
        "[3/3] ingesting it into a brick store (64³ zstd bricks, LODs, statistics) -> {}",
        store.display()
    );
    let bar = bytes_bar(std::fs::metadata(&survey)?.len(), "ingesting");
    let summary = ingest(&survey, &store, &IngestOptions::default(), &|n| bar.inc(n))
        .map_err(super::IngestFailure)?;
    bar.finish_and_clear();
    println!(
        "\nStore {}: {} levels, {} bricks stored, {} empty, {} bytes ({:.2}× smaller than f32)",
        summary.store,
        summary.levels,
        summary.bricks_stored,
        summary.bricks_empty,
        summary.store_bytes,
        summary.compression_ratio
    );
    Ok(())
}
