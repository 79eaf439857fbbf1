//! The march of one ray — the CPU twin of `shaders/raycast.wgsl`, which repeats it step for
//! step: through the clip box cell by cell of the LOD cut ([`super::lod`]), each cell on its
//! level's sample grid t0 + (k + ½)·step, jumping over bricks the TF leaves transparent (or, in
//! MIP, bricks whose maximum cannot raise the ray's; in iso mode, bricks wholly on the side of
//! the iso value the ray is on), compositing front to back with optional Phong shading from
//! central differences, and stopping at the first opaque cutting plane. Iso mode stops at the
//! first crossing of the iso value between two samples instead, placed by linear interpolation
//! and always shaded.

use std::collections::HashSet;

use bricks::BrickGrid;

use super::error::RenderError;
use super::lod::{nudge, Cut};
use super::reader::Reader;
use super::tf::Tables;
use super::vector::{dot, V3};

/// How samples become a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Front-to-back compositing of the TF's colours and opacities.
    Composite,
    /// Maximum intensity projection: the largest intensity along the ray, through the colour
    /// map (samples the TF makes transparent included; invalid ones not).
    Mip,
    /// The first crossing of an iso value (`RenderOptions::iso`, amplitude units),
    /// opaque, in the colour map's colour of that value, Phong-shaded.
    Iso,
}

/// Where a brick's samples lie against the iso value (its conservative range): all below,
/// some on either side, all at or above, or none valid. The GPU reads it as the brick flag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub(super) enum IsoSide {
    Below = 0,
    Spans = 1,
    Above = 2,
    Empty = 3,
}

impl IsoSide {
    pub fn of(range: [f32; 2], iso: f32) -> IsoSide {
        if range[0].is_nan() {
            IsoSide::Empty
        } else if range[1] < iso {
            IsoSide::Below
        } else if range[0] >= iso {
            IsoSide::Above
        } else {
            IsoSide::Spans
        }
    }
}

/// The last sample an iso ray passed: its side, its value when it was read (a skipped brick's
/// side is known without one) and its ray parameter.
#[derive(Clone, Copy, Debug)]
struct Previous {
    side: IsoSide,
    value: Option<f32>,
    t: f64,
}

/// An opaque cutting plane: `axis` (0 inline, 1 crossline, 2 samples) at a level-0 voxel
/// coordinate (voxel centres at integers).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Plane {
    pub axis: usize,
    pub at: f64,
}

/// What a ray gives.
#[derive(Clone, Copy, Debug)]
pub(super) struct Traced {
    pub colour: [f32; 3],
    pub alpha: f32,
    pub taken: u64,
    pub skipped: u64,
    /// Iso mode: the ray parameter (world distance) of the surface; ∞ where none.
    pub depth: f64,
}

/// One level of the cut as rays read it.
pub(super) struct View {
    pub level: usize,
    pub grid: BrickGrid,
    /// World size of a voxel of this level, per axis (2^level level-0 voxels).
    pub vs: V3,
    /// The sample spacing along rays in this level's cells.
    pub step: f64,
    /// The TF, opacities corrected for this level's step.
    pub tables: Tables,
    /// Bricks the TF leaves any opacity in.
    pub visible: Vec<bool>,
    /// MIP: each brick's largest intensity (conservative, as `visible`).
    pub brick_max: Vec<f32>,
    /// Iso mode: each brick against the iso value (conservative, as `visible`).
    pub iso_side: Vec<IsoSide>,
}

impl View {
    /// The brick of continuous voxel coordinates u (by the floor, as samples read corners).
    fn brick_of(&self, u: V3) -> ([usize; 3], usize) {
        let (b, nb) = (self.grid.brick, self.grid.bricks());
        // Called for every sample: an array literal of direct calls, which always inlines.
        let axis = |a: usize| {
            ((u[a].clamp(0.0, (self.grid.shape[a] - 1) as f64) as usize) / b).min(nb[a] - 1)
        };
        let bi = [axis(0), axis(1), axis(2)];
        (bi, (bi[0] * nb[1] + bi[1]) * nb[2] + bi[2])
    }

