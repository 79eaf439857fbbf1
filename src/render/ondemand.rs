//! Occlusion on demand: when a TF classifies by occlusion and the store has none for the
//! asked parameters, the renderer computes occlusion only for the bricks its rays reach (with
//! their halos), writes them into the store as a partial volume, and reuses them next time —
//! so a user can inspect a huge survey without a full pass first (thesis §7.4, "streaming
//! inspection").
//!
//! The partial volume is an ordinary occlusion volume (the same `occlusion` record as
//! `seisocc occlusion` writes, at the render's level) with `state: "partial"` and an
//! `on_demand` attribute listing the bricks computed and their min/max. Every brick is computed
//! by the CPU kernel over a window of its column clipped to the volume, so its values are
//! bit-identical to a full `seisocc occlusion` run with the same parameters. Other commands
//! refuse a partial volume; `seisocc occlusion --overwrite` replaces it with a complete one.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use ndarray::{s, Array3};
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{window, Boundary, BrickGrid, Encoding, Store, Volume, VolumeSpec, WriteLock};

use super::error::RenderError;
use crate::occlusion::{occlusion_into, record, resolve, Job, Params, Tile};
use crate::store::names;

/// A partial occlusion volume being filled in.
pub struct OnDemand {
    /// The writer's lock of the partial volume, held while it is filled in.
    _lock: WriteLock,
    store: Store,
    name: String,
    params: Params,
    level: usize,
    grid: BrickGrid,
    /// The attributes to write back (the record, state, and what is computed).
    attrs: Map<String, Value>,
    /// Computed bricks and their own (min, max), NaN where no voxel is valid.
    computed: BTreeMap<[usize; 3], [f32; 2]>,
}

/// A brick computed and its own (min, max).
type Computed = ([usize; 3], [f32; 2]);

/// The keys of an occlusion record that say which parameters made it.
const SAME: [&str; 6] = ["input", "range", "mapping", "mask", "boundary", "level"];

fn request(e: impl std::fmt::Display) -> RenderError {
    RenderError::Request(e.to_string())
}

/// What the store holds under the on-demand volume's name.
enum Existing {
    Absent,
    /// Complete, with the asked parameters: render from it.
    Complete,
    /// Partial, with the asked parameters: its attributes.
    Partial(Map<String, Value>),
}

/// Volume `name` against the record `rec` of the asked parameters; other parameters, and a
/// volume being computed (or interrupted), are refused.
fn existing(store: &Store, name: &str, rec: &Value) -> Result<Existing, RenderError> {
    if !store.exists(name) {
        return Ok(Existing::Absent);
    }
    let a = store.volume(name)?.attributes().clone();
    let theirs = a.get(names::OCCLUSION).cloned().unwrap_or(Value::Null);
    if SAME.iter().any(|k| theirs.get(*k) != rec.get(*k)) {
        return Err(request(format!(
            "the store has an occlusion volume '{name}' with other parameters ({theirs}): choose another --occlusion NAME"
        )));
    }
    match a.get(names::STATE).and_then(Value::as_str) {
        Some(names::PARTIAL) => Ok(Existing::Partial(a)),
        Some(names::COMPUTING) => Err(request(format!(
            "'{name}' is being computed, or its computation was interrupted: run `seisocc occlusion --overwrite`"
        ))),
        _ => Ok(Existing::Complete),
    }
}

impl OnDemand {
    /// The partial volume `job.name` for `job` (created when absent), or `None` when a complete
    /// volume with the same parameters exists (render from it). A volume of that name with other
    /// parameters is refused.
    pub fn open(path: &Path, job: &Job) -> Result<Option<OnDemand>, RenderError> {
        let store = Store::open_any(path)?;
        let (params, mask, range) = resolve(&store, job).map_err(request)?;
        let rec = record(job, &params, &mask, range).map_err(request)?;
        let amplitude = store.volume(&job.input)?;
        let grid = *amplitude.levels().get(job.level).ok_or_else(|| {
            request(format!(
                "level {}: the store has levels 0..{}",
                job.level,
                amplitude.levels().len() - 1
            ))
        })?;
        // A complete volume is read without its lock (its writer replaces it whole); a partial
        // one is written, by one process at a time, and looked at again once locked.
        if let Existing::Complete = existing(&store, &job.name, &rec)? {
            return Ok(None);
        }
        let lock = store.lock_volume(&job.name, job.break_lock)?;
        let mut computed = BTreeMap::new();
        let attrs = match existing(&store, &job.name, &rec)? {
            // Completed by another writer before the lock was this one's.
            Existing::Complete => return Ok(None),
            Existing::Partial(a) => {
                for entry in a["on_demand"]["computed"].as_array().into_iter().flatten() {
                    let f = |i: usize| entry[i].as_f64();
                    if let (Some(i), Some(j), Some(k)) = (f(0), f(1), f(2)) {
                        let r = [
                            f(3).unwrap_or(f64::NAN) as f32,
                            f(4).unwrap_or(f64::NAN) as f32,
                        ];
                        computed.insert([i as usize, j as usize, k as usize], r);
                    }
                }
                a
            }
            Existing::Absent => {
                let mut a = Map::new();
                a.insert(names::OCCLUSION.into(), rec);
                a.insert(names::BASE_LEVEL.into(), json!(job.level));
                a.insert(names::STATE.into(), json!(names::PARTIAL));
                store.create_volume(&VolumeSpec {
                    name: job.name.clone(),
                    grid: amplitude.levels()[0],
                    encoding: Encoding::F32,
                    codec: job.codec,
                    attributes: a.clone(),
                })?;
                a
            }
        };
        Ok(Some(OnDemand {
            _lock: lock,
            store,
            name: job.name.clone(),
            params,
            level: job.level,
            grid,
            attrs,
            computed,
        }))
    }

