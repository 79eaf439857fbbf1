//! Command-line parsing and dispatch. Each subcommand lives in its own file; all of them turn
//! options into library calls and print what comes back.

mod args;
mod attribute;
mod check;
mod demo;
mod export;
mod gpu_info;
mod import_raw;
mod info;
mod ingest;
mod occlusion;
mod plan;
mod progress;
mod render;
mod run;
mod select_mapping;
mod serve;
mod spectrum;
mod synth;
mod task;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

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
  seisocc plan ingest survey.sgy -o survey.zarr --task-columns 8    an ingest in tasks (array jobs)
  seisocc info survey.zarr                       what a store holds
  seisocc check survey.zarr                      verify every checksum in a store
  seisocc occlusion survey.zarr --radius 8      the occlusion attribute, brick by brick
  seisocc spectrum survey.zarr -o spectrum.png   the occlusion spectrum (2D histogram) as an image
  seisocc export survey.zarr --format vdb -o survey.vdb    amplitude and occlusion for OpenVDB tools
  seisocc attribute survey.zarr sweetness                  envelope / √frequency, stored beside the amplitude
  seisocc attribute survey.zarr coherence --dip-steered    eigenstructure coherence (C3): faults are low
  seisocc select-mapping survey.zarr --radius 6 --interval 0.45:0.7    the mapping that separates best
  seisocc render survey.zarr --tf tf.json -o view.png      a raycast view, classified by the TF
  seisocc slice survey.zarr --inline 1250 -o il.png        one slice, reading only its bricks
  seisocc serve survey.zarr --open                         inspect it in the browser";

#[derive(Subcommand)]
enum Command {
    /// Describe a SEG-Y file (headers, geometry, world corners, amplitude statistics) or a store.
    Info(info::InfoArgs),
    /// Convert a SEG-Y survey into a brick store (Zarr v3: zstd bricks, LODs, statistics).
    Ingest(ingest::IngestArgs),
    /// Cut a stage into tasks (blocks of columns) that `seisocc task run` computes anywhere.
    Plan(plan::PlanArgs),
    /// Run, list or finalize the tasks of a store's plan.
    Task(task::TaskArgs),
    /// Write a synthetic survey (channel, spheres or layers) as SEG-Y.
    Synth(synth::SynthArgs),
    /// Verify every checksum of a store (metadata, bricks, plain arrays); reseal intended edits.
    Check(check::CheckArgs),
    /// Compute the occlusion attribute of a store, brick by brick (written to the same store).
    Occlusion(occlusion::OcclusionArgs),
    /// Draw the occlusion spectrum: the 2D histogram of (intensity, occlusion) of a store.
    Spectrum(spectrum::SpectrumArgs),
    /// Export stored arrays as OpenVDB, SEG-Y or RAW, for cross-checking in other tools.
    Export(export::ExportArgs),
    /// Import a RAW volume (C order, no header) into a store, or a subvolume of it.
    ImportRaw(import_raw::ImportRawArgs),
    /// Compute a seismic attribute (envelope, phase, frequency, sweetness, coherence, semblance) into the store.
    Attribute(attribute::AttributeArgs),
    /// Choose the visibility mapping for an intensity interval (local histograms, k-means).
    SelectMapping(select_mapping::SelectMappingArgs),
    /// Raycast a view of a store with a transfer function (1D, or 2D over occlusion).
    Render(render::RenderArgs),
    /// Draw one inline, crossline or time slice of a stored volume.
    Slice(render::SliceArgs),
    /// List the GPU adapters, their limits and features.
    GpuInfo(gpu_info::GpuInfoArgs),
    /// Serve stores to the browser: slices, histogram, spectrum, picks (and a Zarr view).
    Serve(serve::ServeArgs),
    /// Run the whole pipeline on a built-in synthetic survey.
    Demo(demo::DemoArgs),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Check(a) => check::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Task(a) => task::run(a),
        Command::Spectrum(a) => spectrum::run(a),
        Command::Occlusion(a) => occlusion::run(a),
        Command::Export(a) => export::run(a),
        Command::GpuInfo(a) => gpu_info::run(a),
        Command::ImportRaw(a) => import_raw::run(a),
        Command::Render(a) => render::run(a),
        Command::Attribute(a) => attribute::run(a),
        Command::Slice(a) => render::run_slice(a),
        Command::SelectMapping(a) => select_mapping::run(a),
        Command::Serve(a) => serve::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The chain of causes, each once: a file error's message holds its cause already.
            let mut text = e.to_string();
            for cause in e.chain().skip(1).map(|c| c.to_string()) {
                if !text.contains(&cause) {
                    text = format!("{text}: {cause}");
                }
            }
            eprintln!("seisocc: error: {text}");
            run::exit_code(&e)
        }
    }
}