    /// Adds the bricks holding the corners a trilinear sample at u reads (as [`Reader::sample`]
    /// picks them).
    fn corner_bricks(&self, u: V3, out: &mut HashSet<[usize; 3]>) {
        let (n, b) = (self.grid.shape, self.grid.brick);
        let mut axes = [[0usize; 2]; 3];
        for a in 0..3 {
            let x = u[a].clamp(0.0, (n[a] - 1) as f64);
            let i = (x as usize).min(n[a].saturating_sub(2));
            axes[a] = [i / b, (i + 1).min(n[a] - 1) / b];
        }
        for c in 0..8 {
            out.insert([0, 1, 2].map(|a| axes[a][(c >> (2 - a)) & 1]));
        }
    }

    /// The ray parameter at which it leaves brick `bi`'s region of samples.
    fn exit(&self, bi: [usize; 3], eye: V3, d: V3) -> f64 {
        let (b, nb) = (self.grid.brick, self.grid.bricks());
        let mut exit = f64::INFINITY;
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                continue;
            }
            let edge = if d[a] > 0.0 {
                (bi[a] + 1 < nb[a]).then(|| ((bi[a] + 1) * b) as f64)
            } else {
                (bi[a] > 0).then(|| (bi[a] * b) as f64)
            };
            if let Some(edge) = edge {
                exit = exit.min(((edge + 0.5) * self.vs[a] - eye[a]) / d[a]);
            }
        }
        exit
    }

    /// Continuous voxel coordinates (of this level) of a world point.
    fn voxel_of(&self, w: V3) -> V3 {
        [0, 1, 2].map(|a| w[a] / self.vs[a] - 0.5)
    }

    /// The unit gradient of the amplitude at u (central differences), or None where it is
    /// flat or invalid.
    fn normal(&self, r: &mut Reader, u: V3) -> Result<Option<V3>, RenderError> {
        let mut g = [0.0; 3];
        for a in 0..3 {
            let (mut lo, mut hi) = (u, u);
            lo[a] -= 1.0;
            hi[a] += 1.0;
            let (l, h) = (r.sample(lo)?, r.sample(hi)?);
            if !(l.is_finite() && h.is_finite()) {
                return Ok(None);
            }
            g[a] = (h - l) as f64 / (2.0 * self.vs[a]);
        }
        let len = dot(g, g).sqrt();
        Ok((len > 0.0).then(|| g.map(|x| x / len)))
    }
}

/// Everything a frame's rays share.
pub(super) struct Tracer {
    /// The cut's levels, from its finest up.
    pub views: Vec<View>,
    pub cut: Cut,
    /// World distance by which a ray at a cell's face is nudged to find the cell it enters.
    pub eps: f64,
    /// The clip box in world units: [lo, hi) per axis.
    pub clip: [[f64; 2]; 3],
    pub planes: Vec<Plane>,
    /// World size of a level-0 voxel, per axis (planes are in level-0 voxels).
    pub spacing: V3,
    pub intensity: (f32, f32),
    pub mode: Mode,
    /// Iso mode's value, amplitude units.
    pub iso: f32,
    pub shading: bool,
    pub skip: bool,
    pub colormap: crate::util::colormap::Colormap,
    /// The light: a headlight, along −(view direction).
    pub light: V3,
}

fn at(eye: V3, d: V3, t: f64) -> V3 {
    [0, 1, 2].map(|a| eye[a] + t * d[a])
}

impl Tracer {
    fn intensity(&self, v: f32) -> f32 {
        ((v - self.intensity.0) * self.intensity.1).clamp(0.0, 1.0)
    }

    /// Two-sided Phong with a headlight: ambient, diffuse, specular.
    fn phong(&self, c: &mut [f32; 4], n: V3) {
        let nl = dot(n, self.light).abs() as f32;
        let f = 0.3 + 0.7 * nl;
        let spec = 0.25 * nl.powi(24);
        for ch in c.iter_mut().take(3) {
            *ch = (*ch * f + spec).min(1.0);
        }
    }

