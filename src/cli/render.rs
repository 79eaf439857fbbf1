//! `seisocc render STORE.zarr -o view.png` and `seisocc slice STORE.zarr --inline N -o slice.png`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use seisocc::gpu::{AdapterChoice, GpuContext, VramBudget};
use seisocc::occlusion::{Algorithm, BoundaryMode, Mapping, Mask, MaskShape};
use seisocc::occlusion::{Device, Job};
use seisocc::render::ondemand::OnDemand;
use seisocc::render::slice::{index_of, slice_png, SliceAt};
use seisocc::render::{
    bricks_reached, draw_outline, frame_level, render_cpu, write_png, Camera, Frame, GpuRenderer,
    Mode, OnDemandStats, Plane, RenderError, RenderOptions, Scene, TransferFunction,
};
use seisocc::store::region::RegionSpec;
use seisocc::util::colormap::Colormap;

use super::ingest::parse_size;
use seisocc::store::names;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum RenderDevice {
    /// The CPU reference renderer (every thread).
    Cpu,
    /// A GPU, a software adapter such as lavapipe included (ray-guided brick streaming).
    Gpu,
    /// A hardware GPU when there is one, else the CPU.
    Auto,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc render survey.zarr -o view.png
  seisocc render survey.zarr -o view.png --tf channel.json --camera 40,30,2.0 --size 1280x720
  seisocc render survey.zarr -o view.png --tf tf.json --stats stats.json --quality 2
  seisocc render survey.zarr -o cut.png --clip 1200:1300,,500:1500 --cut time:1200 --shading
  seisocc render survey.zarr -o mip.png --mode mip
  seisocc render survey.zarr -o iso.png --mode iso --iso 1500
  seisocc render survey.zarr -o view.png --device gpu --vram 512MiB --stats stats.json

The transfer function (--tf, JSON) has a colour map and an opacity curve over normalised
intensity, and optional selection polygons over (intensity, occlusion); see README.md.
Without --tf: the seismic colour map, strong amplitudes of either polarity opaque.
On a GPU, bricks stream into a pool of --vram bytes as the rays ask for them; the stats'
`frames` counts the passes until no ray waited for a brick.")]
pub struct RenderArgs {
    /// The store (from `seisocc ingest`): a path or s3://BUCKET/PREFIX.
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: super::args::RemoteArgs,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "800x600", value_parser = parse_wxh)]
    pub size: (usize, usize),
    /// Camera AZIMUTH,ELEVATION,DISTANCE (degrees, degrees, multiples of the survey's radius).
    #[arg(long, value_parser = parse_camera, allow_hyphen_values = true)]
    pub camera: Option<(f64, f64, f64)>,
    /// Vertical field of view, degrees.
    #[arg(long, default_value_t = 35.0)]
    pub fov: f64,
    /// The transfer function (JSON).
    #[arg(long)]
    pub tf: Option<PathBuf>,
    /// The occlusion volume a TF with polygons classifies by.
    #[arg(long, default_value = names::OCCLUSION)]
    pub occlusion: String,
    /// Occlusion on demand: a box of this radius, computed only for the bricks the rays reach
    /// (and kept in the store, as a partial volume, for the next picture).
    #[arg(long, value_name = "R")]
    pub occlusion_radius: Option<usize>,
    /// On demand: the visibility mapping (as `seisocc occlusion --mapping`).
    #[arg(long, default_value = "linear")]
    pub occlusion_mapping: String,
    /// On demand: normalize at the survey's faces (as `seisocc occlusion --boundary normalized`).
    #[arg(long)]
    pub occlusion_normalized: bool,
    /// On demand: take over the partial volume's lock when a render that was killed left it.
    #[arg(long)]
    pub break_lock: bool,
    /// Metres per millisecond of the samples (vertical scale; 1 ≈ 2000 m/s two-way); a depth
    /// survey is drawn in its own metres.
    #[arg(long, default_value_t = 1.0)]
    pub z_scale: f64,
    /// Level of detail per brick: each region drawn at the coarsest level whose voxels are at
    /// most QUALITY pixels wide where it is nearest the camera (larger: coarser, fewer bricks).
    #[arg(long, default_value_t = 1.0)]
    pub quality: f64,
    /// Draw this level everywhere (no per-brick level of detail).
    #[arg(long)]
    pub level: Option<usize>,
    /// Samples per voxel along a ray.
    #[arg(long, default_value_t = 2.0)]
    pub samples_per_voxel: f64,
    /// Bytes of decoded bricks kept (the brick cache).
    #[arg(long, default_value = "1GiB", value_parser = parse_size)]
    pub memory: u64,
    #[arg(long, value_enum, default_value_t = RenderDevice::Auto)]
    pub device: RenderDevice,
    /// GPU memory for the brick pool and the frame's buffers (default 1GiB); a budget smaller
    /// than the bricks the picture needs takes more passes, not a different picture.
    #[arg(long, value_parser = parse_size)]
    pub vram: Option<u64>,
    /// How samples become a pixel.
    #[arg(long, value_enum, default_value_t = ModeArg::Composite)]
    pub mode: ModeArg,
    /// The amplitude whose surface `--mode iso` draws (the first crossing along each ray).
    #[arg(long, allow_hyphen_values = true)]
    pub iso: Option<f64>,
    /// Phong shading from the amplitude's gradient (a headlight; iso surfaces always are).
    #[arg(long)]
    pub shading: bool,
    /// Draw only this box, in survey units (inclusive; parts may be empty).
    #[arg(long, value_name = "IL0:IL1,XL0:XL1,T0:T1", allow_hyphen_values = true)]
    pub clip: Option<RegionSpec>,
    /// An opaque cutting plane: inline:N, crossline:N or time:T (repeatable).
    #[arg(long, value_name = "AXIS:POSITION", value_parser = parse_cut)]
    pub cut: Vec<SliceAt>,
    /// Sample every brick, even those the TF makes transparent.
    #[arg(long)]
    pub no_skip: bool,
    /// Leave out the survey's outline and its inline, crossline and time labels.
    #[arg(long)]
    pub no_frame: bool,
    /// Write the frame's statistics as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
    /// Also count the bricks (of the finest level drawn) holding a voxel the TF gives any
    /// opacity: the floor for the bricks any skipping must keep (`bricks_selected` in the
    /// statistics). Decodes every brick after the frame: for judging skipping, not for speed.
    #[arg(long)]
    pub count_selected: bool,
    /// Print the statistics as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    /// Front-to-back compositing through the TF.
    Composite,
    /// Maximum intensity projection through the TF's colour map.
    Mip,
    /// The iso surface of `--iso VALUE`, shaded, in the colour map's colour of that value.
    Iso,
}

