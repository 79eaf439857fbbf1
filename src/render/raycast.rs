//! The CPU reference raycaster: an orbit camera around the survey in its true proportions,
//! front-to-back compositing with early ray termination, trilinear samples, opacity corrected
//! for the step, and empty-space skipping by brick: a brick whose conservative (amplitude,
//! occlusion) rectangle has no opacity in the TF (one summed-area-table query) is jumped over
//! to the ray's exit from it (slab intersection, thesis §7.4). Samples sit on one regular grid
//! along each ray whether or not bricks are skipped, and a skipped sample would have been
//! transparent, so skipping never changes the picture. Bricks are decoded only when a ray
//! samples them (through the scene's LRU cache), so a sparse TF loads few.
//!
//! The level of detail is chosen per brick ([`super::lod`]): each region is drawn at the
//! coarsest level whose voxels, along their longest side, are no larger than a pixel's
//! footprint at its nearest point × `quality`, on that level's sample grid. `--level` draws
//! one level everywhere, and so does occlusion on demand (at [`frame_level`]).

use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;

use super::lod::{Cut, Footprint};
use super::march::{cross, dot, norm, sub, Level, Reader, Tracer, View};
pub use super::march::{Mode, Plane, V3};
use super::tf::Tables;
use super::{BrickRanges, RenderError, Scene};
use crate::store::names;

/// Where the camera is.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Camera {
    /// Degrees around the vertical axis, from the inline axis.
    pub azimuth: f64,
    /// Degrees above the horizontal.
    pub elevation: f64,
    /// Distance from the survey's centre in multiples of its bounding radius.
    pub distance: f64,
    /// Vertical field of view, degrees.
    pub fov: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            azimuth: 35.0,
            elevation: 25.0,
            distance: 2.2,
            fov: 35.0,
        }
    }
}

/// What to draw.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    /// LOD: a voxel may be up to `quality` pixels wide (1: full detail where a pixel needs it).
    pub quality: f64,
    /// A level to use whatever the footprint.
    pub level: Option<usize>,
    /// Samples per voxel of the chosen level along a ray.
    pub samples_per_voxel: f64,
    pub skip: bool,
    pub background: [f32; 3],
    pub mode: Mode,
    /// Phong shading from the amplitude's gradient.
    pub shading: bool,
    /// Only this box of level-0 voxels, [first, last] per axis (inclusive).
    pub clip: Option<[[usize; 2]; 3]>,
    /// Opaque cutting planes drawn into the scene.
    pub planes: Vec<Plane>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 800,
            height: 600,
            camera: Camera::default(),
            quality: 1.0,
            level: None,
            samples_per_voxel: 2.0,
            skip: true,
            background: [0.08, 0.08, 0.1],
            mode: Mode::Composite,
            shading: false,
            clip: None,
            planes: Vec::new(),
        }
    }
}

/// What a frame cost; the `--stats` JSON.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    /// The finest level drawn.
    pub level: usize,
    /// Cells of the LOD cut drawn at each level (bricks of that level).
    pub cells_per_level: BTreeMap<usize, u64>,
    /// Cells of the cut, per volume read (with one level: that level's bricks).
    pub bricks_total: u64,
    /// Cells the TF leaves any opacity in (empty-space skipping keeps the rest out).
    pub bricks_visible: u64,
    /// Distinct bricks decoded from the store, over all levels (visible ones, and the
    /// neighbours whose first voxels their trilinear samples reach).
    pub bricks_loaded: u64,
    /// Bricks sent to a GPU (none on the CPU); more than loaded when a small pool evicted
    /// bricks that rays needed again.
    pub bricks_uploaded: u64,
    /// Bricks the GPU's pool holds at once (what `--vram` left room for).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pool_slots: Option<u64>,
    pub samples_taken: u64,
    /// Samples on the rays' grid jumped over in transparent bricks.
    pub samples_skipped: u64,
    /// Passes until nothing was missing (the CPU loads what it needs within one).
    pub frames: u64,
    pub seconds: f64,
    pub device: String,
    /// Occlusion on demand, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occlusion_on_demand: Option<OnDemandStats>,
}

