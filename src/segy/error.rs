//! The typed errors of the SEG-Y reader and writer.
//!
//! Every error about a file's content names the file, the byte offset and the field (or the trace
//! indices), so that a one-line message is enough to find the problem with a hex dump.

use std::path::PathBuf;

use bricks::FileError;

/// Errors of reading, inspecting and writing SEG-Y files.
#[derive(Debug, thiserror::Error)]
pub enum SegyError {
    /// The file could not be opened, mapped, read or written.
    #[error(transparent)]
    Io(#[from] FileError),

    /// The content is not valid SEG-Y (or not what the options allow).
    #[error("{path}: byte {offset}: {field}: {problem}")]
    Malformed {
        path: PathBuf,
        offset: u64,
        field: String,
        problem: String,
    },

    /// The trace headers do not describe a geometry that can be read as asked.
    #[error("{path}: {problem}")]
    Geometry { path: PathBuf, problem: String },

    /// An option or argument is invalid for this file.
    #[error("{path}: {problem}")]
    Option { path: PathBuf, problem: String },
}

impl SegyError {
    pub(crate) fn malformed(
        path: impl Into<PathBuf>,
        offset: u64,
        field: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        SegyError::Malformed {
            path: path.into(),
            offset,
            field: field.into(),
            problem: problem.into(),
        }
    }

    pub(crate) fn geometry(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        SegyError::Geometry {
            path: path.into(),
            problem: problem.into(),
        }
    }

    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        SegyError::Io(FileError {
            path: path.into(),
            action,
            source,
        })
    }
}

impl SegyError {
    /// Whether the error is the input's fault (exit code 2), not the system's (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        match self {
            // A file that is missing, unreadable to this user, a folder or too short is the
            // input's fault; a read the disk failed (EIO and the like) is not.
            SegyError::Io(e) => {
                use std::io::ErrorKind::*;
                matches!(e.action, "cannot open" | "cannot stat" | "cannot read")
                    && matches!(
                        e.source.kind(),
                        NotFound
                            | PermissionDenied
                            | IsADirectory
                            | InvalidData
                            | InvalidInput
                            | UnexpectedEof
                    )
            }
            _ => true,
        }
    }
}

pub type Result<T, E = SegyError> = std::result::Result<T, E>;
