//! What seisocc keeps in a brick store beside the bricks (the `bricks` crate knows nothing of
//! surveys): the arrays' names ([`names`]), a finished store opened to read ([`open`]), a stored volume's levels, brick statistics and
//! histogram ([`levels`]), written under a staging name and resumable ([`staged`], [`resume`]), the survey's axes ([`axes`]), subvolumes in survey units ([`region`]), the recorded intensity
//! range ([`ranges`]), the report behind `seisocc info STORE.zarr` ([`report`]) and
//! `seisocc check STORE.zarr`, every checksum verified ([`check`]).

pub mod axes;
pub mod check;
pub mod levels;
pub mod names;
pub mod open;
pub mod ranges;
pub mod region;
pub mod remote;
pub mod report;
pub mod resume;
pub mod staged;
pub mod tasks;
pub mod working;