/// What occlusion on demand did for a frame.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct OnDemandStats {
    /// Occlusion bricks the frame's rays reach (amplitude-visible, any occlusion).
    pub bricks_reached: u64,
    /// Of those, computed now (the rest were in the store from earlier pictures).
    pub bricks_computed: u64,
    /// Bricks the partial volume now holds.
    pub bricks_held: u64,
}

/// An RGB image, rows top to bottom.
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// Accumulated opacity per pixel.
    pub alpha: Vec<f32>,
}

/// The camera's frame in world units (x inline, y crossline, z the samples, downwards; the
/// survey spans [0, extent) with voxel centres at (i + ½)·spacing).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub extent: V3,
    pub radius: f64,
    pub eye: V3,
    pub forward: V3,
    pub right: V3,
    pub up: V3,
    /// tan(fov / 2), and width / height.
    pub tan: f64,
    pub aspect: f64,
}

impl Frame {
    pub fn new(scene: &Scene, opts: &RenderOptions) -> Frame {
        let n0 = scene.amplitude.levels()[0].shape;
        let extent = [0, 1, 2].map(|a| n0[a] as f64 * scene.spacing[a]);
        let centre = extent.map(|e| e / 2.0);
        let radius = dot(extent, extent).sqrt() / 2.0;
        let cam = opts.camera;
        let (az, el) = (cam.azimuth.to_radians(), cam.elevation.to_radians());
        // The camera's up is −z (the samples point down).
        let dir_to_eye = [el.cos() * az.cos(), el.cos() * az.sin(), -el.sin()];
        let eye = [0, 1, 2].map(|a| centre[a] + cam.distance * radius * dir_to_eye[a]);
        let forward = norm(sub(centre, eye));
        let mut right = cross(forward, [0.0, 0.0, -1.0]);
        if dot(right, right) < 1e-12 {
            // Straight down (or up): crosslines to the right.
            right = [0.0, 1.0, 0.0];
        }
        let right = norm(right);
        Frame {
            extent,
            radius,
            eye,
            forward,
            right,
            up: cross(right, forward),
            tan: (cam.fov.to_radians() / 2.0).tan(),
            aspect: opts.width as f64 / opts.height as f64,
        }
    }

    /// The pixel (x, y, from the top left, fractional) a world point projects to, if it is in
    /// front of the camera.
    pub fn project(&self, p: V3, width: usize, height: usize) -> Option<(f64, f64)> {
        let d = sub(p, self.eye);
        let z = dot(d, self.forward);
        if z <= 0.0 {
            return None;
        }
        let sx = dot(d, self.right) / z / (self.tan * self.aspect);
        let sy = dot(d, self.up) / z / self.tan;
        Some((
            (sx + 1.0) / 2.0 * width as f64,
            (1.0 - sy) / 2.0 * height as f64,
        ))
    }
}

/// The one level for a frame drawn at one level (occlusion on demand): `opts.level`, or the
/// coarsest whose voxels (along their longest side) are no larger than a pixel's footprint at
/// the survey's centre × quality.
pub fn frame_level(scene: &Scene, opts: &RenderOptions) -> usize {
    let top = scene.amplitude.levels().len() - 1;
    let frame = Frame::new(scene, opts);
    opts.level.unwrap_or_else(|| {
        footprint(scene, &frame, opts).level(opts.camera.distance * frame.radius, [0, top])
    })
}

/// How large a pixel is where, for the LOD.
fn footprint(scene: &Scene, frame: &Frame, opts: &RenderOptions) -> Footprint {
    Footprint {
        eye: frame.eye,
        spacing: scene.spacing,
        pixel: 2.0 * frame.tan / opts.height as f64,
        quality: opts.quality,
    }
}

