//! `seisocc import-raw FILE.raw --dims NI,NJ,NK -o STORE.zarr`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};

use seisocc::ingest::raw::{import_raw, RawImport, RawType};

use super::args::CodecArgs;
use super::progress::count_bar;
use super::run::BadInput;

#[derive(Clone, Copy, ValueEnum)]
pub enum TypeArg {
    F32,
    U8,
    I16,
    U16,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc import-raw cube.raw -o cube.zarr                      dims and geometry from cube.raw.json
  seisocc import-raw volume.raw --dims 512,512,256 --dtype u8 -o volume.zarr
  seisocc import-raw volume.raw --dims 512,512,256 --subvolume 100:299,,0:127 -o part.zarr
  seisocc import-raw cube.raw -o cube.zarr --resume             continue an interrupted import

The file is samples in C order (inline, crossline, sample; the sample fastest), no header.")]
pub struct ImportRawArgs {
    /// The RAW file.
    pub raw: PathBuf,
    /// The store to create.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Dimensions (inlines, crosslines, samples); default: the sidecar FILE.json's.
    #[arg(long, value_name = "NI,NJ,NK", value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Sample type (default: the sidecar's, else f32).
    #[arg(long, value_enum)]
    pub dtype: Option<TypeArg>,
    /// Big-endian samples (default: little-endian, or the sidecar's).
    #[arg(long)]
    pub big_endian: bool,
    /// Import only these index ranges (inclusive; empty: the whole axis).
    #[arg(long, value_name = "I0:I1,J0:J1,K0:K1")]
    pub subvolume: Option<String>,
    /// Voxel spacing along inline, crossline and sample (without a sidecar).
    #[arg(long, value_name = "DX,DY,DZ", value_delimiter = ',', default_values_t = [1.0, 1.0, 1.0])]
    pub spacing: Vec<f64>,
    /// Brick size (a power of two, 16 to 256).
    #[arg(long, default_value_t = 64)]
    pub brick: usize,
    #[command(flatten)]
    pub codec: CodecArgs,
    /// Continue an import that was stopped (same file and options): the brick columns it
    /// finished are kept.
    #[arg(long)]
    pub resume: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn subvolume(text: &str) -> Result<[Option<(usize, usize)>; 3], BadInput> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() > 3 {
        return Err(BadInput(format!(
            "--subvolume '{text}': at most three ranges I0:I1,J0:J1,K0:K1"
        )));
    }
    let mut out = [None; 3];
    for (a, p) in parts.iter().enumerate() {
        let p = p.trim();
        if p.is_empty() || p == ":" {
            continue;
        }
        let (lo, hi) = p
            .split_once(':')
            .ok_or_else(|| BadInput(format!("--subvolume '{p}': expected FIRST:LAST")))?;
        let n = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| BadInput(format!("--subvolume '{p}': '{s}' is not an index")))
        };
        out[a] = Some((n(lo)?, n(hi)?));
    }
    Ok(out)
}

pub fn run(args: ImportRawArgs) -> Result<()> {
    super::args::local_only(
        &args.output,
        "import to disk, then use plans on object storage",
    )?;
    if args.dims.as_ref().is_some_and(|d| d.len() != 3) {
        bail!(BadInput("--dims: expected three sizes NI,NJ,NK".into()));
    }
    if args.spacing.len() != 3 {
        bail!(BadInput(
            "--spacing: expected three spacings DX,DY,DZ".into()
        ));
    }
    if args.spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        bail!(BadInput("--spacing: each spacing must be positive".into()));
    }
    let job = RawImport {
        raw: args.raw.clone(),
        out: args.output.clone(),
        dims: args.dims.as_ref().map(|d| [d[0], d[1], d[2]]),
        dtype: args.dtype.map(|t| match t {
            TypeArg::F32 => RawType::F32,
            TypeArg::U8 => RawType::U8,
            TypeArg::I16 => RawType::I16,
            TypeArg::U16 => RawType::U16,
        }),
        big_endian: args.big_endian,
        subvolume: match &args.subvolume {
            Some(s) => subvolume(s)?,
            None => [None; 3],
        },
        spacing: [args.spacing[0], args.spacing[1], args.spacing[2]],
        brick: args.brick,
        codec: args.codec.codec(),
        resume: args.resume,
    };
    let total = std::fs::metadata(&args.raw)
        .map(|m| m.len() / 4)
        .unwrap_or(0);
    let bar = count_bar(total, "importing");
    let summary = import_raw(&job, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "wrote {}: {:?} of {:?} ({} levels; {} bricks stored, {} empty)",
            summary.store,
            summary.subvolume,
            summary.dims,
            summary.levels,
            summary.bricks_stored,
            summary.bricks_empty
        );
    }
    Ok(())
}
