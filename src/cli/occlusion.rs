//! `seisocc occlusion SURVEY.zarr --radius R …`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};

use seisocc::occlusion::{run as compute, Device, Job};
use seisocc::occlusion::{JobRequest, KernelKind, MaskKind, RequestError};
use seisocc::store::region::RegionSpec;

use super::args::{parse_interval, BoundaryArg, CodecArgs};
use super::ingest::parse_size;
use super::progress::count_bar;
use super::run::BadInput;
use seisocc::store::names;

#[derive(Clone, Copy, ValueEnum)]
pub enum MaskArg {
    /// The thesis's (2r+1)³ cube (anisotropic with --radii).
    Box,
    /// An ellipsoid with --radii (or --radius): flatter masks suit layered strata.
    Ellipsoid,
    /// The exact sphere of --radius (Correa & Ma).
    Sphere,
    /// Gaussian weights of --sigma, truncated at --radius on each axis.
    Gauss,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum AlgorithmArg {
    /// The fastest exact kernel for the mask.
    Auto,
    /// f64 over every mask voxel: the reference.
    Brute,
    /// The thesis's cached sweep (box masks).
    Cached,
    /// The fastest exact kernel for the mask (separable running sums or column prefix sums).
    Fast,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DeviceArg {
    /// The CPU, every thread.
    Cpu,
    /// A GPU (every mask by its fast kernel; boxes also by --algorithm cached), a software
    /// adapter such as lavapipe included.
    Gpu,
    /// A hardware GPU when there is one and it computes the request, else the CPU.
    Auto,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc occlusion survey.zarr --radius 8
  seisocc occlusion survey.zarr --mask ellipsoid --radii 12,12,4 --mapping seismic-ramp:0.05,0.3
  seisocc occlusion survey.zarr --radius 16 --level 2 --name occlusion_preview
  seisocc occlusion survey.zarr --radius 6 --region 1200:1300,2000:2200,800:1600 --json
  seisocc occlusion survey.zarr --mask gauss --sigma 3 --radius 9 --boundary normalized
  seisocc occlusion survey.zarr --radius 10 --device gpu --vram 512MiB
  seisocc occlusion survey.zarr --radius 10 --device gpu --algorithm cached   # the thesis's kernel
  seisocc occlusion survey.zarr --mask sphere --radius 8 --device gpu
  seisocc occlusion survey.zarr --mask sphere --radius 8 --range-sigma 0.1   # edge-preserving

Mappings: linear, truncated:T0,T1, distance:SIGMA, opacity:TF.json, seismic-ramp:C,S[,M],
lut:FILE.csv (intensities normalised to 0..1 by --range, default the 0.1/99.9 percentiles), and
auto: the winner of `seisocc select-mapping` for --auto-interval (default 0:1) at this radius.")]
pub struct OcclusionArgs {
    /// The store (from `seisocc ingest`).
    pub store: PathBuf,
    /// Mask radius in voxels (all three axes).
    #[arg(long, short = 'r')]
    pub radius: Option<usize>,
    /// Per-axis radii RX,RY,RZ (inline, crossline, sample).
    #[arg(long, value_parser = parse_radii)]
    pub radii: Option<[usize; 3]>,
    #[arg(long, value_enum, default_value_t = MaskArg::Box)]
    pub mask: MaskArg,
    /// Gaussian σ in voxels (--mask gauss; default radius / 3).
    #[arg(long)]
    pub sigma: Option<f64>,
    /// Edge-preserving (bilateral) occlusion: each neighbour also weighted by
    /// e^(−ΔS²/2σr²), ΔS its normalised intensity's distance from the centre's (e.g. 0.1).
    #[arg(long, alias = "bilateral", value_name = "SIGMA_R")]
    pub range_sigma: Option<f64>,
    /// With --range-sigma: the fast kernel's intensity levels B (default 1/(0.35·σr) + 1, at
    /// least 4), or for the CPU's histogram kernel on boxes its B-splines (default
    /// 1/(0.6·σr) + 3, rounded up to a multiple of 8); error about (1/(B·σr))^4, see
    /// bench/RESULTS.md.
    #[arg(long, value_name = "B")]
    pub range_levels: Option<usize>,
    /// The visibility mapping (see below).
    #[arg(long, default_value = "linear")]
    pub mapping: String,
    /// With --mapping auto: the intensity interval of interest, normalised LO:HI.
    #[arg(long, value_parser = parse_interval, default_value = "0:1")]
    pub auto_interval: (f64, f64),
    #[arg(long, value_enum, default_value_t = BoundaryArg::Zero)]
    pub boundary: BoundaryArg,
    #[arg(long, value_enum, default_value_t = AlgorithmArg::Auto)]
    pub algorithm: AlgorithmArg,
    /// Where to compute (`seisocc gpu-info` lists the adapters).
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub device: DeviceArg,
    /// With a GPU: the bytes its buffers may hold at once, over every tile in flight (tiles
    /// are split to fit; default 1 GiB, or less where the adapter's storage binding limit is
    /// small: three bindings, 384 MiB on lavapipe).
    #[arg(long, value_parser = parse_size)]
    pub vram: Option<u64>,
    /// Only the bricks of IL0:IL1,XL0:XL1,T0:T1 (survey units; parts may be empty).
    #[arg(long, value_name = "IL0:IL1,XL0:XL1,T0:T1", allow_hyphen_values = true)]
    pub region: Option<RegionSpec>,
    /// Amplitude range LO:HI mapped to 0..1 (default: the 0.1 and 99.9 percentiles).
    #[arg(long, value_parser = parse_range, allow_hyphen_values = true)]
    pub range: Option<(f64, f64)>,
    /// Compute on LOD level K, with the radius scaled by 2^-K (a fast preview).
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// The input volume.
    #[arg(long, default_value = names::AMPLITUDE)]
    pub input: String,
    /// The output volume.
    #[arg(long, default_value = names::OCCLUSION)]
    pub name: String,
    /// Replace an existing output volume of that name.
    #[arg(long)]
    pub overwrite: bool,
    /// Take over the output's lock when a writer that was killed left it (never one whose
    /// process still runs).
    #[arg(long)]
    pub break_lock: bool,
    /// Continue the output a killed run with the same parameters left: its finished columns
    /// are kept, the rest computed (the bytes of an uninterrupted run).
    #[arg(long)]
    pub resume: bool,
    /// Memory budget (tiles in flight and the brick cache).
    #[arg(long, default_value = "1GiB", value_parser = parse_size)]
    pub memory: u64,
    #[command(flatten)]
    pub codec: CodecArgs,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_radii(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<usize> = s
        .split(',')
        .map(|p| p.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{s}' is not RX,RY,RZ (three whole numbers of voxels)"))?;
    <[usize; 3]>::try_from(v).map_err(|_| format!("'{s}': give three radii RX,RY,RZ"))
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = s
        .split_once(':')
        .ok_or_else(|| format!("'{s}' is not LO:HI"))?;
    let lo: f64 = lo
        .trim()
        .parse()
        .map_err(|_| format!("'{lo}' is not a number"))?;
    let hi: f64 = hi
        .trim()
        .parse()
        .map_err(|_| format!("'{hi}' is not a number"))?;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(format!("'{s}': need finite LO < HI"));
    }
    Ok((lo, hi))
}

/// The job an invocation asks for (checked by the library's request, each refusal naming
/// its flag).
pub fn job(args: &OcclusionArgs) -> Result<Job> {
    let bad = |e: RequestError| BadInput(format!("--{}: {}", e.field, e.message));
    let request = request(args)?;
    let mut job = request.job().map_err(bad)?;
    job.region = args.region;
    job.codec = args.codec.codec();
    job.vram = args.vram.map(seisocc::gpu::VramBudget);
    Ok(job)
}

/// What the options ask for, `--mapping auto` resolved (by the selection it runs).
pub fn request(args: &OcclusionArgs) -> Result<JobRequest> {
    let bad = |e: RequestError| BadInput(format!("--{}: {}", e.field, e.message));
    let mut request = JobRequest {
        radius: args.radius,
        radii: args.radii,
        mask: match args.mask {
            MaskArg::Box => MaskKind::Box,
            MaskArg::Ellipsoid => MaskKind::Ellipsoid,
            MaskArg::Sphere => MaskKind::Sphere,
            MaskArg::Gauss => MaskKind::Gauss,
        },
        sigma: args.sigma,
        range_sigma: args.range_sigma,
        range_levels: args.range_levels,
        mapping: args.mapping.clone(),
        auto_interval: Some([args.auto_interval.0, args.auto_interval.1]),
        boundary: args.boundary.into(),
        algorithm: match args.algorithm {
            AlgorithmArg::Auto => KernelKind::Auto,
            AlgorithmArg::Brute => KernelKind::Brute,
            AlgorithmArg::Cached => KernelKind::Cached,
            AlgorithmArg::Fast => KernelKind::Fast,
        },
        device: match args.device {
            DeviceArg::Cpu => Device::Cpu,
            DeviceArg::Gpu => Device::Gpu,
            DeviceArg::Auto => Device::Auto,
        },
        region: None,
        range: args.range.map(|(lo, hi)| [lo, hi]),
        level: args.level,
        input: args.input.clone(),
        name: args.name.clone(),
        overwrite: args.overwrite,
        break_lock: args.break_lock,
        resume: args.resume,
        memory: args.memory,
    };
    if request.mapping == "auto" {
        if args.range.is_some() {
            bail!(BadInput(
                "--mapping auto normalises by the stored percentiles: drop --range".into()
            ));
        }
        // The selection's box at the level, as the occlusion's mask is scaled.
        let r = request.radii().map_err(bad)?.into_iter().max().unwrap_or(0);
        let r = (r as f64 / (1u64 << args.level) as f64).round() as usize;
        let opts = super::select_mapping::options(r, args.auto_interval, &args.input, args.level);
        let sel = seisocc::adaptive::select(&args.store, &opts)?;
        if !args.json {
            super::select_mapping::print_ranking(&sel);
            eprintln!("--mapping auto: {}", sel.winner);
        }
        request.mapping = sel.winner;
    }
    Ok(request)
}

pub fn run(args: OcclusionArgs) -> Result<()> {
    super::args::local_only(
        &args.store,
        "on object storage, write through a plan (`seisocc plan …`, `seisocc task run`)",
    )?;
    let job = job(&args)?;
    let total = bricks::Store::open_any(&args.store)
        .and_then(|s| s.volume(&args.input))
        .ok()
        .and_then(|v| {
            v.levels()
                .get(args.level)
                .map(|g| g.shape.iter().product::<usize>() as u64)
        })
        .unwrap_or(0);
    let bar = count_bar(total, "occlusion");
    let work = || compute(&args.store, &job, &|n| bar.inc(n));
    let summary = super::run::with_threads(args.threads, work)??;
    bar.finish_and_clear();
    if let Some(owner) = &summary.took_over_lock {
        eprintln!("took over the stale lock of {owner}");
    }
    if let Some(c) = summary.resumed_at_column {
        eprintln!("resumed after column {c} of {}", summary.columns);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    eprintln!(
        "wrote {}/{} (level {}): {} mask, radii {:?}, {} mapping, {} boundary, {} kernel on {}; {} columns, {:.1} Mvoxels in {:.2} s ({:.1} Mvoxel/s); {} invalid voxels (left NaN); {:.2} voxels read per voxel",
        summary.store, summary.name, summary.level, serde_json::to_value(summary.mask.shape).ok().and_then(|v| v["kind"].as_str().map(String::from)).unwrap_or_default(), summary.radii, summary.mapping, serde_json::to_value(summary.boundary).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(), summary.algorithm, summary.device, summary.columns, summary.voxels as f64 / 1e6, summary.seconds, summary.voxels as f64 / 1e6 / summary.seconds.max(1e-9), summary.invalid_voxels, summary.read_per_output
    );
    Ok(())
}
