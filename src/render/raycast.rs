//! The CPU reference raycaster: an orbit camera around the survey in its true proportions,
//! front-to-back compositing with early ray termination, trilinear samples, opacity corrected
//! for the step, and empty-space skipping by brick: a brick whose conservative (amplitude,
//! occlusion) rectangle has no opacity in the TF (one summed-area-table query) is jumped over
//! to the ray's exit from it (slab intersection, thesis §7.4). Samples sit on one regular grid
//! along each ray whether or not bricks are skipped, and a skipped sample would have been
//! transparent, so skipping never changes the picture. Bricks are decoded only when a ray
//! samples them (through the scene's LRU cache), so a sparse TF loads few.
//!
//! The level of detail is chosen per frame: the coarsest level whose voxels are no larger than
//! a pixel's footprint at the survey's centre × `quality`.

use std::collections::HashSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use ndarray::Array3;
use rayon::prelude::*;

use bricks::{BrickGrid, Volume};

use super::tf::Tables;
use super::{BrickRanges, RenderError, Scene};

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
        }
    }
}

/// What a frame cost; the `--stats` JSON.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    pub level: usize,
    pub bricks_total: u64,
    /// Bricks the TF leaves any opacity in (empty-space skipping keeps the rest out).
    pub bricks_visible: u64,
    /// Distinct bricks decoded from the store (visible ones, and the neighbours whose first
    /// voxels their trilinear samples reach).
    pub bricks_loaded: u64,
    /// Bricks sent to a GPU (none on the CPU).
    pub bricks_uploaded: u64,
    pub samples_taken: u64,
    /// Samples on the rays' grid jumped over in transparent bricks.
    pub samples_skipped: u64,
    /// Passes until nothing was missing (the CPU loads what it needs within one).
    pub frames: u64,
    pub seconds: f64,
    pub device: String,
}

/// An RGB image, rows top to bottom.
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// Accumulated opacity per pixel.
    pub alpha: Vec<f32>,
}

/// A point or direction in world units.
pub type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}

/// One level's bricks as the rays read them.
struct Level<'a> {
    volume: &'a Volume,
    grid: BrickGrid,
    level: usize,
    scene: &'a Scene,
    /// Bricks decoded for this frame (distinct: two threads missing one brick at once both
    /// decode it, and the cache may evict and reload).
    loaded: &'a Mutex<HashSet<[usize; 3]>>,
}

impl Level<'_> {
    fn brick(&self, b: [usize; 3]) -> Result<Brick, RenderError> {
        let key = (Arc::<str>::from(self.volume.name()), self.level, b);
        Ok(self.scene.cache.get_or_load(key, || {
            self.loaded
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(b);
            self.volume
                .read_brick(self.level, b)
                .map(|o| o.map(Arc::new))
        })?)
    }
}

/// A decoded brick (None: not stored, every voxel invalid).
type Brick = Option<Arc<Array3<f32>>>;

/// A row of rays' view of one volume: the brick read last (most samples stay in it) and the
/// few others the row has crossed, so that the shared cache's lock is rarely taken.
struct Reader<'a, 'b> {
    level: &'b Level<'a>,
    at: Option<[usize; 3]>,
    data: Brick,
    seen: Vec<([usize; 3], Brick)>,
}

/// Bricks a row keeps at hand.
const SEEN: usize = 32;

impl<'a, 'b> Reader<'a, 'b> {
    fn new(level: &'b Level<'a>) -> Self {
        Reader {
            level,
            at: None,
            data: None,
            seen: Vec::new(),
        }
    }

    fn switch(&mut self, idx: [usize; 3]) -> Result<(), RenderError> {
        let data = match self.seen.iter().find(|(i, _)| *i == idx) {
            Some((_, d)) => d.clone(),
            None => {
                let d = self.level.brick(idx)?;
                if self.seen.len() == SEEN {
                    self.seen.remove(0);
                }
                self.seen.push((idx, d.clone()));
                d
            }
        };
        self.data = data;
        self.at = Some(idx);
        Ok(())
    }