/// Renders one frame on the CPU.
pub fn render_cpu(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
) -> Result<(Image, RenderStats), RenderError> {
    let (image, stats, _) = frame_cpu(scene, tables, opts, false)?;
    Ok((image, stats))
}

/// The bricks (at the frame's level) that the frame's rays reach where the amplitude alone
/// leaves the TF any opacity, whatever the occlusion — every brick a 2D TF's frame can read
/// (early termination aside): what occlusion on demand computes.
pub fn bricks_reached(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
) -> Result<(usize, HashSet<[usize; 3]>), RenderError> {
    let (_, stats, reached) = frame_cpu(scene, tables, opts, true)?;
    Ok((stats.level, reached))
}

/// What every renderer sets up for a frame: its camera frame, the occlusion volume it reads,
/// and the tracer (the LOD cut and, per level drawn, step, step-corrected tables and visible
/// bricks; the clip box).
pub(super) struct Prepared<'s> {
    pub frame: Frame,
    /// The occlusion volume the TF classifies by (None: intensity only, or recording).
    pub occlusion: Option<&'s bricks::Volume>,
    pub tracer: Tracer,
}

/// Sets a frame up; with `record`, for a pass that records the bricks a 2D TF's rays reach
/// whatever the occlusion (at one level: occlusion on demand computes one).
pub(super) fn prepare<'s>(
    scene: &'s Scene,
    tables: &Tables,
    opts: &RenderOptions,
    record: bool,
) -> Result<Prepared<'s>, RenderError> {
    let levels = scene.amplitude.levels();
    let top = levels.len() - 1;
    let sp = scene.spacing;
    let frame = Frame::new(scene, opts);
    // The levels the cut may use: those the occlusion volume holds too.
    let (occlusion, allowed) = match &scene.occlusion {
        Some(o) if !record => {
            let base = o
                .attributes()
                .get(names::BASE_LEVEL)
                .and_then(serde_json::Value::as_u64)
                .unwrap_or(0) as usize;
            let ol = o.levels();
            let hi = (base..ol.len().min(levels.len()))
                .take_while(|&k| ol[k].shape == levels[k].shape)
                .last()
                .ok_or_else(|| {
                    RenderError::Request(format!(
                        "the occlusion volume '{}' has no level matching the amplitude's (from its base level {base})",
                        o.name()
                    ))
                })?;
            (Some(o), [base, hi])
        }
        _ => (None, [0, top]),
    };
    let cut = match opts.level {
        Some(k) if k > top => {
            return Err(RenderError::Request(format!(
                "--level {k}: the store has levels 0..{top}"
            )))
        }
        Some(k) if k < allowed[0] || k > allowed[1] => {
            return Err(RenderError::Request(format!(
            "--level {k}: the occlusion volume holds levels {}..{} (compute it at a finer level)",
            allowed[0], allowed[1]
        )))
        }
        Some(k) => Cut::uniform(levels, k),
        // Occlusion on demand computes (and records for) one level.
        None if record || scene.occlusion_ranges.is_some() => Cut::uniform(
            levels,
            frame_level(scene, opts).clamp(allowed[0], allowed[1]),
        ),
        None => Cut::by_footprint(levels, &footprint(scene, &frame, opts), allowed),
    }
    .with_spacing(levels[0].brick, sp);
    let views = (cut.kmin..cut.kmin + cut.views())
        .map(|k| view(scene, tables, opts, occlusion.is_some(), record, k))
        .collect::<Result<Vec<_>, _>>()?;
    let vmin = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let n0f = levels[0].shape.map(|n| n as f64);
    let clip = match opts.clip {
        Some(c) => [0, 1, 2].map(|a| {
            [
                c[a][0] as f64 * sp[a],
                ((c[a][1] + 1) as f64).min(n0f[a]) * sp[a],
            ]
        }),
        None => [0, 1, 2].map(|a| [0.0, frame.extent[a]]),
    };
    let tracer = Tracer {
        views,
        cut,
        eps: 1e-3 * vmin,
        clip,
        planes: opts.planes.clone(),
        spacing: sp,
        intensity: scene.intensity_map(),
        mode: opts.mode,
        shading: opts.shading,
        skip: opts.skip,
        colormap: tables.colormap,
        light: frame.forward.map(|x| -x),
    };
    Ok(Prepared {
        frame,
        occlusion,
        tracer,
    })
}

