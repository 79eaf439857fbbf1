//! `seisocc demo`: the whole pipeline on a built-in synthetic survey: synthesise a `channel`
//! survey as SEG-Y, report it as `info` does, ingest it into a brick store, compute its
//! occlusion (a seismic ramp, box mask) brick by brick, draw its occlusion spectrum, export
//! amplitude and occlusion as OpenVDB and the occlusion as SEG-Y, and render: the channel
//! isolated by a 2D TF over (intensity, occlusion), the same intensities by a 1D TF (the noise
//! of the thesis's Fig. 8.1), and amplitude and occlusion slices through the channel, and store
//! its sweetness and coherence attributes, draw it again on a hardware GPU where there is one through
//! a brick pool of an eighth of the survey, draw it with per-brick level of detail (near bricks
//! fine, far ones coarse), rank the candidate visibility mappings for the channel's
//! intensities, and verify every checksum of the store (`check`). Later stages join as they
//! land.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;

use seisocc::export::vdb::Compression;
use seisocc::export::{ExportJob, ExportPlan, Format};
use seisocc::gpu::{AdapterChoice, GpuContext, GpuError};
use seisocc::ingest::{ingest, IngestOptions};
use seisocc::occlusion::{run_on as occlusion, Device, Job};
use seisocc::occlusion::{Algorithm, BoundaryMode, Mapping, Mask, MaskShape};
use seisocc::render::slice::{slice_png, SliceAt};
use seisocc::render::{
    render_cpu, write_png, Camera, GpuRenderer, Image, Mode, RenderOptions, RenderStats, Scene,
    Tables, TransferFunction,
};
use seisocc::segy::report::{survey_info, InfoOptions};
use seisocc::segy::{Endian, SampleFormat};
use seisocc::spectrum::{self, SpectrumOptions};
use seisocc::synth::{write_survey, SynthKind, SynthSpec};
use seisocc::util::colormap::Colormap;