    /// Where the iso value is crossed between the previous sample `p` and the sample `(t, v)`
    /// on the other side: by linear interpolation of their values (the previous one read now
    /// when the ray skipped past it; at `t` if it reads invalid).
    fn iso_hit(
        &self,
        r: &mut Reader,
        view: &View,
        eye: V3,
        d: V3,
        p: Previous,
        (t, v): (f64, f32),
    ) -> Result<f64, RenderError> {
        let pv = match p.value {
            Some(x) => x,
            None => r.sample(view.voxel_of(at(eye, d, p.t)))?,
        };
        if !pv.is_finite() || pv == v {
            return Ok(t);
        }
        let f = ((self.iso - pv) as f64 / (v - pv) as f64).clamp(0.0, 1.0);
        Ok(p.t + f * (t - p.t))
    }

    /// The surface's colour at world point `w`: the colour map at the iso value, shaded by the
    /// gradient there (unshaded where it is flat or invalid).
    fn iso_colour(&self, r: &mut Reader, view: &View, w: V3) -> Result<[f32; 3], RenderError> {
        let rgb = self.colormap.rgb(self.intensity(self.iso) as f64);
        let mut c = [rgb[0] as f32, rgb[1] as f32, rgb[2] as f32, 1.0];
        if let Some(n) = view.normal(r, view.voxel_of(w))? {
            self.phong(&mut c, n);
        }
        Ok([c[0], c[1], c[2]])
    }