    fn voxel(&mut self, p: [usize; 3]) -> Result<f32, RenderError> {
        let b = self.level.grid.brick;
        let idx = [p[0] / b, p[1] / b, p[2] / b];
        if self.at != Some(idx) {
            self.switch(idx)?;
        }
        Ok(match &self.data {
            Some(d) => d[[p[0] - idx[0] * b, p[1] - idx[1] * b, p[2] - idx[2] * b]],
            None => f32::NAN,
        })
    }

    /// Trilinear sample at continuous voxel coordinates (voxel centres at integers); NaN when
    /// a corner is invalid.
    fn sample(&mut self, u: V3) -> Result<f32, RenderError> {
        let n = self.level.grid.shape;
        let b = self.level.grid.brick;
        let mut base = [0usize; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            let x = u[a].clamp(0.0, (n[a] - 1) as f64);
            // x ≥ 0: truncation is the floor (and no libm call).
            let i = (x as usize).min(n[a].saturating_sub(2));
            base[a] = i;
            f[a] = if n[a] > 1 { (x - i as f64) as f32 } else { 0.0 };
        }
        // Most samples have all eight corners in one brick: index its voxels directly.
        let idx = base.map(|i| i / b);
        let inside = (0..3).all(|a| base[a] + 1 < (idx[a] + 1) * b && base[a] + 1 < n[a]);
        if inside {
            if self.at != Some(idx) {
                self.switch(idx)?;
            }
            let Some(d) = &self.data else {
                return Ok(f32::NAN);
            };
            let s = d.as_slice().expect("bricks are in standard layout");
            let (sy, sx) = (d.shape()[2], d.shape()[1] * d.shape()[2]);
            let o =
                (base[0] - idx[0] * b) * sx + (base[1] - idx[1] * b) * sy + base[2] - idx[2] * b;
            let c = [
                s[o],
                s[o + 1],
                s[o + sy],
                s[o + sy + 1],
                s[o + sx],
                s[o + sx + 1],
                s[o + sx + sy],
                s[o + sx + sy + 1],
            ];
            if c.iter().any(|v| !v.is_finite()) {
                return Ok(f32::NAN);
            }
            let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
            let x0 = lerp(lerp(c[0], c[1], f[2]), lerp(c[2], c[3], f[2]), f[1]);
            let x1 = lerp(lerp(c[4], c[5], f[2]), lerp(c[6], c[7], f[2]), f[1]);
            return Ok(lerp(x0, x1, f[0]));
        }
        let mut c = [0f32; 8];
        for (k, v) in c.iter_mut().enumerate() {
            let d = [k >> 2, (k >> 1) & 1, k & 1];
            let p = [0, 1, 2].map(|a| (base[a] + d[a]).min(n[a] - 1));
            let w = (0..3).all(|a| d[a] == 0 || f[a] > 0.0);
            // A corner of weight 0 (an axis of one voxel, or a sample on the last voxel) is
            // not read.
            *v = if w { self.voxel(p)? } else { 0.0 };
            if !v.is_finite() {
                return Ok(f32::NAN);
            }
        }
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x0 = lerp(lerp(c[0], c[1], f[2]), lerp(c[2], c[3], f[2]), f[1]);
        let x1 = lerp(lerp(c[4], c[5], f[2]), lerp(c[6], c[7], f[2]), f[1]);
        Ok(lerp(x0, x1, f[0]))
    }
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

/// Renders one frame on the CPU.
pub fn render_cpu(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
) -> Result<(Image, RenderStats), RenderError> {
    let start = Instant::now();
    let levels = scene.amplitude.levels().to_vec();
    let n0 = levels[0].shape;
    let sp = scene.spacing;
    let frame = Frame::new(scene, opts);
    let Frame {
        extent,
        radius,
        eye,
        forward,
        right,
        up,
        tan,
        aspect,
    } = frame;
    let cam = opts.camera;
    // LOD: a pixel's footprint at the centre's distance.
    let footprint = cam.distance * radius * 2.0 * tan / opts.height as f64;
    let vmin = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let level = opts.level.unwrap_or_else(|| {
        (0..levels.len())
            .rev()
            .find(|&k| vmin * (1u64 << k) as f64 <= footprint * opts.quality)
            .unwrap_or(0)
    });
    if level >= levels.len() {
        return Err(RenderError::Request(format!(
            "--level {level}: the store has levels 0..{}",
            levels.len() - 1
        )));
    }
    let grid = levels[level];
    let scale = (1u64 << level) as f64;
    // Voxel size of this level per axis (the level's voxels average 2^k of level 0's).
    let vs = [0, 1, 2].map(|a| n0[a] as f64 * sp[a] / grid.shape[a] as f64);
    let step = vmin * scale / opts.samples_per_voxel;
    // Opacities are per level-0 voxel of travel: corrected for the step once, in the table.
    let exponent = (step / vmin) as f32;
    let corrected = tables.corrected(exponent);
    let (lo, inv) = scene.intensity_map();

    let (amp_loaded, occ_loaded) = (Mutex::new(HashSet::new()), Mutex::new(HashSet::new()));
    let amp = Level {
        volume: &scene.amplitude,
        grid,
        level,
        scene,
        loaded: &amp_loaded,
    };
    let occ = match &scene.occlusion {
        Some(o) if o.levels().len() > level && o.levels()[level].shape == grid.shape => Some(Level {
            volume: o,
            grid,
            level,
            scene,
            loaded: &occ_loaded,
        }),
        Some(_) => {
            return Err(RenderError::Request(format!(
                "the occlusion volume has no level {level} matching the amplitude's (compute it at a finer level, or pass --level)"
            )))
        }
        None => None,
    };
    // Visible bricks: any opacity over their conservative rectangle.
    let amp_ranges = BrickRanges::read(&scene.store, scene.amplitude.name(), level, &grid)?;
    let occ_ranges = match &scene.occlusion {
        Some(o) => Some(BrickRanges::read(&scene.store, o.name(), level, &grid)?),
        None => None,
    };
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
                None => [0.0, 0.0],
            };
            tables.any_opacity(ia, io)
        })
        .collect();
    let nb = grid.bricks();
    let b = grid.brick;
    let taken = AtomicU64::new(0);
    let skipped = AtomicU64::new(0);

    // Each row: its RGB bytes and opacities.
    type Row = Result<(Vec<u8>, Vec<f32>), RenderError>;
    let rows: Vec<Row> = (0..opts.height)
        .into_par_iter()
        .map(|py| {
            let mut rgb = vec![0u8; 3 * opts.width];
            let mut alpha = vec![0f32; opts.width];
            let mut ra = Reader::new(&amp);
            let mut ro = occ.as_ref().map(Reader::new);
            let (mut t_taken, mut t_skipped) = (0u64, 0u64);
            for px in 0..opts.width {
                let sx = (2.0 * (px as f64 + 0.5) / opts.width as f64 - 1.0) * tan * aspect;
                let sy = (1.0 - 2.0 * (py as f64 + 0.5) / opts.height as f64) * tan;
                let d = norm([0, 1, 2].map(|a| forward[a] + sx * right[a] + sy * up[a]));
                let mut colour = [0f32; 3];
                let mut a_acc = 0f32;
                // The ray against the survey's box [0, extent).
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for a in 0..3 {
                    if d[a].abs() < 1e-12 {
                        if eye[a] < 0.0 || eye[a] >= extent[a] {
                            t1 = -1.0;
                        }
                        continue;
                    }
                    let (ta, tb) = ((0.0 - eye[a]) / d[a], (extent[a] - eye[a]) / d[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
                if t1 > t0 {
                    // Samples at t0 + (k + ½)·step.
                    let count = ((t1 - t0) / step).floor() as u64;
                    let mut k = 0u64;
                    while k < count {
                        let t = t0 + (k as f64 + 0.5) * step;
                        let w = [0, 1, 2].map(|a| eye[a] + t * d[a]);
                        // Continuous voxel coordinates of this level (centres at integers).
                        let u = [0, 1, 2].map(|a| w[a] / vs[a] - 0.5);
                        let bi = [0, 1, 2].map(|a| {
                            ((u[a].clamp(0.0, (grid.shape[a] - 1) as f64) as usize) / b)
                                .min(nb[a] - 1)
                        });
                        let flat = (bi[0] * nb[1] + bi[1]) * nb[2] + bi[2];
                        if opts.skip && !visible[flat] {
                            // Jump to the first sample past this brick's region of u.
                            let mut exit = f64::INFINITY;
                            for a in 0..3 {
                                if d[a].abs() < 1e-12 {
                                    continue;
                                }
                                let lo = if bi[a] == 0 {
                                    f64::NEG_INFINITY
                                } else {
                                    (bi[a] * b) as f64
                                };
                                let hi = if bi[a] + 1 == nb[a] {
                                    f64::INFINITY
                                } else {
                                    ((bi[a] + 1) * b) as f64
                                };
                                let edge = if d[a] > 0.0 { hi } else { lo };
                                if edge.is_finite() {
                                    exit = exit.min(((edge + 0.5) * vs[a] - eye[a]) / d[a]);
                                }
                            }
                            // The first sample at or past the exit (rounding that leaves it
                            // inside lands here again and moves on by one).
                            let next = if exit.is_finite() {
                                (((exit - t0) / step - 0.5).ceil().max(0.0) as u64).max(k + 1)
                            } else {
                                count
                            };
                            let next = next.min(count);
                            t_skipped += next - k;
                            k = next;
                            continue;
                        }
                        t_taken += 1;
                        k += 1;
                        let v = ra.sample(u)?;
                        if !v.is_finite() {
                            continue;
                        }
                        let o = match &mut ro {
                            Some(r) => {
                                let o = r.sample(u)?;
                                if !o.is_finite() {
                                    continue;
                                }
                                o.clamp(0.0, 1.0)
                            }
                            None => 0.0,
                        };
                        let c = corrected.lookup(((v - lo) * inv).clamp(0.0, 1.0), o);
                        if c[3] <= 0.0 {
                            continue;
                        }
                        let weight = (1.0 - a_acc) * c[3];
                        for ch in 0..3 {
                            colour[ch] += weight * c[ch];
                        }
                        a_acc += weight;
                        if a_acc > 0.995 {
                            break;
                        }
                    }
                }
                for ch in 0..3 {
                    rgb[3 * px + ch] =
                        super::byte(colour[ch] + (1.0 - a_acc) * opts.background[ch]);
                }
                alpha[px] = a_acc;
            }
            taken.fetch_add(t_taken, Ordering::Relaxed);
            skipped.fetch_add(t_skipped, Ordering::Relaxed);
            Ok((rgb, alpha))
        })
        .collect();
    let mut image = Image {
        width: opts.width,
        height: opts.height,
        rgb: Vec::with_capacity(3 * opts.width * opts.height),
        alpha: Vec::with_capacity(opts.width * opts.height),
    };
    for row in rows {
        let (rgb, alpha) = row?;
        image.rgb.extend(rgb);
        image.alpha.extend(alpha);
    }
    // Counted per volume read (amplitude, and occlusion when the TF classifies by it).
    let volumes = 1 + occ.is_some() as u64;
    let stats = RenderStats {
        level,
        bricks_total: grid.brick_count() as u64 * volumes,
        bricks_visible: visible.iter().filter(|v| **v).count() as u64 * volumes,
        bricks_loaded: (amp_loaded
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .len()
            + occ_loaded
                .into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .len()) as u64,
        bricks_uploaded: 0,
        samples_taken: taken.into_inner(),
        samples_skipped: skipped.into_inner(),
        frames: 1,
        seconds: start.elapsed().as_secs_f64(),
        device: format!("CPU ({} threads)", rayon::current_num_threads()),
    };
    Ok((image, stats))
}
