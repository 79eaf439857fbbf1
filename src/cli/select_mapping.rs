//! `seisocc select-mapping STORE.zarr --radius R [--interval LO:HI]`: the adaptive choice of
//! the visibility mapping, ranked, with thumbnails of every candidate's spectrum.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use seisocc::adaptive::{select, write_thumbnails, SelectOptions, Selection};
use seisocc::store::names;

use super::args::{parse_interval, BoundaryArg};

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc select-mapping survey.zarr --radius 6
  seisocc select-mapping survey.zarr --radius 6 --interval 0.45:0.7 --k 3 --json
  seisocc occlusion survey.zarr --radius 6 --mapping auto --auto-interval 0.45:0.7

Samples voxels whose normalised intensity (0.1..99.9 percentiles → 0..1) lies in the interval,
takes each one's local histogram once, and rates every candidate mapping (linear, truncated to
the interval, the seismic-ramp families c1..c8 and s1..s7) by the variance of the occlusion of
its spectrum's k-means centres. The winner is what `seisocc occlusion --mapping auto` uses.")]
pub struct SelectMappingArgs {
    /// The store.
    pub store: PathBuf,
    /// The box neighbourhood's radius (voxels), as `seisocc occlusion --radius`.
    #[arg(long, default_value_t = 4)]
    pub radius: usize,
    /// The intensity interval of interest, normalised: LO:HI in [0, 1].
    #[arg(long, value_parser = parse_interval, default_value = "0:1")]
    pub interval: (f64, f64),
    /// Bins of the local histograms over [0, 1].
    #[arg(long, default_value_t = 64)]
    pub bins: usize,
    /// Clusters per spectrum.
    #[arg(long, default_value_t = 4)]
    pub k: usize,
    /// Voxels sampled from the interval.
    #[arg(long, default_value_t = 20_000)]
    pub sample: usize,
    /// The seed of the sampling and of k-means.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The weight of intensity beside occlusion in k-means (0: along occlusion alone).
    #[arg(long, default_value_t = 0.0)]
    pub intensity_weight: f64,
    /// Average over the valid neighbours (normalized, the default) or over the full box with
    /// zeros outside (zero: the survey's faces then darken).
    #[arg(long, value_enum, default_value_t = BoundaryArg::Normalized)]
    pub boundary: BoundaryArg,
    /// The input volume.
    #[arg(long, default_value = names::AMPLITUDE)]
    pub input: String,
    /// The level of detail to select on.
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// Where the thumbnails go (default: STORE's name with `.mappings`, beside it).
    #[arg(long)]
    pub thumbnails: Option<PathBuf>,
    /// Print the ranking as JSON (`ranking`, best first, and `winner`).
    #[arg(long)]
    pub json: bool,
}

/// The selection's options from the common arguments.
pub fn options(radius: usize, interval: (f64, f64), input: &str, level: usize) -> SelectOptions {
    SelectOptions {
        input: input.into(),
        level,
        radius,
        interval,
        ..SelectOptions::default()
    }
}

fn default_thumbnails(store: &std::path::Path) -> PathBuf {
    let stem = store
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    store.with_file_name(format!("{stem}.mappings"))
}

/// Prints a selection's ranking as a table on stderr.
pub fn print_ranking(sel: &Selection) {
    eprintln!(
        "{} voxels sampled in the interval {}:{} (radius {}, {} bins, k = {}), {} bricks read, {:.2} s",
        sel.samples,
        sel.options.interval.0,
        sel.options.interval.1,
        sel.options.radius,
        sel.options.bins,
        sel.options.k,
        sel.bricks_read,
        sel.seconds
    );
    eprintln!(
        "{:>4}  {:<26} {:<18} {:>10}  centres' occlusion",
        "rank", "mapping", "family", "score"
    );
    for r in &sel.ranking {
        let centres: Vec<String> = r
            .clusters
            .centres
            .iter()
            .map(|c| format!("{:.3}", c[1]))
            .collect();
        eprintln!(
            "{:>4}  {:<26} {:<18} {:>10.6}  {}",
            r.rank,
            r.mapping,
            r.family,
            r.score,
            centres.join(" ")
        );
    }
}

pub fn run(args: SelectMappingArgs) -> Result<()> {
    super::args::local_only(
        &args.store,
        "copy the store to disk, or read it with info, slice, render, spectrum or export",
    )?;
    let opts = SelectOptions {
        bins: args.bins,
        k: args.k,
        sample: args.sample,
        seed: args.seed,
        intensity_weight: args.intensity_weight,
        boundary: args.boundary.into(),
        ..options(args.radius, args.interval, &args.input, args.level)
    };
    let sel = select(&args.store, &opts)?;
    let dir = args
        .thumbnails
        .clone()
        .unwrap_or_else(|| default_thumbnails(&args.store));
    let files = write_thumbnails(&sel, &dir)?;
    if args.json {
        let mut v = serde_json::to_value(&sel)?;
        v["thumbnails"] = serde_json::json!(files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>());
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_ranking(&sel);
        eprintln!("winner: {}", sel.winner);
        eprintln!("thumbnails in {}", dir.display());
    }
    Ok(())
}
