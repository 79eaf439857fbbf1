//! `seisocc attribute STORE.zarr envelope|phase|frequency|sweetness`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use seisocc::attributes::{compute, Attribute};

use super::progress::bytes_bar;
use seisocc::store::names;

#[derive(Clone, Copy, ValueEnum)]
pub enum AttributeArg {
    /// |z|, the reflection strength.
    Envelope,
    /// arg z, radians.
    Phase,
    /// dφ/dt / 2π, Hz.
    Frequency,
    /// envelope / √frequency (Hart's sweetness: bright, low-frequency sands).
    Sweetness,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc attribute survey.zarr sweetness
  seisocc attribute survey.zarr envelope --name env --json
  seisocc occlusion survey.zarr --input sweetness --radius 6 --name occ_sweetness

From the analytic signal of every trace (an FFT per trace, as scipy.signal.hilbert), stored as
a volume beside the amplitude with statistics, a histogram and LODs.")]
pub struct AttributeArgs {
    /// The store.
    pub store: PathBuf,
    /// Which attribute.
    #[arg(value_enum)]
    pub attribute: AttributeArg,
    /// The output volume (default: the attribute's name).
    #[arg(long)]
    pub name: Option<String>,
    /// The input volume.
    #[arg(long, default_value = names::AMPLITUDE)]
    pub input: String,
    /// Replace an existing output volume.
    #[arg(long)]
    pub overwrite: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: AttributeArgs) -> Result<()> {
    let attribute = match args.attribute {
        AttributeArg::Envelope => Attribute::Envelope,
        AttributeArg::Phase => Attribute::Phase,
        AttributeArg::Frequency => Attribute::Frequency,
        AttributeArg::Sweetness => Attribute::Sweetness,
    };
    let name = args.name.clone().unwrap_or_else(|| attribute.name().into());
    let store = bricks::Store::open_any(&args.store)?;
    let shape = store.volume(&args.input)?.levels()[0].shape;
    // Progress in bytes of f32 traces (a trace is all its samples).
    let trace_bytes = 4 * shape[2] as u64;
    let bar = bytes_bar(
        shape[0] as u64 * shape[1] as u64 * trace_bytes,
        attribute.name(),
    );
    let summary = compute(
        &args.store,
        attribute,
        &args.input,
        &name,
        args.overwrite,
        &|n| bar.inc(n * trace_bytes),
    )?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "{} of {} into '{}' ({}): {} traces in {:.2} s",
            attribute.name(),
            summary.input,
            summary.name,
            summary.unit,
            summary.traces,
            summary.seconds
        );
    }
    Ok(())
}
