//! `seisocc ingest SURVEY.sgy -o SURVEY.zarr`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use seisocc::ingest::{ingest, IngestOptions, Quantize};

use super::args::{CodecArgs, SegyReadArgs};
use super::progress::bytes_bar;

#[derive(Clone, Copy, ValueEnum)]
pub enum QuantizeArg {
    None,
    I16,
    I8,
}

impl QuantizeArg {
    pub fn quantize(self) -> Quantize {
        match self {
            QuantizeArg::None => Quantize::None,
            QuantizeArg::I16 => Quantize::I16,
            QuantizeArg::I8 => Quantize::I8,
        }
    }
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc ingest survey.sgy -o survey.zarr
  seisocc ingest survey.sgy -o survey.zarr --brick 128 --quantize i16 --memory 4GiB
  seisocc ingest survey.sgy -o survey.zarr --resume        continue an interrupted ingest")]
pub struct IngestArgs {
    /// The SEG-Y survey.
    pub survey: PathBuf,
    /// The store to write (a directory, NAME.zarr).
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub storage: StorageArgs,
    /// Memory budget for columns in flight (e.g. 512MiB, 4GiB).
    #[arg(long, default_value = "1GiB", value_parser = parse_size)]
    pub memory: u64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue an unfinished ingest into OUTPUT.
    #[arg(long)]
    pub resume: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// How a survey is read and stored: what decides a store's bytes (`ingest`, `plan ingest`).
#[derive(Args)]
pub struct StorageArgs {
    /// Brick edge in voxels: a power of two from 16 to 256.
    #[arg(long, default_value_t = 64)]
    pub brick: usize,
    /// Store samples as f32 (none) or quantised to 16 or 8 bits over the survey's range.
    #[arg(long, value_enum, default_value_t = QuantizeArg::None)]
    pub quantize: QuantizeArg,
    #[command(flatten)]
    pub codec: CodecArgs,
    #[command(flatten)]
    pub read: SegyReadArgs,
}

impl StorageArgs {
    /// The ingest options these ask for (the rest at their defaults).
    pub fn options(&self) -> IngestOptions {
        IngestOptions {
            read: self.read.read_options(),
            geometry: self.read.geometry_options(),
            brick: self.brick,
            quantize: self.quantize.quantize(),
            codec: self.codec.codec(),
            ..IngestOptions::default()
        }
    }
}

pub use seisocc::util::size::parse_size;

pub fn run(args: IngestArgs) -> Result<()> {
    super::args::local_only(
        &args.output,
        "ingest into object storage with `seisocc plan ingest` and `seisocc task run`",
    )?;
    let options = IngestOptions {
        memory: args.memory,
        resume: args.resume,
        ..args.storage.options()
    };
    let size = std::fs::metadata(&args.survey)
        .map(|m| m.len())
        .unwrap_or(0);
    let bar = bytes_bar(size, "ingesting");
    let start = std::time::Instant::now();
    let work = || ingest(&args.survey, &args.output, &options, &|n| bar.inc(n));
    let summary =
        super::run::with_threads(args.threads, work)?.map_err(super::run::IngestFailure)?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "wrote {}: {} levels of {}³ bricks, {} stored, {} empty; {} bytes ({:.2}× smaller than f32) in {:.1} s ({:.0} MB/s of SEG-Y)",
        summary.store, summary.levels, summary.brick, summary.bricks_stored, summary.bricks_empty, summary.store_bytes, summary.compression_ratio, secs, size as f64 / 1e6 / secs.max(1e-9)
    );
    if let Some(q) = summary.quantisation {
        eprintln!(
            "quantisation error against f32: max {:.6e}, rms {:.6e}",
            q.max_abs,
            q.rms()
        );
    }
    if let Some(c) = summary.resumed_at_column {
        eprintln!("resumed after column {c} of {}", summary.columns);
    }
    Ok(())
}
