//! What a spectrum is asked for and what it holds ([`SpectrumOptions`], [`Spectrum`]), and the
//! binning rule: intensity by the occlusion's own normalisation, and
//! `min(floor(v · bins), bins - 1)`, numpy.histogram2d's bins over [0, 1].

use serde::Serialize;
use serde_json::Value;

use crate::store::names;
use crate::store::region::VoxelRegion;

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