    /// Traces one ray from `eye` along unit `d`, reading level `kmin + i` through `ra[i]` (and
    /// `ro[i]` for the occlusion). Kept out of its callers, so that its own small helpers are
    /// inlined into the march (inlined into a row's loop, the march's array maps were left as
    /// calls).
    #[inline(never)]
    pub fn trace(
        &self,
        ra: &mut [Reader],
        mut ro: Option<&mut [Reader]>,
        eye: V3,
        d: V3,
        mut record: Option<&mut HashSet<[usize; 3]>>,
    ) -> Result<Traced, RenderError> {
        let mut out = Traced {
            colour: [0.0; 3],
            alpha: 0.0,
            taken: 0,
            skipped: 0,
            depth: f64::INFINITY,
        };
        let mut prev: Option<Previous> = None;
        // The ray against the clip box.
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            let [lo, hi] = self.clip[a];
            if d[a].abs() < 1e-12 {
                if eye[a] < lo || eye[a] >= hi {
                    return Ok(out);
                }
                continue;
            }
            let (ta, tb) = ((lo - eye[a]) / d[a], (hi - eye[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t1 <= t0 {
            return Ok(out);
        }
        // The first cutting plane the ray meets inside the box ends it.
        let plane = self
            .planes
            .iter()
            .filter_map(|p| {
                let w = (p.at + 0.5) * self.spacing[p.axis];
                let t = (w - eye[p.axis]) / d[p.axis];
                (d[p.axis].abs() > 1e-12 && t >= t0 && t < t1).then_some(t)
            })
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.min(t))));
        let t_end = plane.unwrap_or(t1);
        let mut best = f32::NEG_INFINITY;
        // Cell by cell: [ta, tb) in one cell of the cut, sampled on its level's grid.
        let mut ta = t0;
        while ta < t_end {
            let cell = self.cut.cell_at(at(eye, d, ta), d, self.eps);
            let vi = cell.view;
            let view = &self.views[vi];
            // At least a nudge on, so that every cell moves the ray on (in the shader's f32 too).
            let tb = cell.exit(eye, d).max(ta + nudge(self.eps, ta)).min(t_end);
            // The first sample of this level's grid at or past t.
            let first = |t: f64| ((t - t0) / view.step - 0.5).ceil().max(0.0) as u64;
            let (mut k, end) = (first(ta), first(tb));
            ta = tb;
            while k < end {
                let t = t0 + (k as f64 + 0.5) * view.step;
                let u = view.voxel_of(at(eye, d, t));
                let (bi, flat) = view.brick_of(u);
                let skippable = match self.mode {
                    Mode::Composite => !view.visible[flat],
                    Mode::Mip => view.brick_max[flat] <= best,
                    // Not where the ray crosses into it: that crossing is sampled.
                    Mode::Iso => match (view.iso_side[flat], prev) {
                        (IsoSide::Spans, _) => false,
                        (IsoSide::Empty, _) | (_, None) => true,
                        (side, Some(p)) => p.side == side,
                    },
                };
                if self.skip && skippable {
                    // The first sample at or past the exit (rounding that leaves it inside
                    // lands here again and moves on by one).
                    let exit = view.exit(bi, eye, d);
                    let next = if exit.is_finite() {
                        first(exit).max(k + 1)
                    } else {
                        end
                    }
                    .min(end);
                    out.skipped += next - k;
                    if self.mode == Mode::Iso {
                        let side = view.iso_side[flat];
                        prev = (side != IsoSide::Empty).then(|| Previous {
                            side,
                            value: None,
                            t: t0 + ((next - 1) as f64 + 0.5) * view.step,
                        });
                    }
                    k = next;
                    continue;
                }
                out.taken += 1;
                k += 1;
                if let Some(r) = record.as_deref_mut() {
                    // The bricks of the sample's eight corners; nothing composited.
                    view.corner_bricks(u, r);
                    continue;
                }
                let v = ra[vi].sample(u)?;
                if !v.is_finite() {
                    prev = None;
                    continue;
                }
                if self.mode == Mode::Iso {
                    let side = if v >= self.iso {
                        IsoSide::Above
                    } else {
                        IsoSide::Below
                    };
                    if let Some(p) = prev.filter(|p| p.side != side) {
                        let hit = self.iso_hit(&mut ra[vi], view, eye, d, p, (t, v))?;
                        out.depth = hit;
                        out.colour = self.iso_colour(&mut ra[vi], view, at(eye, d, hit))?;
                        out.alpha = 1.0;
                        return Ok(out);
                    }
                    prev = Some(Previous {
                        side,
                        value: Some(v),
                        t,
                    });
                    continue;
                }
                let i = self.intensity(v);
                if self.mode == Mode::Mip {
                    best = best.max(i);
                    continue;
                }
                let o = match ro.as_deref_mut() {
                    Some(r) => {
                        let o = r[vi].sample(u)?;
                        if !o.is_finite() {
                            continue;
                        }
                        o.clamp(0.0, 1.0)
                    }
                    None => 0.0,
                };
                let mut c = view.tables.lookup(i, o);
                if c[3] <= 0.0 {
                    continue;
                }
                if self.shading {
                    if let Some(n) = view.normal(&mut ra[vi], u)? {
                        self.phong(&mut c, n);
                    }
                }
                let weight = (1.0 - out.alpha) * c[3];
                for (o, c) in out.colour.iter_mut().zip(c) {
                    *o += weight * c;
                }
                out.alpha += weight;
                if out.alpha > 0.995 {
                    return Ok(out);
                }
            }
        }
        if self.mode == Mode::Mip {
            if best.is_finite() {
                out.colour = self.colormap.rgb(best as f64).map(|c| c as f32);
                out.alpha = 1.0;
            }
            return Ok(out);
        }
        // The cutting plane, opaque, coloured by its amplitude (at the level of its cell).
        if let Some(t) = plane {
            let p = at(eye, d, t);
            let vi = self.cut.cell_at(p, d, self.eps).view;
            let v = ra[vi].sample(self.views[vi].voxel_of(p))?;
            if v.is_finite() {
                let c = self.colormap.rgb(self.intensity(v) as f64);
                let weight = 1.0 - out.alpha;
                for (o, c) in out.colour.iter_mut().zip(c) {
                    *o += weight * c as f32;
                }
                out.alpha = 1.0;
            }
        }
        Ok(out)
    }
}
