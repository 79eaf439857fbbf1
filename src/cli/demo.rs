//! `seisocc demo`: the whole pipeline on a built-in synthetic survey: synthesise a `channel`
//! survey as SEG-Y, report it as `info` does, ingest it into a brick store, compute its
//! occlusion (a seismic ramp, box mask) brick by brick, draw its occlusion spectrum, and export
//! amplitude and occlusion as OpenVDB and the occlusion as SEG-Y. Later stages join as they land.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use seisocc::export::vdb::Compression;
use seisocc::export::{ExportJob, Format, Prepared};
use seisocc::info::{survey_info, InfoOptions};
use seisocc::ingest::{ingest, IngestOptions};
use seisocc::occlusion::volume::{run as occlusion, Device, Job};
use seisocc::occlusion::{Algorithm, BoundaryMode, Mapping, Mask, MaskShape};
use seisocc::segy::{Endian, SampleFormat};
use seisocc::spectrum::{self, SpectrumOptions};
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
        "[1/6] synthesising a {ni} × {nx} × {ns} meandering-channel survey (IBM floats) -> {}",
        survey.display()
    );
    let bar = bytes_bar(ni as u64 * nx as u64 * (240 + 4 * ns as u64), "writing");
    write_survey(&survey, &spec, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    eprintln!("[2/6] reading it back: headers, geometry, statistics");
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
        "[3/6] ingesting it into a brick store (64³ zstd bricks, LODs, statistics) -> {}",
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

    let radius = 4;
    eprintln!("\n[4/6] occlusion: box mask r = {radius}, seismic ramp about the median, brick by brick (on a GPU where there is one)");
    let job = Job {
        input: "amplitude".into(),
        name: "occlusion".into(),
        level: 0,
        region: None,
        range: None,
        mapping: "seismic-ramp:0.02,0.3"
            .parse::<Mapping>()
            .expect("valid mapping"),
        mask: Mask::new(MaskShape::Box, [radius; 3]),
        boundary: BoundaryMode::Zero,
        algorithm: Algorithm::Auto,
        device: Device::Auto,
        vram: None,
        memory: 1 << 30,
        zstd_level: 1,
        overwrite: true,
    };
    let occ = occlusion(&store, &job, &|_| {})?;
    println!(
        "Occlusion ({} kernel, {}): {:.1} Mvoxels in {:.2} s, range {:.1}..{:.1}",
        occ.algorithm,
        occ.device,
        occ.voxels as f64 / 1e6,
        occ.seconds,
        occ.range[0],
        occ.range[1]
    );
    let png = args.dir.join("spectrum.png");
    let csv = args.dir.join("spectrum.csv");
    eprintln!("[5/6] occlusion spectrum -> {}", png.display());
    let opened = bricks::Store::open_any(&store)?;
    let spec = spectrum::compute(&opened, &SpectrumOptions::default(), &|_| {})?;
    spectrum::render_png(&spec, &png)?;
    spectrum::write_csv(&spec, &csv)?;
    println!(
        "Spectrum of {} voxels in {}×{} bins ({} non-empty): {} and {}",
        spec.voxels,
        spec.bins,
        spec.bins,
        spec.nonzero_bins,
        png.display(),
        csv.display()
    );
    let vdb = args.dir.join("channel.vdb");
    let occ_sgy = args.dir.join("occlusion.sgy");
    eprintln!(
        "[6/6] export for other tools -> {} (OpenVDB: amplitude, occlusion) and {} (SEG-Y)",
        vdb.display(),
        occ_sgy.display()
    );
    let job = |format, output: &PathBuf, arrays: Option<Vec<String>>| ExportJob {
        store: store.clone(),
        output: output.clone(),
        format,
        arrays,
        level: 0,
        region: None,
        compression: Compression::Zlib,
        half: false,
        ibm: false,
        overwrite: true,
    };
    let v = Prepared::new(job(Format::Vdb, &vdb, None))?.run(&|_| {})?;
    let s =
        Prepared::new(job(Format::Segy, &occ_sgy, Some(vec!["occlusion".into()])))?.run(&|_| {})?;
    println!(
        "Exported {} ({} bytes, {:.0} MB/s) and the occlusion as SEG-Y with the survey's headers ({} traces, {} bytes)",
        vdb.display(),
        v.bytes,
        v.mb_per_s,
        s.segy.as_ref().map_or(0, |r| r.traces),
        s.bytes
    );
    Ok(())
}