/// Level `k` as the frame's rays read it: its step, the TF corrected for it, and which bricks
/// the TF leaves any opacity in (by their conservative rectangles).
fn view(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
    with_occlusion: bool,
    record: bool,
    k: usize,
) -> Result<View, RenderError> {
    let grid = scene.amplitude.levels()[k];
    let sp = scene.spacing;
    let vmin = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let scale = (1u64 << k) as f64;
    let step = vmin * scale / opts.samples_per_voxel;
    // Opacities are per level-0 voxel of travel: corrected for the step once, in the table.
    let corrected = tables.corrected((step / vmin) as f32);
    let amp_ranges = BrickRanges::read(&scene.store, scene.amplitude.name(), k, &grid)?;
    let occ_ranges = match (&scene.occlusion, &scene.occlusion_ranges) {
        _ if !with_occlusion => None,
        (Some(_), Some(own)) => Some(BrickRanges::from_own(grid.bricks(), own)),
        (Some(o), None) => Some(BrickRanges::read(&scene.store, o.name(), k, &grid)?),
        (None, _) => None,
    };
    // Recording for a 2D TF: any occlusion may lie in a brick.
    let occ_unknown = record && tables.rows > 1;
    let visible: Vec<bool> = (0..amp_ranges.ranges.len())
        .map(|i| {
            let a = amp_ranges.ranges[i];
            if a[0].is_nan() {
                return false;
            }
            let ia = [scene.intensity(a[0]), scene.intensity(a[1])];
            let io = match &occ_ranges {
                Some(o) if o.ranges[i][0].is_nan() => return false,
                Some(o) => [
                    o.ranges[i][0].clamp(0.0, 1.0),
                    o.ranges[i][1].clamp(0.0, 1.0),
                ],
                None if occ_unknown => [0.0, 1.0],
                None => [0.0, 0.0],
            };
            tables.any_opacity(ia, io)
        })
        .collect();
    // MIP: each brick's largest intensity (conservative), to skip what cannot raise a ray's.
    let brick_max: Vec<f32> = amp_ranges
        .ranges
        .iter()
        .map(|r| {
            if r[1].is_nan() {
                f32::NEG_INFINITY
            } else {
                scene.intensity(r[1])
            }
        })
        .collect();
    Ok(View {
        level: k,
        grid,
        vs: sp.map(|s| s * scale),
        step,
        tables: corrected,
        visible,
        brick_max,
    })
}

/// What the cut draws, for the stats: cells per volume read in all, those visible, and cells
/// per level.
pub(super) fn cut_counts(tracer: &Tracer, volumes: u64) -> (u64, u64, BTreeMap<usize, u64>) {
    let (mut total, mut visible) = (0u64, 0u64);
    for (view, b) in tracer.cut.cells() {
        let v = &tracer.views[view];
        let nb = v.grid.bricks();
        total += 1;
        visible += v.visible[(b[0] * nb[1] + b[1]) * nb[2] + b[2]] as u64;
    }
    let per_level = tracer
        .cut
        .cells
        .iter()
        .enumerate()
        .map(|(i, &n)| (tracer.cut.kmin + i, n))
        .filter(|&(_, n)| n > 0)
        .collect();
    (total * volumes, visible * volumes, per_level)
}

