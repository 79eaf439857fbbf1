//! `seisocc spectrum STORE.zarr -o spectrum.png [--csv FILE]`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use seisocc::spectrum::{self, Plan, Spectrum, SpectrumOptions};
use seisocc::store::region::RegionSpec;

use super::progress::bytes_bar;
use seisocc::store::names;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc spectrum survey.zarr -o spectrum.png
  seisocc spectrum survey.zarr -o spectrum.png --csv spectrum.csv --bins 128
  seisocc spectrum survey.zarr -o part.png --region 1200:1300,,500:1500 --json

The image shows log10(1 + count) per bin; the CSV has one row per bin, zeros included.")]
pub struct SpectrumArgs {
    /// The store, holding an occlusion volume (written by `seisocc occlusion`): a path or
    /// s3://BUCKET/PREFIX.
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: super::args::RemoteArgs,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the counts as CSV (one row per bin).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Bins along each axis (1 to 4096).
    #[arg(long, default_value_t = 256)]
    pub bins: usize,
    /// Only this subvolume, in survey units: inlines, crosslines, time or depth (inclusive).
    #[arg(long, value_name = "IL0:IL1,XL0:XL1,T0:T1", allow_hyphen_values = true)]
    pub region: Option<RegionSpec>,
    /// The occlusion volume to read.
    #[arg(long, default_value = names::OCCLUSION)]
    pub name: String,
    /// The level to read (default: the level the occlusion was computed at).
    #[arg(long)]
    pub level: Option<usize>,
    /// Print the summary as JSON (without the counts: see --csv).
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Summary<'a> {
    #[serde(flatten)]
    spectrum: &'a Spectrum,
    png: String,
    csv: Option<String>,
}

pub fn run(args: SpectrumArgs) -> Result<()> {
    let target = args.remote.open(&args.store)?;
    let store = seisocc::store::open::open_complete(target.path())?;
    let region = match &args.region {
        Some(spec) => Some(spectrum::resolve_region(&store, &args.name, spec)?),
        None => None,
    };
    let options = SpectrumOptions {
        bins: args.bins,
        region,
        name: args.name.clone(),
        level: args.level,
    };
    let plan = Plan::new(&store, &options)?;
    let bar = bytes_bar(plan.bytes(), "counting");
    let result = plan.run(&|n| bar.inc(n))?;
    bar.finish_and_clear();
    spectrum::render_png(&result, &args.output)?;
    if let Some(csv) = &args.csv {
        spectrum::write_csv(&result, csv)?;
    }
    if args.json {
        let summary = Summary {
            spectrum: &result,
            png: args.output.display().to_string(),
            csv: args.csv.as_ref().map(|p| p.display().to_string()),
        };
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    eprintln!(
        "counted {} voxels at level {} into {}×{} bins ({} invalid skipped; {} bricks read, {} not stored)",
        result.voxels,
        result.level,
        result.bins,
        result.bins,
        result.skipped_invalid,
        result.bricks_read,
        result.bricks_missing
    );
    eprintln!("wrote {}", args.output.display());
    if let Some(csv) = &args.csv {
        eprintln!("wrote {}", csv.display());
    }
    Ok(())
}