fn parse_cut(s: &str) -> Result<SliceAt, String> {
    let (axis, at) = s
        .split_once(':')
        .ok_or_else(|| format!("{s}: expected inline:N, crossline:N or time:T"))?;
    let at: f64 = at.trim().parse().map_err(|e| format!("{s}: {e}"))?;
    match axis.trim() {
        "inline" | "il" => Ok(SliceAt::Inline(at)),
        "crossline" | "xl" => Ok(SliceAt::Crossline(at)),
        "time" | "t" | "depth" => Ok(SliceAt::Time(at)),
        other => Err(format!("{other}: expected inline, crossline or time")),
    }
}

fn parse_wxh(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or("expected WIDTHxHEIGHT, e.g. 1280x720")?;
    let (w, h) = (w.trim().parse::<usize>(), h.trim().parse::<usize>());
    match (w, h) {
        (Ok(w), Ok(h)) if (1..=16384).contains(&w) && (1..=16384).contains(&h) => Ok((w, h)),
        _ => Err(format!("{s}: expected WIDTHxHEIGHT, each 1 to 16384")),
    }
}

fn parse_camera(s: &str) -> Result<(f64, f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s}: {e}"))?;
    match v.as_slice() {
        [a, e, d] if *d > 0.0 && e.abs() <= 90.0 => Ok((*a, *e, *d)),
        _ => Err(format!(
            "{s}: expected AZIMUTH,ELEVATION,DISTANCE (|elevation| ≤ 90, distance > 0)"
        )),
    }
}

