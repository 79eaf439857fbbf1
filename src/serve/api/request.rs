//! What every handler shares: the server's state, the extractors' types, parsing a path or
//! query parameter (a bad one is a 400 naming it), the store a request names, its cache
//! headers, and running work on a volume through [`Jobs`] off the async threads.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::HeaderValue;

use crate::serve::catalog::{Catalog, Survey};
use crate::serve::error::ApiError;
use crate::serve::jobs::{Cancel, Jobs};
use crate::serve::zarr::ShardCache;

/// What every handler shares.
pub struct App {
    pub catalog: Arc<Catalog>,
    pub jobs: Jobs,
    pub shards: ShardCache,
    /// The default tile size.
    pub tile: usize,
    /// Renders take turns (each holds a scene and its brick cache).
    pub renders: tokio::sync::Semaphore,
    /// Bytes of decoded bricks a render's scene may cache.
    pub render_cache: usize,
    /// The hardware GPU renders use, found at the first (None: there is none).
    pub gpu: std::sync::OnceLock<Option<crate::render::GpuRenderer>>,
    /// Jobs that change a store (one per store).
    pub tasks: crate::serve::tasks::Tasks,
    /// The memory a job may use.
    pub job_memory: u64,
}

pub(super) type Shared = State<Arc<App>>;
pub(super) type Params = Result<Path<HashMap<String, String>>, PathRejection>;
pub(super) type Queries = Result<Query<HashMap<String, String>>, QueryRejection>;

/// The path parameters, or 400.
pub(super) fn params(p: Params) -> Result<HashMap<String, String>, ApiError> {
    p.map(|Path(m)| m)
        .map_err(|e| ApiError::bad("path", format!("the request path: {e}")))
}

pub(super) fn queries(q: Queries) -> Result<HashMap<String, String>, ApiError> {
    q.map(|Query(m)| m)
        .map_err(|e| ApiError::bad("query", format!("the query: {e}")))
}

/// Parameter `field` parsed, or 400 naming it.
pub(super) fn parse<T: std::str::FromStr>(
    m: &HashMap<String, String>,
    field: &str,
) -> Result<T, ApiError> {
    let text = m
        .get(field)
        .ok_or_else(|| ApiError::bad(field, format!("{field}: missing")))?;
    text.parse().map_err(|_| {
        ApiError::bad(
            field,
            format!("{field} '{text}': not a valid {}", kind::<T>()),
        )
    })
}

pub(super) fn kind<T>() -> &'static str {
    let n = std::any::type_name::<T>();
    if n.contains("f64") || n.contains("f32") {
        "number"
    } else {
        "non-negative integer"
    }
}

/// Optional parameter `field`.
pub(super) fn optional<T: std::str::FromStr>(
    m: &HashMap<String, String>,
    field: &str,
) -> Result<Option<T>, ApiError> {
    match m.get(field) {
        None => Ok(None),
        Some(s) if s.is_empty() => Ok(None),
        Some(_) => parse(m, field).map(Some),
    }
}

pub(super) fn finite(v: f64, field: &str) -> Result<f64, ApiError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ApiError::bad(
            field,
            format!("{field} {v}: not a finite number"),
        ))
    }
}

/// Comma-separated numbers (at most `max`).
pub(super) fn numbers(text: &str, field: &str, max: usize) -> Result<Vec<f64>, ApiError> {
    let v: Vec<&str> = text.split(',').collect();
    if v.len() > max {
        return Err(ApiError::bad(
            field,
            format!("{field}: more than {max} numbers"),
        ));
    }
    v.iter()
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| ApiError::bad(field, format!("{field}: '{s}' is not a number")))
        })
        .collect()
}

pub(super) fn survey(app: &App, m: &HashMap<String, String>) -> Result<Arc<Survey>, ApiError> {
    app.catalog.survey(m.get("id").map_or("", String::as_str))
}

/// Cache headers: immutable when the request names the store's current content version.
pub(super) fn caching(survey: &Survey, q: &HashMap<String, String>) -> HeaderValue {
    if q.get("v") == Some(&survey.version) {
        HeaderValue::from_static("public, max-age=31536000, immutable")
    } else {
        HeaderValue::from_static("no-cache")
    }
}

/// Runs `work` on volume `array` of store `id` through the jobs.
pub(super) async fn on_volume<T: Send + 'static>(
    app: &Arc<App>,
    id: &str,
    array: &str,
    work: impl FnOnce(&Catalog, &Survey, &bricks::Volume, &Cancel) -> Result<T, ApiError>
        + Send
        + 'static,
) -> Result<T, ApiError> {
    let (app, id, array) = (app.clone(), id.to_string(), array.to_string());
    app.clone()
        .jobs
        .run(move |cancel| {
            let s = &app.catalog.survey(&id)?;
            work(&app.catalog, s, s.volume(&array)?, cancel)
        })
        .await
}