    /// Computes the bricks of `wanted` not yet computed; returns how many it computed.
    pub fn ensure(&mut self, wanted: &HashSet<[usize; 3]>) -> Result<u64, RenderError> {
        let mut by_column: BTreeMap<[usize; 2], Vec<usize>> = BTreeMap::new();
        for b in wanted.iter().filter(|b| !self.computed.contains_key(*b)) {
            by_column.entry([b[0], b[1]]).or_default().push(b[2]);
        }
        if by_column.is_empty() {
            return Ok(0);
        }
        let amplitude = self.store.volume(self.params_input())?;
        let out = self.store.volume(&self.name)?;
        let done: Vec<Vec<Computed>> = by_column
            .into_par_iter()
            .map(|(column, mut zs)| {
                zs.sort_unstable();
                self.column(&amplitude, &out, column, &zs)
            })
            .collect::<Result<_, _>>()?;
        let mut n = 0;
        for (b, r) in done.into_iter().flatten() {
            self.computed.insert(b, r);
            n += 1;
        }
        let list: Vec<Value> = self
            .computed
            .iter()
            .map(|(b, r)| json!([b[0], b[1], b[2], finite(r[0]), finite(r[1])]))
            .collect();
        self.attrs.insert(
            "on_demand".into(),
            json!({"level": self.level, "computed": list,
                   "note": "bricks computed by `seisocc render` for the rays that reached them: [i, j, k, min, max]"}),
        );
        self.store
            .set_volume_attributes(&self.name, self.attrs.clone())?;
        Ok(n)
    }

    fn params_input(&self) -> &str {
        self.attrs[names::OCCLUSION]["input"]
            .as_str()
            .unwrap_or(names::AMPLITUDE)
    }

    /// One column: the runs of consecutive bricks `zs` computed over windows of the column
    /// (grown by the radii, clipped to the volume), merged with what the column already holds.
    fn column(
        &self,
        amplitude: &Volume,
        out: &Volume,
        column: [usize; 2],
        zs: &[usize],
    ) -> Result<Vec<Computed>, RenderError> {
        let grid = self.grid;
        let b = grid.brick;
        let e = grid.extent([column[0], column[1], 0]);
        let (x0, y0) = (e[0].0, e[1].0);
        let (sx, sy) = (e[0].1 - x0, e[1].1 - y0);
        let had = self
            .computed
            .keys()
            .any(|k| k[0] == column[0] && k[1] == column[1]);
        let mut data = if had {
            out.read_region(self.level, [x0, y0, 0], [sx, sy, grid.shape[2]])?
        } else {
            Array3::from_elem([sx, sy, grid.shape[2]], f32::NAN)
        };
        let r = self.params.mask.radii;
        let source = amplitude.level(self.level);
        let mut done = Vec::new();
        let mut i = 0;
        while i < zs.len() {
            let mut j = i + 1;
            while j < zs.len() && zs[j] == zs[j - 1] + 1 {
                j += 1;
            }
            let (z0, z1) = (zs[i] * b, ((zs[j - 1] + 1) * b).min(grid.shape[2]));
            let want = [(x0, x0 + sx), (y0, y0 + sy), (z0, z1)];
            let span = |a: usize| {
                let lo = want[a].0.saturating_sub(r[a]);
                (lo, (want[a].1 + r[a]).min(grid.shape[a]) - lo)
            };
            let [(wx, nx), (wy, ny), (wz, nz)] = [span(0), span(1), span(2)];
            let origin = [wx as isize, wy as isize, wz as isize];
            let halo = window(&source, &grid, origin, [nx, ny, nz], Boundary::Invalid)?;
            let tile = Tile {
                data: halo.data.view(),
                origin,
                volume: grid.shape,
            };
            let view = data.slice_mut(s![.., .., z0..z1]);
            occlusion_into(&tile, &self.params, [x0, y0, z0], view, 1).map_err(request)?;
            for &k in &zs[i..j] {
                let brick = data.slice(s![.., .., k * b..((k + 1) * b).min(grid.shape[2])]);
                let range =
                    brick
                        .iter()
                        .filter(|v| v.is_finite())
                        .fold([f32::NAN; 2], |[lo, hi], &v| {
                            if lo.is_nan() {
                                [v, v]
                            } else {
                                [lo.min(v), hi.max(v)]
                            }
                        });
                done.push(([column[0], column[1], k], range));
            }
            i = j;
        }
        out.write_column(self.level, column, data.view())?;
        Ok(done)
    }

    /// The volume as it now is (reopened: it was written).
    pub fn volume(&self) -> Result<Volume, RenderError> {
        Ok(self.store.volume(&self.name)?)
    }

    /// Each brick's own (min, max) at the level, C order: computed bricks' own, [0, 1] for the
    /// rest (unknown: whatever rays reach has been computed).
    pub fn ranges(&self) -> Vec<[f32; 2]> {
        let n = self.grid.bricks();
        let mut out = vec![[0.0, 1.0]; n.iter().product()];
        for (b, r) in &self.computed {
            out[(b[0] * n[1] + b[1]) * n[2] + b[2]] = *r;
        }
        out
    }

    pub fn computed(&self) -> usize {
        self.computed.len()
    }
}

fn finite(x: f32) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}
