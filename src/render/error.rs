//! Why a render or a slice failed, typed: the transfer function's field, the store, the GPU,
//! or the request.

use std::path::PathBuf;

use bricks::BrickError;

use crate::gpu::GpuError;

/// Why a render or slice failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{path}: not valid JSON at line {line}, column {column}: {why}")]
    TransferFunctionSyntax {
        path: String,
        line: usize,
        column: usize,
        why: String,
    },
    #[error("transfer function, field `{field}`: {why}")]
    TransferFunction { field: String, why: String },
    #[error("cannot read {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Request(String),
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl RenderError {
    /// Whether the request is at fault (exit code 2), not the machine.
    pub fn is_bad_input(&self) -> bool {
        match self {
            RenderError::Store(e) => !matches!(e, BrickError::Io(_)),
            RenderError::Write { .. } => false,
            RenderError::Gpu(e) => e.is_bad_input(),
            _ => true,
        }
    }
}