use super::progress::bytes_bar;
use super::synth::parse_dims;
use seisocc::store::names;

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
    // Absolute: a plan of tasks records its survey's path, and so does the store.
    let survey = std::path::absolute(args.dir.join("channel.sgy"))?;
    let spec = SynthSpec {
        kind: SynthKind::Channel,
        dims: args.dims,
        seed: 1,
        format: SampleFormat::Ibm32,
        endian: Endian::Big,
    };
    let [ni, nx, ns] = args.dims;
    eprintln!(
        "[1/7] synthesising a {ni} × {nx} × {ns} meandering-channel survey (IBM floats) -> {}",
        survey.display()
    );
    let bar = bytes_bar(ni as u64 * nx as u64 * (240 + 4 * ns as u64), "writing");
    write_survey(&survey, &spec, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    eprintln!("[2/7] reading it back: headers, geometry, statistics");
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
        "[3/7] ingesting it into a brick store (64³ zstd bricks, LODs, statistics) -> {}",
        store.display()
    );
    let bar = bytes_bar(std::fs::metadata(&survey)?.len(), "ingesting");
    let summary = ingest(&survey, &store, &IngestOptions::default(), &|n| bar.inc(n))
        .map_err(super::run::IngestFailure)?;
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
    tasks_step(&survey, &store)?;

    let radius = 4;
    eprintln!("\n[4/7] occlusion: box mask r = {radius}, seismic ramp about the median, normalized boundary, brick by brick (on a GPU where there is one)");
    let job = Job {
        input: names::AMPLITUDE.into(),
        name: names::OCCLUSION.into(),
        level: 0,
        region: None,
        range: None,
        mapping: "seismic-ramp:0.02,0.3"
            .parse::<Mapping>()
            .expect("valid mapping"),
        mask: Mask::new(MaskShape::Box, [radius; 3]),
        // Normalized: the survey's faces keep their occlusion (with zero, they darken and a
        // TF that selects the channel also selects the box's edges).
        boundary: BoundaryMode::Normalized,
        algorithm: Algorithm::Auto,
        device: Device::Auto,
        vram: None,
        memory: 1 << 30,
        codec: bricks::BrickCodec::default(),
        overwrite: true,
        break_lock: false,
        resume: false,
    };
    // One device for the demo's GPU work, occlusion and rendering alike (a hardware one:
    // lavapipe is slower than the CPU here).
    let gpu = GpuContext::open(AdapterChoice::Hardware);
    let occ = occlusion(&store, &job, gpu.as_ref().ok(), &|_| {})?;
    println!(
        "Occlusion ({} kernel, {}): {:.1} Mvoxels in {:.2} s, range {:.1}..{:.1}",
        occ.algorithm,
        occ.device,
        occ.voxels as f64 / 1e6,
        occ.seconds,
        occ.range[0],
        occ.range[1]
    );
    // Past the thesis: the same mask, edge-preserving (a range weight of σr = 0.1).
    let bilateral = Job {
        name: "occlusion_bilateral".into(),
        mask: Mask {
            range_sigma: Some(0.1),
            ..job.mask
        },
        ..job.clone()
    };
    let bil = occlusion(&store, &bilateral, gpu.as_ref().ok(), &|_| {})?;
    println!(
        "Bilateral occlusion (σr 0.1, {} kernel, {}): {:.1} Mvoxels in {:.2} s, as {}",
        bil.algorithm,
        bil.device,
        bil.voxels as f64 / 1e6,
        bil.seconds,
        bilateral.name
    );
    let png = args.dir.join("spectrum.png");
    let csv = args.dir.join("spectrum.csv");
    eprintln!("[5/7] occlusion spectrum -> {}", png.display());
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
        "[6/7] export for other tools -> {} (OpenVDB: amplitude, occlusion) and {} (SEG-Y)",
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
    let v = ExportPlan::new(job(Format::Vdb, &vdb, None))?.run(&|_| {})?;
    let s = ExportPlan::new(job(
        Format::Segy,
        &occ_sgy,
        Some(vec![names::OCCLUSION.into()]),
    ))?
    .run(&|_| {})?;
    println!(
        "Exported {} ({} bytes, {:.0} MB/s) and the occlusion as SEG-Y with the survey's headers ({} traces, {} bytes)",
        vdb.display(),
        v.bytes,
        v.mb_per_s,
        s.segy.as_ref().map_or(0, |r| r.traces),
        s.bytes
    );
    render_step(&args, &store, &gpu)?;
    let sweet = seisocc::attributes::compute(
        &store,
        seisocc::attributes::Attribute::Sweetness,
        names::AMPLITUDE,
        seisocc::attributes::Attribute::Sweetness.name(),
        seisocc::attributes::Claim {
            overwrite: true,
            break_lock: false,
            resume: false,
        },
        &|_| {},
    )?;
    println!(
        "Attribute: sweetness (envelope / √instantaneous frequency) of {} traces in {:.2} s, stored as '{}'",
        sweet.traces, sweet.seconds, sweet.name
    );
    let coherence = seisocc::attributes::CoherenceSpec {
        measure: seisocc::attributes::Measure::Coherence,
        window: seisocc::attributes::DEFAULT_WINDOW,
        dip_steered: false,
    };
    let coh = seisocc::attributes::compute_coherence(
        &store,
        &coherence,
        names::AMPLITUDE,
        "coherence",
        seisocc::attributes::Claim {
            overwrite: true,
            break_lock: false,
            resume: false,
        },
        &|_| {},
    )?;
    println!(
        "Attribute: eigenstructure coherence (C3, 3×3 traces × 11 samples) of {} traces in {:.2} s, stored as '{}'",
        coh.traces, coh.seconds, coh.name
    );
    // Which mapping separates the channel's intensities best (it lies near the middle peak).
    let opts = seisocc::adaptive::SelectOptions {
        radius,
        interval: (0.4, 0.6),
        sample: 5000,
        ..Default::default()
    };
    let sel = seisocc::adaptive::select(&store, &opts)?;
    let thumbs = args.dir.join("mappings");
    seisocc::adaptive::write_thumbnails(&sel, &thumbs)?;
    let top: Vec<String> = sel
        .ranking
        .iter()
        .take(3)
        .map(|r| format!("{} ({:.2e})", r.mapping, r.score))
        .collect();
    println!(
        "Mapping selection for intensities 0.4..0.6 (radius {radius}, {} voxels, {} candidates) in {:.2} s: {}; thumbnails in {}",
        sel.samples,
        sel.ranking.len(),
        sel.seconds,
        top.join(", "),
        thumbs.display()
    );
    // Everything written is read back against its checksums, as `seisocc check` does.
    let check = seisocc::store::check::check(&store, false, &|_| {})?;
    if !check.problems.is_empty() {
        anyhow::bail!(
            "the demo's store fails its checks: {}",
            check.problems.join("; ")
        );
    }
    println!(
        "Checked {}: {} metadata documents, {} bricks ({} with stored faces) of {} volumes and {} plain-array chunks, every checksum holds (`seisocc check`)",
        store.display(),
        check.documents,
        check.bricks,
        check.faces,
        check.volumes.len(),
        check.chunks
    );
    Ok(())
}

