//! The counting: a [`Plan`] checks a request against the store (volumes, attributes, level,
//! region) and lists the bricks to visit; [`Plan::run`] reads them in parallel into per-thread
//! histograms and merges those.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use ndarray::{s, Zip};
use rayon::prelude::*;
use serde_json::Value;

use bricks::{BrickGrid, BrickIndex, Store, Volume};

use super::bins::{bin_of, intensity, Spectrum, SpectrumOptions, HISTOGRAM_BUDGET, MAX_BINS};
use super::error::SpectrumError;
use crate::store::names;
use crate::store::region::{RegionSpec, VoxelRegion};
use crate::util::per_thread::PerThread;

/// A checked request: the volumes opened, the level and bricks chosen. [`Plan::run`] counts.
pub struct Plan {
    store: PathBuf,
    name: String,
    input: String,
    occlusion: Volume,
    amplitude: Volume,
    bins: usize,
    range: (f64, f64),
    level: usize,
    region: Option<VoxelRegion>,
    /// The region at `level` (the whole level without one).
    at_level: VoxelRegion,
    bricks: Vec<BrickIndex>,
    parameters: Value,
}

impl Plan {
    /// Opens the volumes and checks the options against them.
    pub fn new(store: &Store, options: &SpectrumOptions) -> Result<Plan, SpectrumError> {
        let path = store.path().to_path_buf();
        if options.bins == 0 || options.bins > MAX_BINS {
            return Err(SpectrumError::Bins(options.bins));
        }
        let name = options.name.clone();
        let attributes = |problem: String| SpectrumError::Attributes {
            store: path.clone(),
            name: name.clone(),
            problem,
        };
        let occlusion = open_volume(store, &name)?;
        let parameters = occlusion
            .attributes()
            .get(names::OCCLUSION)
            .filter(|v| v.is_object())
            .cloned()
            .ok_or_else(|| {
                attributes("no 'occlusion' attributes: not an occlusion volume".into())
            })?;
        // A volume whose writer records its state is read only once complete.
        match occlusion.attributes().get(names::STATE) {
            None => {}
            Some(v) if v == names::COMPLETE => {}
            Some(v) => {
                return Err(SpectrumError::Unfinished {
                    store: path,
                    name,
                    state: v.to_string(),
                })
            }
        }
        let input = match parameters.get("input") {
            None => names::AMPLITUDE.to_string(),
            Some(v) => v
                .as_str()
                .ok_or_else(|| attributes(format!("occlusion.input is {v}, not a volume name")))?
                .to_string(),
        };
        let range = match parameters.get("range").and_then(Value::as_array) {
            Some(r) if r.len() == 2 && r.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)) => {
                (r[0].as_f64().unwrap_or(0.0), r[1].as_f64().unwrap_or(0.0))
            }
            _ => {
                return Err(attributes(format!(
                    "occlusion.range is {}, not [lo, hi]",
                    parameters.get("range").unwrap_or(&Value::Null)
                )))
            }
        };
        let computed = match parameters.get("level") {
            None => 0,
            Some(v) => v
                .as_u64()
                .ok_or_else(|| attributes(format!("occlusion.level is {v}, not a level")))?
                as usize,
        };
        let amplitude = match open_volume(store, &input) {
            Err(SpectrumError::NoVolume { .. }) => {
                return Err(attributes(format!(
                    "its input volume '{input}' is not in the store"
                )))
            }
            r => r?,
        };
        let (o, a) = (occlusion.levels()[0], amplitude.levels()[0]);
        if o != a {
            return Err(SpectrumError::GridMismatch {
                store: path,
                name,
                problem: format!(
                    "shape {:?} in bricks of {}, '{input}' shape {:?} in bricks of {}",
                    o.shape, o.brick, a.shape, a.brick
                ),
            });
        }
        let level = options.level.unwrap_or(computed);
        let levels = occlusion.levels().len();
        let level_error = |problem: String| SpectrumError::Level {
            store: path.clone(),
            name: name.clone(),
            problem,
        };
        if level >= levels {
            return Err(level_error(format!(
                "has levels 0 to {}, not {level}",
                levels - 1
            )));
        }
        if level < computed {
            return Err(level_error(format!(
                "was computed at level {computed}: level {level} holds no bricks"
            )));
        }
        let grid: BrickGrid = occlusion.levels()[level];
        if let Some(r) = options.region {
            let ok = (0..3).all(|a| r.lo[a] < r.hi[a] && r.hi[a] <= o.shape[a]);
            if !ok {
                return Err(SpectrumError::RegionOutside {
                    store: path,
                    region: r,
                    shape: o.shape,
                });
            }
        }
        let at_level = options
            .region
            .map(|r| r.at_level(level))
            .unwrap_or(VoxelRegion::all(grid.shape));
        let bricks = grid
            .all_bricks()
            .filter(|&b| {
                let e = grid.extent(b);
                at_level.overlaps(e.map(|x| x.0), e.map(|x| x.1))
            })
            .collect();
        Ok(Plan {
            store: path,
            name,
            input,
            occlusion,
            amplitude,
            bins: options.bins,
            range,
            level,
            region: options.region,
            at_level,
            bricks,
            parameters,
        })
    }

    pub fn level(&self) -> usize {
        self.level
    }

    /// Bricks to visit.
    pub fn bricks(&self) -> usize {
        self.bricks.len()
    }

    /// Bytes of voxels the run reads at most (both volumes, f32): the unit of its progress.
    pub fn bytes(&self) -> u64 {
        let grid = self.occlusion.levels()[self.level];
        self.bricks.iter().map(|&b| brick_bytes(&grid, b)).sum()
    }

    /// Counts, in parallel over bricks; `progress` gets the bytes of each brick pair visited.
    pub fn run(&self, progress: &(dyn Fn(u64) + Sync)) -> Result<Spectrum, SpectrumError> {
        let bins = self.bins;
        let per_thread_bytes = bins * bins * 8;
        let workers = (HISTOGRAM_BUDGET / per_thread_bytes).max(1);
        let result = if workers < rayon::current_num_threads() {
            match rayon::ThreadPoolBuilder::new().num_threads(workers).build() {
                Ok(pool) => pool.install(|| self.count(progress)),
                Err(_) => self.count(progress),
            }
        } else {
            self.count(progress)
        };
        let mut total = result?;
        total.counts.resize(bins * bins, 0);
        Ok(Spectrum {
            store: self.store.display().to_string(),
            name: self.name.clone(),
            input: self.input.clone(),
            bins,
            range: self.range,
            level: self.level,
            region: self.region,
            max_count: total.counts.iter().copied().max().unwrap_or(0),
            nonzero_bins: total.counts.iter().filter(|&&c| c > 0).count() as u64,
            counts: total.counts,
            voxels: total.voxels,
            skipped_invalid: total.invalid,
            bricks_read: total.read,
            bricks_missing: total.missing,
            parameters: self.parameters.clone(),
        })
    }

    fn count(&self, progress: &(dyn Fn(u64) + Sync)) -> Result<Tally, SpectrumError> {
        let bins = self.bins;
        let grid = self.occlusion.levels()[self.level];
        let tallies: PerThread<Tally> = PerThread::new();
        let missing = AtomicU64::new(0);
        self.bricks.par_iter().try_for_each(|&b| {
            let occlusion = self.occlusion.read_brick(self.level, b)?;
            let Some(occlusion) = occlusion else {
                missing.fetch_add(1, Ordering::Relaxed);
                progress(brick_bytes(&grid, b));
                return Ok::<(), SpectrumError>(());
            };
            let amplitude = self.amplitude.read_brick(self.level, b)?;
            let origin = grid.origin(b);
            let shape = occlusion.shape();
            let lo = [0, 1, 2].map(|a| self.at_level.lo[a].saturating_sub(origin[a]).min(shape[a]));
            let hi = [0, 1, 2].map(|a| {
                self.at_level.hi[a]
                    .saturating_sub(origin[a])
                    .clamp(lo[a], shape[a])
            });
            let window = s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]];
            let o = occlusion.slice(window);
            tallies.with(
                || Tally::new(bins),
                |t| {
                    t.read += 1;
                    let Some(amplitude) = &amplitude else {
                        t.invalid += o.len() as u64;
                        return;
                    };
                    Zip::from(&o)
                        .and(&amplitude.slice(window))
                        .for_each(|&o, &a| {
                            if o.is_finite() && a.is_finite() {
                                let i = bin_of(intensity(a, self.range), bins);
                                let j = bin_of(o as f64, bins);
                                t.counts[j * bins + i] += 1;
                                t.voxels += 1;
                            } else {
                                t.invalid += 1;
                            }
                        });
                },
            );
            progress(brick_bytes(&grid, b));
            Ok(())
        })?;
        let mut total = Tally::default();
        for t in tallies.into_values() {
            total.merge(t);
        }
        total.missing = missing.into_inner();
        Ok(total)
    }
}

