//! The occlusion spectrum (Correa & Ma 2009; Panknin Fig. 1.3, §7.3): the 2D histogram of
//! (normalised intensity, occlusion) over the voxels valid in both volumes, computed brick by
//! brick from a store's amplitude and occlusion volumes. This module owns the request and result
//! types, the binning rule and the typed errors; `plan` counts, `output` writes the CSV,
//! [`render`] draws the histogram as a PNG with [`ticks`] and [`font`].
//!
//! What is counted: at level K (the level the occlusion was computed at, from the occlusion
//! volume's `occlusion.level` attribute, unless asked otherwise), every stored occlusion brick
//! is read with the amplitude brick of the same index; a voxel counts when both values are
//! finite and, with a region, when it lies in the region's voxels at level K. Intensity is
//! `S = clamp((a - lo) / (hi - lo), 0, 1)` over the occlusion's `range` [lo, hi] (computed in
//! f64); occlusion values are clamped to [0, 1] too. A value v falls in bin
//! `min(floor(v · bins), bins - 1)`: numpy.histogram2d's bins over [0, 1], exactly so for a
//! power-of-two bin count (its edges are then exact); otherwise a value within an ulp of an edge
//! may land one bin over.
//!
//! Memory stays bounded: two bricks per worker plus one bins² histogram per worker thread
//! (merged at the end); for large bin counts the number of workers is capped so that the
//! histograms stay under [`HISTOGRAM_BUDGET`] bytes.

pub mod font;
mod output;
mod plan;
pub mod render;
pub mod ticks;

use std::path::PathBuf;

use serde::Serialize;
use serde_json::Value;

use bricks::{BrickError, Store, Volume};

use crate::store::names;
use crate::store::region::{RegionError, RegionSpec, VoxelRegion};

pub use output::write_csv;
pub use plan::Plan;
pub use render::render_png;

/// Most bins per axis.
pub const MAX_BINS: usize = 4096;

/// Bytes the per-thread histograms may take together before fewer workers are used.
pub const HISTOGRAM_BUDGET: usize = 512 << 20;

/// What to count.
#[derive(Clone, Debug)]
pub struct SpectrumOptions {
    /// Bins along each axis (1 to [`MAX_BINS`]).
    pub bins: usize,
    /// Only these level-0 voxels (at level K: the voxels that hold any of them).
    pub region: Option<VoxelRegion>,
    /// The occlusion volume.
    pub name: String,
    /// The level to read; by default the one the occlusion was computed at.
    pub level: Option<usize>,
}

impl Default for SpectrumOptions {
    fn default() -> Self {
        SpectrumOptions {
            bins: 256,
            region: None,
            name: names::OCCLUSION.into(),
            level: None,
        }
    }
}

/// A computed spectrum. Its JSON form (`--json`) leaves out `counts` (bins² numbers: the CSV
/// holds them) and gives `max_count` and `nonzero_bins` instead.
#[derive(Clone, Debug, Serialize)]
pub struct Spectrum {
    /// The store's path, as given.
    pub store: String,
    /// The occlusion volume and the amplitude volume it was computed from.
    pub name: String,
    pub input: String,
    pub bins: usize,
    /// The amplitude range that maps to intensity 0..1.
    pub range: (f64, f64),
    pub level: usize,
    /// The level-0 region, if one was given.
    pub region: Option<VoxelRegion>,
    /// `bins × bins` counts, index `occ_bin * bins + int_bin`.
    #[serde(skip)]
    pub counts: Vec<u64>,
    /// Voxels counted.
    pub voxels: u64,
    /// Voxels of stored occlusion bricks (inside the region) where the occlusion or the
    /// amplitude is not finite.
    pub skipped_invalid: u64,
    /// Occlusion bricks read, and those (overlapping the region) that are not stored.
    pub bricks_read: u64,
    pub bricks_missing: u64,
    pub max_count: u64,
    pub nonzero_bins: u64,
    /// The occlusion volume's `occlusion` attributes (mapping, mask, range, level, …).
    pub parameters: Value,
}

impl Spectrum {
    /// Count of bin (intensity bin, occlusion bin).
    pub fn count(&self, int_bin: usize, occ_bin: usize) -> u64 {
        self.counts[occ_bin * self.bins + int_bin]
    }
}

