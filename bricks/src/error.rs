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

    /// A read under `path` that the operating system failed (a failing disk: EIO), found in
    /// `e` when `e` is one of zarrs' errors holding such a failure: `what` was being read.
    /// `None` where `e` is anything else (bytes that do not decode are corruption, not I/O).
    pub fn read(
        path: &Path,
        what: impl std::fmt::Display,
        e: &dyn std::any::Any,
    ) -> Option<FileError> {
        use zarrs::array::{ArrayError, CodecError};
        use zarrs::storage::StorageError;
        fn storage(e: &StorageError) -> Option<&std::io::Error> {
            match e {
                StorageError::IOError(io) => Some(io),
                _ => None,
            }
        }
        fn codec(e: &CodecError) -> Option<&std::io::Error> {
            match e {
                CodecError::IOError(io) => Some(io),
                CodecError::StorageError(s) => storage(s),
                _ => None,
            }
        }
        let io = if let Some(e) = e.downcast_ref::<StorageError>() {
            storage(e)
        } else if let Some(e) = e.downcast_ref::<CodecError>() {
            codec(e)
        } else if let Some(e) = e.downcast_ref::<ArrayError>() {
            match e {
                ArrayError::StorageError(s) => storage(s),
                ArrayError::CodecError(c) => codec(c),
                _ => None,
            }
        } else if let Some(e) = e.downcast_ref::<zarrs::array::ArrayCreateError>() {
            match e {
                zarrs::array::ArrayCreateError::StorageError(s) => storage(s),
                _ => None,
            }
        } else if let Some(e) = e.downcast_ref::<zarrs::group::GroupCreateError>() {
            match e {
                zarrs::group::GroupCreateError::StorageError(s) => storage(s),
                _ => None,
            }
        } else {
            e.downcast_ref::<std::io::Error>()
        }?;
        io.raw_os_error()?;
        Some(FileError {
            path: path.to_path_buf(),
            action: "cannot read",
            source: std::io::Error::new(io.kind(), format!("{what}: {io}")),
        })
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