/// The TF that isolates the channel: its intensities near the middle peak, at the low
/// occlusion its smooth interior has under the seismic ramp (the column under the spectrum's
/// band). Also shipped as examples/tf/channel.json.
const CHANNEL_TF: &str = include_str!("../../examples/tf/channel.json");
/// The same intensities classified by intensity alone.
const CHANNEL_TF_1D: &str = include_str!("../../examples/tf/channel_1d.json");

/// The channel again on a hardware GPU, when there is one, streaming its bricks
/// through a pool of an eighth of the survey (at least the 16 bricks any picture needs):
/// channel_2d_gpu.png and how far it is from the CPU's.
fn gpu_view(
    args: &DemoArgs,
    store: &std::path::Path,
    gpu: &Result<Arc<GpuContext>, GpuError>,
    tables: &Tables,
    opts: &RenderOptions,
    cpu: &Image,
) -> Result<()> {
    // A hardware GPU only: lavapipe draws this frame several times slower than the CPU.
    let gpu = match gpu {
        Ok(ctx) => GpuRenderer::new(ctx.clone()),
        Err(e) => {
            println!(
                "No channel_2d_gpu.png: {e} (`seisocc render --device gpu` takes lavapipe too)"
            );
            return Ok(());
        }
    };
    // A scene of its own: the bricks the CPU decoded are not in its cache.
    let scene = &Scene::open(store, Some(names::OCCLUSION), 1.0, 1 << 30)?;
    // The smallest pool that completes any picture, or an eighth of the survey's two volumes
    // if that is more.
    let grid = scene.amplitude.levels()[0];
    let bricks = grid.brick_count();
    let slots = (2 * bricks / 8).max(seisocc::render::gpu_frame::MIN_SLOTS);
    let vram = seisocc::render::gpu_frame::vram_for(
        slots,
        grid.brick,
        opts.width * opts.height,
        bricks,
        2,
    );
    let (image, stats) = gpu.render(scene, tables, opts, Some(vram))?;
    let png = args.dir.join("channel_2d_gpu.png");
    write_framed(&png, &image, scene, opts)?;
    let d: Vec<u8> = image
        .rgb
        .iter()
        .zip(&cpu.rgb)
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    println!(
        "Rendered channel_2d_gpu.png ({}): {} passes, {} bricks loaded, {} uploaded into {} slots (--vram {} KiB), |GPU − CPU| mean {:.4}/255, max {}/255, in {:.2} s",
        stats.device,
        stats.frames,
        stats.bricks_loaded,
        stats.bricks_uploaded,
        stats.pool_slots.unwrap_or(0),
        vram.bytes() >> 10,
        d.iter().map(|&x| x as f64).sum::<f64>() / d.len() as f64,
        d.iter().max().copied().unwrap_or(0),
        stats.seconds
    );
    Ok(())
}

