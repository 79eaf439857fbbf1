//! Errors of the spectrum; each names the store and the volume or file concerned.

use std::path::PathBuf;

use bricks::BrickError;

use super::bins::MAX_BINS;
use crate::store::region::{RegionError, VoxelRegion};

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

impl From<bricks::FileError> for SpectrumError {
    fn from(e: bricks::FileError) -> SpectrumError {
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
            SpectrumError::Store(e) => !matches!(e, BrickError::Io(_)),
            _ => true,
        }
    }
}
