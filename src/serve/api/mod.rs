//! The HTTP API: its routes (the table is in the README) and their handlers, grouped by what
//! they answer: `images` (slice and section tiles), `statistics` (histograms, the spectrum,
//! picks), `raw` (bricks as stored, the Zarr tree), `render` (a picture from the server's
//! raycaster), `scene` (what the page's raycaster needs to draw as the server does). Each handler parses its path and query
//! through `request`, runs its work off the async threads, and answers JSON or binary.

mod compute;
mod images;
mod raw;
mod render;
mod request;
mod scene;
mod statistics;

use std::sync::Arc;

use axum::extract::State;
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};

use crate::serve::error::ApiError;
use images::{section, slice};
use raw::{brick, brick_reach, brick_stats, zarr_file};
pub use request::App;
use request::{params, survey, Params, Shared};
pub use statistics::MAX_POINTS;
use statistics::{histogram, percentiles, spectrum, voxel, voxels};

/// The API's routes (`/api/…`, `/zarr/…`).
pub fn routes(app: Arc<App>) -> Router {
    Router::new()
        .route("/api/stores", get(list))
        .route("/api/stores/{id}", get(store))
        .route(
            "/api/stores/{id}/slice/{array}/{axis}/{position}/{level}/{tx}/{ty}",
            get(slice),
        )
        .route(
            "/api/stores/{id}/section/{array}/{level}/{tx}/{ty}",
            get(section),
        )
        .route(
            "/api/stores/{id}/brick/{array}/{level}/{i}/{j}/{k}",
            get(brick),
        )
        .route(
            "/api/stores/{id}/brick_stats/{array}/{level}",
            get(brick_stats),
        )
        .route(
            "/api/stores/{id}/brick_reach/{array}/{level}",
            get(brick_reach),
        )
        .route("/api/stores/{id}/histogram/{array}", get(histogram))
        .route("/api/stores/{id}/percentiles/{array}", get(percentiles))
        .route("/api/stores/{id}/spectrum", get(spectrum))
        .route("/api/stores/{id}/voxel", get(voxel))
        .route("/api/stores/{id}/voxels", get(voxels))
        .route("/api/stores/{id}/render", get(render::render))
        .route("/api/stores/{id}/scene", get(scene::scene))
        .route(
            "/api/transfer-function",
            get(render::check_transfer_function),
        )
        .route("/api/stores/{id}/occlusion", post(compute::start_occlusion))
        .route("/api/stores/{id}/jobs", get(compute::latest))
        .route("/api/stores/{id}/mappings", get(compute::mappings))
        .route(
            "/api/stores/{id}/jobs/{job}",
            get(compute::status).delete(compute::cancel),
        )
        .route("/api/stores/{id}/jobs/{job}/events", get(compute::events))
        .route("/zarr/{id}/{*path}", get(zarr_file))
        .with_state(app)
}

async fn list(State(app): Shared) -> Json<Value> {
    let stores: Vec<Value> = app
        .catalog
        .surveys()
        .iter()
        .map(|s| {
            json!({
                "id": s.id,
                "name": s.info["name"],
                "version": s.version,
                "volumes": s.volumes.keys().collect::<Vec<_>>(),
            })
        })
        .collect();
    Json(json!({ "stores": stores, "tile": app.tile }))
}

async fn store(State(app): Shared, p: Params) -> Result<Json<Value>, ApiError> {
    let m = params(p)?;
    Ok(Json(survey(&app, &m)?.info.clone()))
}

/// Answers any other path.
pub async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::missing("path", format!("{}: no such page or API route", uri.path()))
}