/// The same picture with each brick at the coarsest level whose voxels are at most 16 pixels
/// wide where it is nearest (the traces are already several pixels wide at level 0): near
/// bricks at level 0, far ones coarser; fewer bricks, and how far it is from full resolution.
fn lod_view(
    args: &DemoArgs,
    store: &std::path::Path,
    tables: &seisocc::render::tf::Tables,
    opts: &RenderOptions,
    full: &Image,
    full_stats: &RenderStats,
) -> Result<()> {
    let opts = RenderOptions {
        quality: 16.0,
        ..opts.clone()
    };
    // A scene of its own: the bricks the full frame decoded are not in its cache.
    let scene = &Scene::open(store, Some(names::OCCLUSION), 1.0, 1 << 30)?;
    let (image, stats) = render_cpu(scene, tables, &opts)?;
    let png = args.dir.join("channel_2d_quality16.png");
    write_framed(&png, &image, scene, &opts)?;
    let mse = image
        .rgb
        .iter()
        .zip(&full.rgb)
        .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
        .sum::<f64>()
        / image.rgb.len() as f64;
    let levels: Vec<String> = stats
        .cells_per_level
        .iter()
        .map(|(k, n)| format!("{n} at level {k}"))
        .collect();
    println!(
        "Rendered channel_2d_quality16.png (--quality 16, per-brick LOD): bricks drawn {}; {} bricks loaded against {} at full resolution, PSNR {:.1} dB against it, in {:.2} s",
        levels.join(", "),
        stats.bricks_loaded,
        full_stats.bricks_loaded,
        10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10(),
        stats.seconds
    );
    Ok(())
}

/// The channel as an iso surface: of level 2, whose voxels average 4³ samples, so that the
/// noise (unit · SCALE) shrinks eightfold while the channel's mean (0.25 · SCALE) stays.
fn iso_view(args: &DemoArgs, store: &std::path::Path) -> Result<()> {
    let scene = Scene::open(store, None, 1.0, 1 << 30)?;
    let iso = 0.23 * seisocc::synth::SCALE as f64;
    let level = 2.min(scene.amplitude.levels().len() - 1);
    let opts = RenderOptions {
        width: 640,
        height: 480,
        camera: Camera {
            azimuth: 35.0,
            elevation: 35.0,
            distance: 2.0,
            ..Camera::default()
        },
        level: Some(level),
        mode: Mode::Iso,
        iso,
        ..RenderOptions::default()
    };
    let (image, stats) = render_cpu(&scene, &TransferFunction::default().bake(), &opts)?;
    let png = "channel_iso.png";
    write_framed(&args.dir.join(png), &image, &scene, &opts)?;
    let hits = image.depth.iter().filter(|d| d.is_finite()).count();
    println!(
        "Rendered {png} (--mode iso --iso {iso:.0} --level {level}: the channel, and the noise's strongest peaks): {hits} pixels on the surface, {:.1} M samples in {:.2} s",
        stats.samples_taken as f64 / 1e6,
        stats.seconds
    );
    Ok(())
}

