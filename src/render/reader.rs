//! Where the rays' samples come from: a level's bricks as a frame reads them (`Level`,
//! decoded on first use through the scene's LRU cache with their apron where the store has
//! faces, each recorded as loaded), and a row's readers (`Reader`) that keep the bricks they
//! last used and take trilinear samples with the corner rules the shader repeats.

use std::collections::HashSet;
use std::sync::{Arc, Mutex};

use ndarray::Array3;

use bricks::{BrickGrid, Volume};

use super::error::RenderError;
use super::scene::Scene;
use super::vector::V3;

/// What a frame decoded from the store, per volume: distinct (level, brick) pairs (two
/// threads missing one brick at once both decode it, and the cache may evict and reload).
#[derive(Default)]
pub(super) struct Loaded {
    pub bricks: Mutex<HashSet<(usize, [usize; 3])>>,
    /// Bricks whose stored faces were read for a neighbour's apron.
    pub faces: Mutex<HashSet<(usize, [usize; 3])>>,
}

impl Loaded {
    fn note(set: &Mutex<HashSet<(usize, [usize; 3])>>, key: (usize, [usize; 3])) {
        set.lock().unwrap_or_else(|e| e.into_inner()).insert(key);
    }

    pub fn counts(self) -> (usize, usize) {
        let n = |m: Mutex<HashSet<_>>| m.into_inner().unwrap_or_else(|e| e.into_inner()).len();
        (n(self.bricks), n(self.faces))
    }
}

/// One level's bricks as the rays read them: with their apron ([`bricks::faces`]) where the
/// level has stored faces, so that most samples read one brick.
pub(super) struct Level<'a> {
    pub volume: &'a Volume,
    pub grid: BrickGrid,
    pub level: usize,
    pub scene: &'a Scene,
    pub loaded: &'a Loaded,
    /// Whether the level has stored faces, so that its bricks come with their apron.
    apron: bool,
}

impl<'a> Level<'a> {
    pub fn new(
        (volume, scene): (&'a Volume, &'a Scene),
        grid: BrickGrid,
        level: usize,
        loaded: &'a Loaded,
    ) -> Self {
        Level {
            volume,
            grid,
            level,
            scene,
            loaded,
            apron: volume.has_faces(level),
        }
    }

    fn brick(&self, b: [usize; 3]) -> Result<Brick, RenderError> {
        let at = (&self.grid, self.level);
        load(self.scene, self.volume, at, b, self.apron, self.loaded)
    }
}

/// Cache key of brick `b` of `level` of `volume`: its name, with `/apron` for bricks with
/// their apron (the GPU uploads plain bricks from the same cache where a store has no faces)
/// and `/faces` for faces (no volume's name holds a `/`).
fn key(volume: &Volume, suffix: &str, level: usize, b: [usize; 3]) -> bricks::cache::BrickKey {
    (Arc::from(format!("{}{suffix}", volume.name())), level, b)
}

/// Brick `b` of `level` (of `grid`) through the scene's cache, decoded on first use and noted
/// in `loaded`; with `apron`, with its apron from the neighbours' stored faces.
pub(super) fn load(
    scene: &Scene,
    volume: &Volume,
    (grid, level): (&BrickGrid, usize),
    b: [usize; 3],
    apron: bool,
    loaded: &Loaded,
) -> Result<Brick, RenderError> {
    if !apron {
        return Ok(scene.cache.get_or_load(key(volume, "", level, b), || {
            Loaded::note(&loaded.bricks, (level, b));
            volume.read_brick(level, b).map(|o| o.map(Arc::new))
        })?);
    }
    Ok(scene
        .cache
        .get_or_load(key(volume, "/apron", level, b), || {
            Loaded::note(&loaded.bricks, (level, b));
            let Some(own) = volume.read_brick(level, b)? else {
                return Ok(None);
            };
            let apron = bricks::faces::with_apron(grid, b, &own, |n| {
                scene
                    .cache
                    .get_or_load(key(volume, "/faces", level, n), || {
                        Loaded::note(&loaded.faces, (level, n));
                        volume.read_faces(level, n).map(|o| o.map(Arc::new))
                    })
            })?;
            Ok(Some(Arc::new(apron)))
        })?)
}

/// A decoded brick (None: not stored, every voxel invalid).
pub(super) type Brick = Option<Arc<Array3<f32>>>;

/// A row of rays' view of one volume: the brick read last (most samples stay in it) and the
/// few others the row has crossed, so that the shared cache's lock is rarely taken.
pub(super) struct Reader<'a, 'b> {
    level: &'b Level<'a>,
    at: Option<[usize; 3]>,
    data: Brick,
    seen: Vec<([usize; 3], Brick)>,
}

/// Bricks a row keeps at hand.
const SEEN: usize = 32;

impl<'a, 'b> Reader<'a, 'b> {
    pub fn new(level: &'b Level<'a>) -> Self {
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
    pub fn sample(&mut self, u: V3) -> Result<f32, RenderError> {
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
        // Most samples have all eight corners in one brick (with its apron, where the level
        // has one, every sample does): index its voxels directly.
        let idx = base.map(|i| i / b);
        let apron = self.level.apron;
        let crossing = (0..3).any(|a| base[a] + 1 >= (idx[a] + 1) * b);
        let inside = (!crossing || apron) && (0..3).all(|a| base[a] + 1 < n[a]);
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
            let mut c = [
                s[o],
                s[o + 1],
                s[o + sy],
                s[o + sy + 1],
                s[o + sx],
                s[o + sx + 1],
                s[o + sx + sy],
                s[o + sx + sy + 1],
            ];
            if crossing {
                // Across bricks a corner of weight 0 is not read (as below).
                for (k, v) in c.iter_mut().enumerate() {
                    if (0..3).any(|a| (k >> (2 - a)) & 1 == 1 && f[a] == 0.0) {
                        *v = 0.0;
                    }
                }
            }
            if c.iter().any(|v| !v.is_finite()) {
                return Ok(f32::NAN);
            }
            return Ok(trilinear(c, f));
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
        Ok(trilinear(c, f))
    }
}

/// The trilinear blend of eight corners (index bits: inline, crossline, sample) at fractions f.
#[inline(always)]
fn trilinear(c: [f32; 8], f: [f32; 3]) -> f32 {
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x0 = lerp(lerp(c[0], c[1], f[2]), lerp(c[2], c[3], f[2]), f[1]);
    let x1 = lerp(lerp(c[4], c[5], f[2]), lerp(c[6], c[7], f[2]), f[1]);
    lerp(x0, x1, f[0])
}
