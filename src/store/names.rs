//! The names of what a store holds, in one place, so that what one stage writes the next one
//! finds: volumes, the plain arrays beside them, and the attribute keys and states the stages
//! read.

/// The amplitude volume (what ingest and import-raw write).
pub const AMPLITUDE: &str = "amplitude";
/// The occlusion volume's default name; also the key of the attribute that records how an
/// occlusion volume was computed (its parameters, range and input).
pub const OCCLUSION: &str = "occlusion";
/// Every trace header of the source survey, as ingest kept them.
pub const TRACE_HEADERS: &str = "/trace_headers";
/// Which traces of the grid exist (inline × crossline, 1 live).
pub const TRACE_MASK: &str = "/trace_mask";

/// Root attribute: the survey geometry (lines, samples, the world affine).
pub const GEOMETRY: &str = "geometry";
/// Root attribute: the source's binary header and encodings, for a byte-exact SEG-Y export.
pub const SEGY_HEADERS: &str = "segy_headers";
/// Volume attribute: the level a derived volume was computed at.
pub const BASE_LEVEL: &str = "base_level";
/// Volume attribute: `computing`, `complete`, or `partial` (occlusion on demand).
pub const STATE: &str = "state";
pub const COMPLETE: &str = "complete";
pub const COMPUTING: &str = "computing";
pub const PARTIAL: &str = "partial";

/// The per-brick statistics (min, max, valid count, sum) of a volume's level.
pub fn brick_stats(volume: &str, level: usize) -> String {
    format!("/{volume}/brick_stats/{level}")
}

/// Per brick of a volume's level, the (min, max) of every voxel a trilinear sample inside the
/// brick reads: its own and its upper neighbours' first planes (empty-space skipping).
pub fn brick_reach(volume: &str, level: usize) -> String {
    format!("/{volume}/brick_reach/{level}")
}

/// A volume's histogram (its attributes hold the statistics: percentiles, moments).
pub fn histogram(volume: &str) -> String {
    format!("/{volume}/histogram")
}

/// The name a volume is computed under until it is complete and takes the place of `volume`,
/// and whether a name is one.
pub use bricks::store::{is_staging_name as is_staging, staging_name as staging};