/// A frame; with `record`, no picture but the bricks every sample's corners lie in.
fn frame_cpu(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
    record: bool,
) -> Result<(Image, RenderStats, HashSet<[usize; 3]>), RenderError> {
    let start = Instant::now();
    let Prepared {
        frame,
        occlusion,
        tracer,
    } = prepare(scene, tables, opts, record)?;
    let Frame {
        eye,
        forward,
        right,
        up,
        tan,
        aspect,
        ..
    } = frame;
    let (amp_loaded, occ_loaded) = (Mutex::new(HashSet::new()), Mutex::new(HashSet::new()));
    let levels = |volume, loaded| -> Vec<Level> {
        tracer
            .views
            .iter()
            .map(|v| Level {
                volume,
                grid: v.grid,
                level: v.level,
                scene,
                loaded,
            })
            .collect()
    };
    let amp = levels(&scene.amplitude, &amp_loaded);
    let occ = occlusion.map(|volume| levels(volume, &occ_loaded));
    let taken = AtomicU64::new(0);
    let skipped = AtomicU64::new(0);

    // Each row: its RGB bytes and opacities, and the bricks it reached (recording).
    type Row = Result<(Vec<u8>, Vec<f32>, HashSet<[usize; 3]>), RenderError>;
    let rows: Vec<Row> = (0..opts.height)
        .into_par_iter()
        .map(|py| {
            let mut rgb = vec![0u8; 3 * opts.width];
            let mut alpha = vec![0f32; opts.width];
            let mut ra: Vec<Reader> = amp.iter().map(Reader::new).collect();
            let mut ro: Option<Vec<Reader>> =
                occ.as_ref().map(|o| o.iter().map(Reader::new).collect());
            let (mut t_taken, mut t_skipped) = (0u64, 0u64);
            let mut reached = HashSet::new();
            for px in 0..opts.width {
                let sx = (2.0 * (px as f64 + 0.5) / opts.width as f64 - 1.0) * tan * aspect;
                let sy = (1.0 - 2.0 * (py as f64 + 0.5) / opts.height as f64) * tan;
                let d = norm([0, 1, 2].map(|a| forward[a] + sx * right[a] + sy * up[a]));
                let ray = tracer.trace(
                    &mut ra,
                    ro.as_deref_mut(),
                    eye,
                    d,
                    record.then_some(&mut reached),
                )?;
                for ch in 0..3 {
                    rgb[3 * px + ch] =
                        super::byte(ray.colour[ch] + (1.0 - ray.alpha) * opts.background[ch]);
                }
                alpha[px] = ray.alpha;
                t_taken += ray.taken;
                t_skipped += ray.skipped;
            }
            taken.fetch_add(t_taken, Ordering::Relaxed);
            skipped.fetch_add(t_skipped, Ordering::Relaxed);
            Ok((rgb, alpha, reached))
        })
        .collect();
    let mut image = Image {
        width: opts.width,
        height: opts.height,
        rgb: Vec::with_capacity(3 * opts.width * opts.height),
        alpha: Vec::with_capacity(opts.width * opts.height),
    };
    let mut reached = HashSet::new();
    for row in rows {
        let (rgb, alpha, r) = row?;
        image.rgb.extend(rgb);
        image.alpha.extend(alpha);
        reached.extend(r);
    }
    // Counted per volume read (amplitude, and occlusion when the TF classifies by it).
    let (bricks_total, bricks_visible, cells_per_level) =
        cut_counts(&tracer, 1 + occ.is_some() as u64);
    let count = |m: Mutex<HashSet<_>>| m.into_inner().unwrap_or_else(|e| e.into_inner()).len();
    let stats = RenderStats {
        level: tracer.cut.kmin,
        cells_per_level,
        bricks_total,
        bricks_visible,
        bricks_loaded: (count(amp_loaded) + count(occ_loaded)) as u64,
        bricks_uploaded: 0,
        pool_slots: None,
        samples_taken: taken.into_inner(),
        samples_skipped: skipped.into_inner(),
        frames: 1,
        seconds: start.elapsed().as_secs_f64(),
        device: format!("CPU ({} threads)", rayon::current_num_threads()),
        occlusion_on_demand: None,
    };
    Ok((image, stats, reached))
}