/// Errors of the spectrum; each names the store and the volume or file concerned.
#[derive(Debug, thiserror::Error)]
pub enum SpectrumError {
    #[error("{store}: no occlusion volume '{name}' (compute one first with `seisocc occlusion`, or name another with --name)")]
    NoVolume { store: PathBuf, name: String },
    #[error("{store}: volume '{name}': {problem}")]
    Attributes {
        store: PathBuf,
        name: String,
        problem: String,
    },
    #[error("{store}: volume '{name}' is unfinished (state {state}): the run that computes it stopped before the end; run it again")]
    Unfinished {
        store: PathBuf,
        name: String,
        state: String,
    },
    #[error("{store}: '{name}' and its input are not on the same grid: {problem}")]
    GridMismatch {
        store: PathBuf,
        name: String,
        problem: String,
    },
    #[error("{store}: volume '{name}' {problem}")]
    Level {
        store: PathBuf,
        name: String,
        problem: String,
    },
    #[error("--bins {0}: the number of bins must be from 1 to {MAX_BINS}")]
    Bins(usize),
    #[error("{store}: region {region:?} is empty or outside the volume of shape {shape:?}")]
    RegionOutside {
        store: PathBuf,
        region: VoxelRegion,
        shape: [usize; 3],
    },
    #[error("{store}: {error}")]
    Region { store: PathBuf, error: RegionError },
    /// The cause comes as the error's source (printed by `{:#}` in the command's message).
    #[error("{path}: {action}")]
    Write {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] BrickError),
}

impl From<bricks::durable::StagedError> for SpectrumError {
    fn from(e: bricks::durable::StagedError) -> SpectrumError {
        SpectrumError::Write {
            path: e.path,
            action: e.action,
            source: e.source,
        }
    }
}

impl SpectrumError {
    /// Whether the input (store, options) is at fault, rather than the system.
    pub fn is_bad_input(&self) -> bool {
        match self {
            SpectrumError::Write { .. } => false,
            SpectrumError::Store(e) => !matches!(e, BrickError::Io { .. }),
            _ => true,
        }
    }
}

pub(crate) fn open_volume(store: &Store, name: &str) -> Result<Volume, SpectrumError> {
    let valid = !name.is_empty() && !name.contains(['/', '\\']) && name != "." && name != "..";
    if !valid || !store.exists(&format!("/{name}")) {
        return Err(SpectrumError::NoVolume {
            store: store.path().to_path_buf(),
            name: name.into(),
        });
    }
    Ok(store.volume(name)?)
}

/// The spectrum of `store` (see the module's documentation for what is counted).
pub fn compute(
    store: &Store,
    options: &SpectrumOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Spectrum, SpectrumError> {
    Plan::new(store, options)?.run(progress)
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

/// Normalised intensity of amplitude `a` over `range` (lo, hi): clamp((a - lo)/(hi - lo), 0, 1),
/// or a step at lo when hi <= lo.
pub fn intensity(a: f32, range: (f64, f64)) -> f64 {
    // The occlusion's own normalisation, so that a voxel is binned at the S it was computed at.
    crate::occlusion::Normalisation {
        lo: range.0,
        hi: range.1,
    }
    .apply(a as f64)
}

/// The bin of `v` (clamped to [0, 1]) among `bins` equal bins over [0, 1]; 1 falls in the last.
pub fn bin_of(v: f64, bins: usize) -> usize {
    let b = (v.clamp(0.0, 1.0) * bins as f64).floor() as usize;
    b.min(bins - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_at_edges_follow_histogram2d() {
        assert_eq!(bin_of(0.0, 256), 0);
        assert_eq!(bin_of(1.0, 256), 255, "1 falls in the last bin");
        assert_eq!(
            bin_of(0.5, 256),
            128,
            "an inner edge opens the bin above it"
        );
        assert_eq!(bin_of(0.5 - 1e-12, 256), 127);
        assert_eq!(bin_of(1.0 / 256.0, 256), 1);
        assert_eq!(bin_of(-0.3, 4), 0, "clamped");
        assert_eq!(bin_of(7.0, 4), 3, "clamped");
        assert_eq!(bin_of(0.999_999, 1), 0);
        assert_eq!(bin_of(1.0, 1), 0);
    }

    #[test]
    fn intensity_normalises_and_clamps() {
        assert_eq!(intensity(-10.0, (-10.0, 10.0)), 0.0);
        assert_eq!(intensity(0.0, (-10.0, 10.0)), 0.5);
        assert_eq!(intensity(10.0, (-10.0, 10.0)), 1.0);
        assert_eq!(intensity(25.0, (-10.0, 10.0)), 1.0);
        assert_eq!(intensity(-25.0, (-10.0, 10.0)), 0.0);
        // A degenerate range is a step at lo.
        assert_eq!(intensity(3.0, (3.0, 3.0)), 1.0);
        assert_eq!(intensity(2.9, (3.0, 3.0)), 0.0);
        assert_eq!(intensity(2.0, (3.0, 1.0)), 0.0);
    }
}
