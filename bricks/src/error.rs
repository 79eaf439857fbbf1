//! The typed errors of the brick store, and the file error every crate of the project uses.

use std::path::{Path, PathBuf};

/// A file could not be opened, read, written, synced or renamed: which file, what was being
/// done, and the system's reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {action}: {source}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub action: &'static str,
    #[source]
    pub source: std::io::Error,
}

impl FileError {
    /// A write under `path` that failed below this crate (zarrs' storage): `what` was being
    /// written. An I/O failure, not bad input (a full disk, a failing one).
    pub fn write(
        path: &Path,
        what: impl std::fmt::Display,
        e: impl std::fmt::Display,
    ) -> FileError {
        FileError {
            path: path.to_path_buf(),
            action: "cannot write",
            source: std::io::Error::other(format!("{what}: {e}")),
        }
    }

    /// What `map_err` takes to name `path` and `action` in an I/O error.
    pub fn at(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> FileError {
        let path = path.to_path_buf();
        move |source| FileError {
            path,
            action,
            source,
        }
    }
}

/// Errors of reading and writing brick stores.
#[derive(Debug, thiserror::Error)]
pub enum BrickError {
    #[error(transparent)]
    Io(#[from] FileError),
    /// The store's metadata or layout is not what this crate writes.
    #[error("{path}: {problem}")]
    Format { path: PathBuf, problem: String },
    /// A stored brick failed its checksum or could not be decoded.
    #[error("{path}: array {array}, level {level}, brick {brick:?}: {problem}")]
    Corrupt {
        path: PathBuf,
        array: String,
        level: usize,
        brick: [usize; 3],
        problem: String,
    },
    /// The store was not finished (its writer stopped before the completion marker).
    #[error("{path}: the store is incomplete: {hint}")]
    Incomplete { path: PathBuf, hint: String },
    /// Another process writes the volume, or a killed writer left its lock (`lock.rs`).
    #[error("{}: {problem}", path.display())]
    Locked { path: PathBuf, problem: String },
    /// A request outside what the store holds.
    #[error("{0}")]
    Request(String),
}

pub type Result<T, E = BrickError> = std::result::Result<T, E>;
