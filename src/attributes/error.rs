//! The attribute stage's error: a refused request (exit code 2) or a store failure.

use bricks::BrickError;

#[derive(Debug, thiserror::Error)]
pub enum AttributeError {
    #[error("{path}: {problem}")]
    Refused { path: String, problem: String },
    #[error(transparent)]
    Store(#[from] BrickError),
}

impl AttributeError {
    /// Whether the request is at fault (exit code 2), not the machine.
    pub fn is_bad_input(&self) -> bool {
        match self {
            AttributeError::Refused { .. } => true,
            AttributeError::Store(e) => !matches!(e, BrickError::Io(_)),
        }
    }
}
