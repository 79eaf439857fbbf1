//! The occlusion spectrum (Correa & Ma 2009; Panknin Fig. 1.3, §7.3): the 2D histogram of
//! (normalised intensity, occlusion) over the voxels valid in both volumes, computed brick by
//! brick from a store's amplitude and occlusion volumes. [`bins`] owns the request and
//! result types and the binning rule, [`error`] the typed errors; [`plan`] counts, [`output`]
//! writes the CSV, [`render`] draws the histogram as a PNG with the ticks and font of `util`.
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

pub mod bins;
pub mod error;
pub mod output;
pub mod plan;
pub mod render;

pub use bins::{bin_of, intensity, Spectrum, SpectrumOptions, HISTOGRAM_BUDGET, MAX_BINS};
pub use error::SpectrumError;
pub use output::write_csv;
pub use plan::{resolve_region, Plan};
pub use render::render_png;

use bricks::Store;

/// The spectrum of `store` (see the module's documentation for what is counted).
pub fn compute(
    store: &Store,
    options: &SpectrumOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Spectrum, SpectrumError> {
    Plan::new(store, options)?.run(progress)
}
