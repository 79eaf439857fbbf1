//! `seisocc export`: stored arrays out of a store, for cross-checking in other tools.
//!
//! Three formats, each in its own module: [`vdb`] (OpenVDB, a native writer), [`segy`] (SEG-Y
//! with the source's headers) and [`raw`] (little-endian f32 with a JSON sidecar). This module
//! has what they share: the [`Layer`]s to export (`layer.rs`: a stored volume, or the
//! visibility the occlusion was computed from), the level and region, the survey's index →
//! world placement (`placement.rs`), [`Staged`] (`staged.rs`), the temporary file that becomes
//! the output only when it is complete, the typed errors (`error.rs`), and the job that checks
//! a request and runs it in its format (`job.rs`).

pub mod error;
pub mod job;
pub mod layer;
pub mod placement;
pub mod raw;
pub mod segy;
pub mod staged;
pub mod vdb;

pub use error::ExportError;
pub use job::{ExportJob, ExportPlan, ExportSummary, Format};
pub use layer::{level_region, open_layers, volume_names, Layer};
pub use placement::Placement;
pub use staged::Staged;
