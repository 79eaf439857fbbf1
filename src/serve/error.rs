//! The server's errors: [`ServeError`] for starting (bad stores, a port in use, a bind that
//! needs a token) and [`ApiError`], what a request gets back: a status and the JSON body
//! `{"error": …, "field": …}` naming the part of the request at fault.

use std::path::PathBuf;

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// The message of the error a cancelled job's reads fail with.
pub const CANCELLED: &str = "request cancelled";

/// Why the server did not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{path}: not a seisocc store ({problem})")]
    Store { path: PathBuf, problem: String },
    #[error("no store to serve: name at least one STORE.zarr")]
    NoStores,
    #[error("--bind {0}: not an IP address (e.g. 127.0.0.1, 0.0.0.0, ::1)")]
    Bind(String),
    #[error("cannot listen on {address}: {source}")]
    Listen {
        address: String,
        source: std::io::Error,
    },
    #[error("cannot start the server's runtime: {0}")]
    Runtime(std::io::Error),
    #[error("--cors {0}: not an origin (scheme://host[:port])")]
    Cors(String),
}

/// A request's failure: its status, message and the field at fault.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub error: String,
    pub field: Option<String>,
}

impl ApiError {
    /// 400: `field` of the request is wrong.
    pub fn bad(field: &str, error: impl Into<String>) -> ApiError {
        ApiError {
            status: StatusCode::BAD_REQUEST,
            error: error.into(),
            field: Some(field.into()),
        }
    }

    /// 404: `field` names nothing served.
    pub fn missing(field: &str, error: impl Into<String>) -> ApiError {
        ApiError {
            status: StatusCode::NOT_FOUND,
            error: error.into(),
            field: Some(field.into()),
        }
    }

    pub fn with_status(
        status: StatusCode,
        field: Option<&str>,
        error: impl Into<String>,
    ) -> ApiError {
        ApiError {
            status,
            error: error.into(),
            field: field.map(str::to_string),
        }
    }

    /// 500: the store failed to read (a corrupt brick, an I/O error): the request was fine.
    pub fn store(error: impl std::fmt::Display) -> ApiError {
        ApiError {
            status: StatusCode::INTERNAL_SERVER_ERROR,
            error: error.to_string(),
            field: None,
        }
    }

    /// The request was dropped by its client before it finished.
    pub fn cancelled() -> ApiError {
        ApiError {
            // nginx's "client closed request": never seen by the client that left.
            status: StatusCode::from_u16(499).unwrap_or(StatusCode::BAD_REQUEST),
            error: "cancelled: the client dropped the request".into(),
            field: None,
        }
    }
}

impl From<bricks::BrickError> for ApiError {
    fn from(e: bricks::BrickError) -> ApiError {
        match e {
            bricks::BrickError::Request(m) if m == CANCELLED => ApiError::cancelled(),
            e => ApiError::store(e),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::json!({ "error": self.error, "field": self.field });
        (self.status, axum::Json(body)).into_response()
    }
}
