//! The inspection page, embedded in the binary: `index.html` and its ES modules under
//! `src/serve/web/`, and the page raycaster's shader from `shaders/`, served as they are (no
//! build step).

use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::Router;

/// (path, content type, text) of every file of the page.
pub const FILES: &[(&str, &str, &str)] = &[
    (
        "/",
        "text/html; charset=utf-8",
        include_str!("web/index.html"),
    ),
    (
        "/style.css",
        "text/css; charset=utf-8",
        include_str!("web/style.css"),
    ),
    (
        "/app.js",
        "text/javascript; charset=utf-8",
        include_str!("web/app.js"),
    ),
    (
        "/api.js",
        "text/javascript; charset=utf-8",
        include_str!("web/api.js"),
    ),
    (
        "/colormaps.js",
        "text/javascript; charset=utf-8",
        include_str!("web/colormaps.js"),
    ),
    (
        "/slices.js",
        "text/javascript; charset=utf-8",
        include_str!("web/slices.js"),
    ),
    (
        "/panels.js",
        "text/javascript; charset=utf-8",
        include_str!("web/panels.js"),
    ),
    (
        "/curves.js",
        "text/javascript; charset=utf-8",
        include_str!("web/curves.js"),
    ),
    (
        "/compute.js",
        "text/javascript; charset=utf-8",
        include_str!("web/compute.js"),
    ),
    (
        "/tf.js",
        "text/javascript; charset=utf-8",
        include_str!("web/tf.js"),
    ),
    (
        "/view3d.js",
        "text/javascript; charset=utf-8",
        include_str!("web/view3d.js"),
    ),
    (
        "/client3d.js",
        "text/javascript; charset=utf-8",
        include_str!("web/client3d.js"),
    ),
    (
        "/scene3d.js",
        "text/javascript; charset=utf-8",
        include_str!("web/scene3d.js"),
    ),
    (
        "/pool.js",
        "text/javascript; charset=utf-8",
        include_str!("web/pool.js"),
    ),
    (
        "/bricks_worker.js",
        "text/javascript; charset=utf-8",
        include_str!("web/bricks_worker.js"),
    ),
    (
        "/shaders/raycast.frag.glsl",
        "text/plain; charset=utf-8",
        include_str!("../../shaders/raycast.frag.glsl"),
    ),
];

pub fn routes() -> Router {
    let mut r = Router::new();
    for &(path, kind, text) in FILES {
        r = r.route(
            path,
            get(move || async move {
                (
                    [
                        (header::CONTENT_TYPE, kind),
                        (header::CACHE_CONTROL, "no-cache"),
                    ],
                    text,
                )
                    .into_response()
            }),
        );
    }
    r
}