pub fn run(args: RenderArgs) -> Result<()> {
    let tf = match &args.tf {
        Some(p) => TransferFunction::load(p)?,
        None => TransferFunction::default(),
    };
    let iso = match (args.mode, args.iso) {
        (ModeArg::Iso, Some(v)) if v.is_finite() => Some(v),
        (ModeArg::Iso, Some(v)) => {
            return Err(RenderError::Request(format!("--iso {v}: not a finite amplitude")).into())
        }
        (ModeArg::Iso, None) => {
            return Err(
                RenderError::Request("--mode iso needs --iso VALUE (an amplitude)".into()).into(),
            )
        }
        (_, Some(_)) => {
            return Err(RenderError::Request("--iso is for --mode iso".into()).into());
        }
        (_, None) => None,
    };
    // Iso surfaces are of the amplitude: no occlusion is read.
    let on_demand = iso.is_none() && tf.uses_occlusion() && args.occlusion_radius.is_some();
    let occlusion =
        (iso.is_none() && tf.uses_occlusion() && !on_demand).then_some(args.occlusion.as_str());
    let target = args.remote.open(&args.store)?;
    let mut scene = Scene::open(target.path(), occlusion, args.z_scale, args.memory as usize)?;
    let shape = scene.amplitude.levels()[0].shape;
    let geometry = scene
        .store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(serde_json::Value::Null);
    let clip = match &args.clip {
        Some(spec) => {
            let r = spec
                .resolve(&geometry, shape)
                .map_err(|e| RenderError::Request(e.to_string().replace("--region", "--clip")))?;
            Some([0, 1, 2].map(|a| [r.lo[a], r.hi[a] - 1]))
        }
        None => None,
    };
    let planes = args
        .cut
        .iter()
        .map(|&at| {
            let (axis, index) = index_of(&geometry, at, shape)?;
            Ok(Plane {
                axis,
                at: index as f64,
            })
        })
        .collect::<Result<Vec<_>, RenderError>>()?;
    let mut camera = Camera {
        fov: args.fov,
        ..Camera::default()
    };
    if let Some((az, el, dist)) = args.camera {
        (camera.azimuth, camera.elevation, camera.distance) = (az, el, dist);
    }
    let opts = RenderOptions {
        width: args.size.0,
        height: args.size.1,
        camera,
        quality: args.quality,
        level: args.level,
        samples_per_voxel: args.samples_per_voxel,
        skip: !args.no_skip,
        mode: match args.mode {
            ModeArg::Composite => Mode::Composite,
            ModeArg::Mip => Mode::Mip,
            ModeArg::Iso => Mode::Iso,
        },
        iso: iso.unwrap_or(0.0),
        shading: args.shading,
        clip,
        planes,
        ..RenderOptions::default()
    };
    let tables = tf.bake();
    let mut demand = None;
    if let (true, Some(radius)) = (on_demand, args.occlusion_radius) {
        let mapping: Mapping = args
            .occlusion_mapping
            .parse()
            .map_err(|e: seisocc::occlusion::MappingError| RenderError::Request(e.to_string()))?;
        let job = Job {
            input: names::AMPLITUDE.into(),
            name: args.occlusion.clone(),
            level: frame_level(&scene, &opts),
            region: None,
            range: None,
            mapping,
            mask: Mask::new(MaskShape::Box, [radius; 3]),
            boundary: if args.occlusion_normalized {
                BoundaryMode::Normalized
            } else {
                BoundaryMode::Zero
            },
            algorithm: Algorithm::Auto,
            memory: args.memory,
            codec: bricks::BrickCodec::default(),
            overwrite: false,
            break_lock: args.break_lock,
            resume: false,
            device: Device::Cpu,
            vram: None,
        };
        match OnDemand::open(target.path(), &job)? {
            // A complete volume with these parameters: render from it.
            // (Its range is the stored percentiles the scene already maps with: the parameters
            // were compared.)
            None => scene.occlusion = Some(scene.store.volume(&args.occlusion)?),
            Some(mut od) => {
                let (_, reached) = bricks_reached(&scene, &tables, &opts)?;
                let computed = od.ensure(&reached)?;
                scene.occlusion = Some(od.volume()?);
                scene.occlusion_ranges = Some(od.ranges());
                demand = Some((reached.len(), computed, od.computed()));
            }
        }
    }
    let gpu = match args.device {
        RenderDevice::Cpu => None,
        RenderDevice::Gpu => Some(GpuRenderer::new(GpuContext::open(
            AdapterChoice::AnyIncludingSoftware,
        )?)),
        RenderDevice::Auto => GpuContext::open(AdapterChoice::Hardware)
            .ok()
            .map(GpuRenderer::new),
    };
    let (mut image, mut stats) = match &gpu {
        Some(g) => match g.render(&scene, &tables, &opts, args.vram.map(VramBudget)) {
            // `auto`: what this GPU cannot draw (its limits, the budget), the CPU draws.
            Err(RenderError::Request(why)) if matches!(args.device, RenderDevice::Auto) => {
                eprintln!("seisocc: the GPU cannot draw this frame ({why}); drawing it on the CPU");
                render_cpu(&scene, &tables, &opts)?
            }
            r => r?,
        },
        None => render_cpu(&scene, &tables, &opts)?,
    };
    if let Some((reached, computed, held)) = demand {
        stats.occlusion_on_demand = Some(OnDemandStats {
            bricks_reached: reached as u64,
            bricks_computed: computed,
            bricks_held: held as u64,
        });
    }
    if args.count_selected {
        stats.bricks_selected = Some(scene.bricks_with_opacity(&tables, stats.level)?);
    }
    if !args.no_frame {
        draw_outline(&mut image, &Frame::new(&scene, &opts), &scene.axes);
    }
    write_png(&args.output, image.width, image.height, &image.rgb)?;
    let json = serde_json::to_string_pretty(&stats)?;
    if let Some(path) = &args.stats {
        std::fs::write(path, &json).map_err(|source| RenderError::Write {
            path: path.clone(),
            source,
        })?;
    }
    if args.json {
        println!("{json}");
    } else {
        eprintln!(
            "rendered {}×{} at {} on {} in {:.2} s: {} of {} bricks visible, {} loaded; {} samples taken, {} skipped",
            image.width,
            image.height,
            levels_drawn(&stats.cells_per_level),
            stats.device,
            stats.seconds,
            stats.bricks_visible,
            stats.bricks_total,
            stats.bricks_loaded,
            stats.samples_taken,
            stats.samples_skipped
        );
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc slice survey.zarr --inline 1250 -o il1250.png
  seisocc slice survey.zarr --time 1800 --array occlusion -o t1800_occ.png
  seisocc slice survey.zarr --crossline 2100 --level 1 --tf tf.json --json -o xl.png

Reads only the bricks the slice crosses. Colours come from the TF's colour map (default
seismic) over the amplitude's 0.1..99.9 percentile range, or occlusion's 0..1.")]
pub struct SliceArgs {
    /// The store: a path or s3://BUCKET/PREFIX.
    pub store: PathBuf,
    #[command(flatten)]
    pub remote: super::args::RemoteArgs,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// An inline number.
    #[arg(long, conflicts_with_all = ["crossline", "time"], required_unless_present_any = ["crossline", "time"])]
    pub inline: Option<f64>,
    /// A crossline number.
    #[arg(long, conflicts_with = "time")]
    pub crossline: Option<f64>,
    /// A time (or depth) in ms (m).
    #[arg(long, allow_hyphen_values = true)]
    pub time: Option<f64>,
    /// The volume to show.
    #[arg(long, default_value = names::AMPLITUDE)]
    pub array: String,
    /// The level of detail.
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    /// A transfer function whose colour map colours the slice.
    #[arg(long)]
    pub tf: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run_slice(args: SliceArgs) -> Result<()> {
    let at = match (args.inline, args.crossline, args.time) {
        (Some(v), _, _) => SliceAt::Inline(v),
        (_, Some(v), _) => SliceAt::Crossline(v),
        (_, _, Some(v)) => SliceAt::Time(v),
        _ => unreachable!("clap requires one"),
    };
    let map = match &args.tf {
        Some(p) => TransferFunction::load(p)?.colormap,
        None => Colormap::Seismic,
    };
    let target = args.remote.open(&args.store)?;
    let summary = slice_png(
        target.path(),
        &args.array,
        at,
        args.level,
        map,
        &args.output,
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "{} {:?} at level {} (index {}): {}×{} pixels, {} bricks read, {} invalid",
            summary.array,
            summary.at,
            summary.level,
            summary.index,
            summary.width,
            summary.height,
            summary.bricks_read,
            summary.invalid_pixels
        );
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

/// "level 0" or "levels 0 (20 bricks), 1 (32)".
fn levels_drawn(cells: &std::collections::BTreeMap<usize, u64>) -> String {
    match cells.len() {
        1 => format!("level {}", cells.keys().next().copied().unwrap_or(0)),
        _ => {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(i, (k, n))| match i {
                    0 => format!("{k} ({n} bricks)"),
                    _ => format!("{k} ({n})"),
                })
                .collect();
            format!("levels {}", parts.join(", "))
        }
    }
}
