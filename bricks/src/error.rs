//! The typed errors of the brick store.

use std::path::PathBuf;

/// Errors of reading and writing brick stores.
#[derive(Debug, thiserror::Error)]
pub enum BrickError {
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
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
    /// A request outside what the store holds.
    #[error("{0}")]
    Request(String),
}

pub type Result<T, E = BrickError> = std::result::Result<T, E>;