fn render_step(
    args: &DemoArgs,
    store: &std::path::Path,
    gpu: &Result<Arc<GpuContext>, GpuError>,
) -> Result<()> {
    let views = [
        ("channel_2d.png", "channel_2d.json", CHANNEL_TF),
        ("channel_1d.png", "channel_1d.json", CHANNEL_TF_1D),
    ];
    eprintln!(
        "[7/7] render -> {} (2D TF: the channel), {} (1D TF: the same intensities, noise and all), slices",
        args.dir.join(views[0].0).display(),
        args.dir.join(views[1].0).display()
    );
    for (png, json, text) in views {
        std::fs::write(args.dir.join(json), text)
            .with_context(|| format!("cannot write {}", args.dir.join(json).display()))?;
        let tf = TransferFunction::parse(text, json)?;
        let occlusion = tf.uses_occlusion().then_some(names::OCCLUSION);
        let scene = Scene::open(store, occlusion, 1.0, 1 << 30)?;
        let opts = RenderOptions {
            width: 640,
            height: 480,
            camera: Camera {
                azimuth: 35.0,
                elevation: 35.0,
                distance: 2.0,
                ..Camera::default()
            },
            samples_per_voxel: 1.0,
            ..RenderOptions::default()
        };
        let tables = tf.bake();
        let (image, stats) = render_cpu(&scene, &tables, &opts)?;
        write_framed(&args.dir.join(png), &image, &scene, &opts)?;
        println!(
            "Rendered {png} ({}, TF {json}): {} of {} bricks visible, {} loaded, {:.1} M samples ({:.1} M skipped) in {:.2} s",
            stats.device,
            stats.bricks_visible,
            stats.bricks_total,
            stats.bricks_loaded,
            stats.samples_taken as f64 / 1e6,
            stats.samples_skipped as f64 / 1e6,
            stats.seconds
        );
        if tf.uses_occlusion() {
            gpu_view(args, store, gpu, &tables, &opts, &image)?;
            lod_view(args, store, &tables, &opts, &image, &stats)?;
        }
    }
    iso_view(args, store)?;
    // Amplitude beside occlusion on the inline through the channel's first meander.
    let inline = 100.0 + (args.dims[0] / 2) as f64;
    for (array, png) in [
        (names::AMPLITUDE, "inline_amplitude.png"),
        (names::OCCLUSION, "inline_occlusion.png"),
    ] {
        let s = slice_png(
            store,
            array,
            SliceAt::Inline(inline),
            0,
            Colormap::Seismic,
            &args.dir.join(png),
        )?;
        println!(
            "Slice {png}: inline {inline} of {array}, {}×{} pixels from {} bricks",
            s.width, s.height, s.bricks_read
        );
    }
    println!(
        "Inspect it in the browser: seisocc serve {} --open",
        store.display()
    );
    Ok(())
}

/// Writes a picture with the survey's outline and axis labels, as `seisocc render` does (on a
/// copy: the comparisons above are of the raycaster's picture alone).
fn write_framed(
    path: &std::path::Path,
    image: &Image,
    scene: &Scene,
    opts: &RenderOptions,
) -> Result<()> {
    let mut framed = image.clone();
    seisocc::render::draw_outline(
        &mut framed,
        &seisocc::render::Frame::new(scene, opts),
        &scene.axes,
    );
    write_png(path, framed.width, framed.height, &framed.rgb)?;
    Ok(())
}

/// The same ingest as a plan of tasks (what array jobs or `seisocc.dask` run), compared file by
/// file with the single process's store.
fn tasks_step(survey: &std::path::Path, store: &std::path::Path) -> Result<()> {
    use seisocc::ingest::tasks::{finalize_ingest, plan_ingest, run_ingest_task};
    use seisocc::store::tasks::{Plan, TaskSize};

    let planned = store.with_file_name("channel_tasks.zarr");
    if planned.exists() {
        std::fs::remove_dir_all(&planned)
            .with_context(|| format!("cannot replace {}", planned.display()))?;
    }
    let options = IngestOptions::default();
    let fail = super::run::IngestFailure;
    let p = plan_ingest(survey, &planned, &options, TaskSize::Tasks(4), None).map_err(fail)?;
    eprintln!(
        "      again as a plan of {} tasks of {}² columns (`seisocc plan ingest`, `seisocc task run --next`, `seisocc task finalize`) -> {}",
        p.tasks,
        p.task_columns,
        planned.display()
    );
    let plan = Plan::load(&planned)?;
    while run_ingest_task(&planned, &plan, None, options.memory, &|_| {}, None)
        .map_err(fail)?
        .is_some()
    {}
    finalize_ingest(&planned, &plan).map_err(fail)?;
    let files = |root: &std::path::Path| -> Result<Vec<(PathBuf, Vec<u8>)>> {
        let mut out = Vec::new();
        let mut stack = vec![root.to_path_buf()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir)? {
                let p = e?.path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    out.push((p.strip_prefix(root)?.to_path_buf(), std::fs::read(&p)?));
                }
            }
        }
        out.sort();
        Ok(out)
    };
    let (a, b) = (files(store)?, files(&planned)?);
    if a != b {
        anyhow::bail!(
            "the plan's store {} differs from {}",
            planned.display(),
            store.display()
        );
    }
    println!(
        "Plan of {} tasks: the same {} files, byte for byte",
        p.tasks,
        a.len()
    );
    std::fs::remove_dir_all(&planned)?;
    Ok(())
}
