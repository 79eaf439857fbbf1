//! Errors of export, typed: the store, the region, SEG-Y writing, a refused request (naming the
//! output or the store), or the file system (naming the file and what was being done).

use std::path::{Path, PathBuf};

use bricks::{BrickError, FileError};

use crate::store::region::RegionError;

/// Errors of export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error(transparent)]
    Region(#[from] RegionError),
    #[error(transparent)]
    Segy(#[from] crate::segy::SegyError),
    /// The request cannot be met (unknown array, missing level, an output that exists).
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    #[error(transparent)]
    Io(#[from] FileError),
}

impl ExportError {
    /// Whether the input (or the command) is at fault: exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            ExportError::Store(BrickError::Io(_)) | ExportError::Io(_) => false,
            ExportError::Segy(e) => e.is_bad_input(),
            _ => true,
        }
    }
}

pub(crate) fn refused(path: &Path, problem: impl Into<String>) -> ExportError {
    ExportError::Refused {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}