/// Per-thread counts.
#[derive(Default)]
struct Tally {
    counts: Vec<u64>,
    voxels: u64,
    invalid: u64,
    read: u64,
    missing: u64,
}

impl Tally {
    fn new(bins: usize) -> Tally {
        Tally {
            counts: vec![0; bins * bins],
            ..Tally::default()
        }
    }

    fn merge(&mut self, o: Tally) {
        if self.counts.is_empty() {
            self.counts = o.counts;
        } else {
            self.counts
                .iter_mut()
                .zip(&o.counts)
                .for_each(|(a, b)| *a += b);
        }
        self.voxels += o.voxels;
        self.invalid += o.invalid;
        self.read += o.read;
        self.missing += o.missing;
    }
}

fn brick_bytes(grid: &BrickGrid, b: BrickIndex) -> u64 {
    grid.extent(b)
        .iter()
        .map(|(s, e)| (e - s) as u64)
        .product::<u64>()
        * 8
}

fn open_volume(store: &Store, name: &str) -> Result<Volume, SpectrumError> {
    let valid = !name.is_empty() && !name.contains(['/', '\\']) && name != "." && name != "..";
    if !valid || !store.exists(&format!("/{name}")) {
        return Err(SpectrumError::NoVolume {
            store: store.path().to_path_buf(),
            name: name.into(),
        });
    }
    Ok(store.volume(name)?)
}

/// A region in survey units as level-0 voxels of volume `name`, against the store's geometry.
pub fn resolve_region(
    store: &Store,
    name: &str,
    spec: &RegionSpec,
) -> Result<VoxelRegion, SpectrumError> {
    let volume = open_volume(store, name)?;
    let geometry = store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null);
    spec.resolve(&geometry, volume.levels()[0].shape)
        .map_err(|error| SpectrumError::Region {
            store: store.path().to_path_buf(),
            error,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tallies_merge() {
        let mut a = Tally::new(2);
        a.counts[1] = 3;
        a.voxels = 3;
        let mut b = Tally::new(2);
        b.counts[1] = 1;
        b.counts[3] = 2;
        b.voxels = 3;
        b.invalid = 4;
        let mut total = Tally::default();
        total.merge(a);
        total.merge(b);
        assert_eq!(total.counts, vec![0, 4, 0, 2]);
        assert_eq!((total.voxels, total.invalid), (6, 4));
    }
}
