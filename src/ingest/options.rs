//! What an ingest is asked for ([`IngestOptions`]: reading, geometry, brick size, storage,
//! codec, memory, resume), how it can fail ([`IngestError`]), and what it reports
//! ([`IngestSummary`]).

use std::path::PathBuf;

use bricks::{BrickCodec, BrickError, QuantisationError};

use crate::segy::{GeometryOptions, ReadOptions, SegyError};

/// Sample storage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quantize {
    None,
    I16,
    I8,
}

/// What to ingest and how.
#[derive(Clone, Debug)]
pub struct IngestOptions {
    pub read: ReadOptions,
    pub geometry: GeometryOptions,
    pub brick: usize,
    pub quantize: Quantize,
    /// The bricks' byte shuffle and zstd level.
    pub codec: BrickCodec,
    /// Memory budget in bytes for columns in flight.
    pub memory: u64,
    /// Continue an unfinished ingest (taking over the lock its killed writer left).
    pub resume: bool,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            read: ReadOptions::default(),
            geometry: GeometryOptions::default(),
            brick: 64,
            quantize: Quantize::None,
            codec: BrickCodec::default(),
            memory: 1 << 30,
            resume: false,
        }
    }
}

/// Errors of ingest.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Segy(#[from] SegyError),
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    /// A survey on S3 could not be read (an unreachable server, a refused request).
    #[error(transparent)]
    Remote(#[from] crate::store::remote::RemoteError),
}

impl IngestError {
    /// Whether the input (or the command) is at fault: exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            IngestError::Segy(e) => e.is_bad_input(),
            IngestError::Store(BrickError::Io(_)) => false,
            _ => true,
        }
    }
}

/// What an ingest did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IngestSummary {
    pub store: String,
    pub levels: usize,
    pub brick: usize,
    pub bricks_stored: u64,
    pub bricks_empty: u64,
    pub traces: u64,
    pub segy_sample_bytes: u64,
    pub store_bytes: u64,
    /// Uncompressed f32 bytes of every level over bytes on disk.
    pub compression_ratio: f64,
    pub quantisation: Option<QuantisationError>,
    pub resumed_at_column: Option<usize>,
    pub columns: usize,
    /// Columns in flight at once (what `--memory` and the threads allow).
    pub workers: usize,
    /// Whether level-0 shards went to the store's writer thread (`false`: each worker wrote
    /// its own, so that more workers fit the budget).
    pub write_behind: bool,
}
