//! Command-line parsing and dispatch. Each subcommand lives in its own file; all of them turn
//! options into library calls and print what comes back.

mod args;
mod attribute;
mod demo;
mod export;
mod gpu_info;
mod import_raw;
mod info;
mod ingest;
mod occlusion;
mod progress;
mod render;
mod select_mapping;
mod spectrum;
mod synth;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use bricks::BrickError;
use seisocc::attributes::AttributeError;
use seisocc::export::ExportError;
use seisocc::ingest::raw::ImportError;
use seisocc::ingest::IngestError;
use seisocc::occlusion::volume::OcclusionError;
use seisocc::render::RenderError;
use seisocc::segy::SegyError;
use seisocc::spectrum::SpectrumError;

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
  seisocc info survey.zarr                       what a store holds
  seisocc occlusion survey.zarr --radius 8      the occlusion attribute, brick by brick
  seisocc spectrum survey.zarr -o spectrum.png   the occlusion spectrum (2D histogram) as an image
  seisocc export survey.zarr --format vdb -o survey.vdb    amplitude and occlusion for OpenVDB tools
  seisocc attribute survey.zarr sweetness                  envelope / √frequency, stored beside the amplitude
  seisocc select-mapping survey.zarr --radius 6 --interval 0.45:0.7    the mapping that separates best
  seisocc render survey.zarr --tf tf.json -o view.png      a raycast view, classified by the TF
  seisocc slice survey.zarr --inline 1250 -o il.png        one slice, reading only its bricks";

#[derive(Subcommand)]
enum Command {
    /// Describe a SEG-Y file (headers, geometry, world corners, amplitude statistics) or a store.
    Info(info::InfoArgs),
    /// Convert a SEG-Y survey into a brick store (Zarr v3: zstd bricks, LODs, statistics).
    Ingest(ingest::IngestArgs),
    /// Write a synthetic survey (channel, spheres or layers) as SEG-Y.
    Synth(synth::SynthArgs),
    /// Compute the occlusion attribute of a store, brick by brick (written to the same store).
    Occlusion(occlusion::OcclusionArgs),
    /// Draw the occlusion spectrum: the 2D histogram of (intensity, occlusion) of a store.
    Spectrum(spectrum::SpectrumArgs),
    /// Export stored arrays as OpenVDB, SEG-Y or RAW, for cross-checking in other tools.
    Export(export::ExportArgs),
    /// Import a RAW volume (C order, no header) into a store, or a subvolume of it.
    ImportRaw(import_raw::ImportRawArgs),
    /// Compute a seismic attribute (envelope, phase, frequency, sweetness) into the store.
    Attribute(attribute::AttributeArgs),
    /// Choose the visibility mapping for an intensity interval (local histograms, k-means).
    SelectMapping(select_mapping::SelectMappingArgs),
    /// Raycast a view of a store with a transfer function (1D, or 2D over occlusion).
    Render(render::RenderArgs),
    /// Draw one inline, crossline or time slice of a stored volume.
    Slice(render::SliceArgs),
    /// List the GPU adapters, their limits and features.
    GpuInfo(gpu_info::GpuInfoArgs),
    /// Run the whole pipeline on a built-in synthetic survey.
    Demo(demo::DemoArgs),
}

/// Runs `work` on `threads` worker threads (default: rayon's pool, one per core).
pub fn with_threads<T>(threads: Option<usize>, work: impl FnOnce() -> T + Send) -> anyhow::Result<T>
where
    T: Send,
{
    use anyhow::Context;
    Ok(match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .context("cannot start worker threads")?
            .install(work),
        None => work(),
    })
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Spectrum(a) => spectrum::run(a),
        Command::Occlusion(a) => occlusion::run(a),
        Command::Export(a) => export::run(a),
        Command::GpuInfo(a) => gpu_info::run(a),
        Command::ImportRaw(a) => import_raw::run(a),
        Command::Render(a) => render::run(a),
        Command::Attribute(a) => attribute::run(a),
        Command::Slice(a) => render::run_slice(a),
        Command::SelectMapping(a) => select_mapping::run(a),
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
                    || c.downcast_ref::<OcclusionError>()
                        .is_some_and(OcclusionError::is_bad_input)
                    || c.downcast_ref::<occlusion::BadInput>().is_some()
                    || c.downcast_ref::<ExportError>()
                        .is_some_and(ExportError::is_bad_input)
                    || c.downcast_ref::<ImportError>()
                        .is_some_and(ImportError::is_bad_input)
                    || c.downcast_ref::<import_raw::BadInput>().is_some()
                    || c.downcast_ref::<AttributeError>()
                        .is_some_and(AttributeError::is_bad_input)
                    || c.downcast_ref::<RenderError>()
                        .is_some_and(RenderError::is_bad_input)
                    || c.downcast_ref::<seisocc::adaptive::AdaptiveError>()
                        .is_some_and(|e| e.is_bad_input())
                    || c.downcast_ref::<SpectrumError>()
                        .is_some_and(SpectrumError::is_bad_input)
                    || c.downcast_ref::<BrickError>()
                        .is_some_and(|b| !matches!(b, BrickError::Io { .. }))
            });
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
