//! `seisocc export STORE.zarr --format vdb|segy|raw -o OUT`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use seisocc::export::vdb::Compression;
use seisocc::export::{ExportJob, ExportPlan, ExportSummary, Format};
use seisocc::store::region::RegionSpec;

use super::progress::count_bar;

#[derive(Clone, Copy, ValueEnum)]
pub enum FormatArg {
    /// OpenVDB (FloatGrids, one per array), for Houdini, Blender and OpenVDB's tools.
    Vdb,
    /// SEG-Y with the source's headers (one array), for OpendTect, Petrel and segyio.
    Segy,
    /// Little-endian f32 in C order with a JSON sidecar (one array).
    Raw,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum CompressionArg {
    /// Active values only, uncompressed.
    None,
    /// Active values, zlib per node (OpenVDB's ZIP).
    Zlib,
    /// Active values, Blosc (byte shuffle + LZ4) per node, as OpenVDB writes by default.
    Blosc,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc export survey.zarr --format vdb -o survey.vdb
  seisocc export survey.zarr --format vdb -o part.vdb --arrays amplitude,occlusion,visibility --region 1200:1300,,500:1500
  seisocc export survey.zarr --format vdb -o preview.vdb --level 2 --compression blosc --half
  seisocc export survey.zarr --format segy -o occlusion.sgy --arrays occlusion
  seisocc export survey.zarr --format segy -o amplitude.sgy --ibm
  seisocc export survey.zarr --format raw -o cube.raw --json

Arrays: any stored volume (amplitude, occlusion, an attribute), and visibility[:OCCLUSION], the
mapped intensity M(S) an occlusion volume was computed from (its recorded range and mapping).
VDB index (i, j, k) is (inline, crossline, sample) of the level; its transform places voxels at
the survey's world coordinates, z the sample axis in its unit (ms for time).")]
pub struct ExportArgs {
    /// The store (written by `seisocc ingest` or `import-raw`): a path or s3://BUCKET/PREFIX.
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: super::args::RemoteArgs,
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The file to write (written under a temporary name, renamed when complete).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Arrays to export, comma-separated (default: amplitude; for VDB also occlusion if stored).
    #[arg(long, value_delimiter = ',')]
    pub arrays: Option<Vec<String>>,
    /// The LOD level (0: full resolution).
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// Only this subvolume, in survey units: inlines, crosslines, time or depth (inclusive).
    #[arg(long, value_name = "IL0:IL1,XL0:XL1,T0:T1", allow_hyphen_values = true)]
    pub region: Option<RegionSpec>,
    /// VDB: how node values are stored.
    #[arg(long, value_enum, default_value = "zlib")]
    pub compression: CompressionArg,
    /// VDB: store 16-bit half floats (the error introduced is reported).
    #[arg(long)]
    pub half: bool,
    /// SEG-Y: IBM floats (format 1) instead of IEEE (format 5).
    #[arg(long)]
    pub ibm: bool,
    /// Replace an existing output.
    #[arg(long)]
    pub overwrite: bool,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: ExportArgs) -> Result<()> {
    // Kept until the export is written: a remote store's working copy.
    let target = args.remote.open(&args.store)?;
    let job = ExportJob {
        store: target.path().to_path_buf(),
        output: args.output.clone(),
        format: match args.format {
            FormatArg::Vdb => Format::Vdb,
            FormatArg::Segy => Format::Segy,
            FormatArg::Raw => Format::Raw,
        },
        arrays: args.arrays.clone(),
        level: args.level,
        region: args.region,
        compression: match args.compression {
            CompressionArg::None => Compression::None,
            CompressionArg::Zlib => Compression::Zlib,
            CompressionArg::Blosc => Compression::Blosc,
        },
        half: args.half,
        ibm: args.ibm,
        overwrite: args.overwrite,
    };
    let summary = super::run::with_threads(args.threads, || -> Result<ExportSummary> {
        let prepared = ExportPlan::new(job)?;
        let bar = count_bar(prepared.work(), "exporting");
        let summary = prepared.run(&|n| bar.inc(n))?;
        bar.finish_and_clear();
        Ok(summary)
    })??;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    eprintln!(
        "wrote {} ({}, {} bytes): {} at level {}, {} voxels in {:.2} s ({:.0} MB/s)",
        summary.output,
        format!("{:?}", summary.format).to_lowercase(),
        summary.bytes,
        summary.arrays.join(", "),
        summary.level,
        summary.region.shape().iter().product::<usize>(),
        summary.seconds,
        summary.mb_per_s
    );
    for g in summary.grids.iter().flatten() {
        let half = match (g.half_max_abs_error, g.half_max_rel_error) {
            (Some(a), Some(r)) => format!("; half floats: max error {a:.3e} (relative {r:.3e})"),
            _ => String::new(),
        };
        eprintln!(
            "  grid {}: {} active voxels, {} leaves, {} tiles, values {} to {}{half}",
            g.name,
            g.census.active_voxels,
            g.census.leaves,
            g.census.tiles,
            g.census.min,
            g.census.max
        );
    }
    if let Some(s) = &summary.segy {
        eprintln!(
            "  {} traces of {} samples, format {}, {} headers, {}-sorted",
            s.traces, s.samples, s.format, s.headers, s.sorting
        );
    }
    if let Some(side) = &summary.sidecar {
        eprintln!("  sidecar {side}");
    }
    Ok(())
}
