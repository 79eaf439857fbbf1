//! The routes and their handlers: each parses its path and query (a bad part is a 400 naming
//! it), runs its work through [`Jobs`] off the async threads, and answers JSON or binary tiles.
//! The table of routes is in the README; what each computes lives in `tiles.rs`, `stats.rs`,
//! `zarr.rs`.

use std::collections::HashMap;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{json, Value};

use super::catalog::{Catalog, Survey};
use super::error::ApiError;
use super::jobs::{Cancel, Jobs};
use super::stats;
use super::tiles::{self, Axis, Quantised, Tile};
use super::zarr::{self, ShardCache};
use crate::spectrum::SpectrumOptions;
use crate::store::names;

/// What every handler shares.
pub struct App {
    pub catalog: Arc<Catalog>,
    pub jobs: Jobs,
    pub shards: ShardCache,
    /// The default tile size.
    pub tile: usize,
}

type Shared = State<Arc<App>>;
type Params = Result<Path<HashMap<String, String>>, PathRejection>;
type Queries = Result<Query<HashMap<String, String>>, QueryRejection>;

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
        .route("/api/stores/{id}/histogram/{array}", get(histogram))
        .route("/api/stores/{id}/percentiles/{array}", get(percentiles))
        .route("/api/stores/{id}/spectrum", get(spectrum))
        .route("/api/stores/{id}/voxel", get(voxel))
        .route("/api/stores/{id}/voxels", get(voxels))
        .route("/zarr/{id}/{*path}", get(zarr_file))
        .with_state(app)
}

/// The path parameters, or 400.
fn params(p: Params) -> Result<HashMap<String, String>, ApiError> {
    p.map(|Path(m)| m)
        .map_err(|e| ApiError::bad("path", format!("the request path: {e}")))
}

fn queries(q: Queries) -> Result<HashMap<String, String>, ApiError> {
    q.map(|Query(m)| m)
        .map_err(|e| ApiError::bad("query", format!("the query: {e}")))
}

/// Parameter `field` parsed, or 400 naming it.
fn parse<T: std::str::FromStr>(m: &HashMap<String, String>, field: &str) -> Result<T, ApiError> {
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

fn kind<T>() -> &'static str {
    let n = std::any::type_name::<T>();
    if n.contains("f64") || n.contains("f32") {
        "number"
    } else {
        "non-negative integer"
    }
}

/// Optional parameter `field`.
fn optional<T: std::str::FromStr>(
    m: &HashMap<String, String>,
    field: &str,
) -> Result<Option<T>, ApiError> {
    match m.get(field) {
        None => Ok(None),
        Some(s) if s.is_empty() => Ok(None),
        Some(_) => parse(m, field).map(Some),
    }
}

fn finite(v: f64, field: &str) -> Result<f64, ApiError> {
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
fn numbers(text: &str, field: &str, max: usize) -> Result<Vec<f64>, ApiError> {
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

fn survey<'a>(app: &'a App, m: &HashMap<String, String>) -> Result<&'a Survey, ApiError> {
    app.catalog.survey(m.get("id").map_or("", String::as_str))
}

/// Cache headers: immutable when the request names the store's current content version.
fn caching(survey: &Survey, q: &HashMap<String, String>) -> HeaderValue {
    if q.get("v") == Some(&survey.version) {
        HeaderValue::from_static("public, max-age=31536000, immutable")
    } else {
        HeaderValue::from_static("no-cache")
    }
}

async fn list(State(app): Shared) -> Json<Value> {
    let stores: Vec<Value> = app
        .catalog
        .surveys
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

/// The tile size and wire format a tile request asks for.
fn tile_options(
    app: &App,
    survey: &Survey,
    array: &str,
    q: &HashMap<String, String>,
) -> Result<(usize, Option<Quantised>), ApiError> {
    let size = optional::<usize>(q, "size")?.unwrap_or(app.tile);
    if !(16..=1024).contains(&size) {
        return Err(ApiError::bad(
            "size",
            format!("size {size}: tiles are 16 to 1024 wide"),
        ));
    }
    let quantised = match q.get("format").map(String::as_str) {
        None | Some("f32") => None,
        Some("u16") => {
            let (lo, hi) = stats::value_range(survey, array).ok_or_else(|| {
                ApiError::bad("format", format!("'{array}' has no recorded range for u16"))
            })?;
            Some(Quantised::over(lo, hi))
        }
        Some(f) => return Err(ApiError::bad("format", format!("format '{f}': f32 or u16"))),
    };
    Ok((size, quantised))
}

/// A tile's bytes with its headers: its size, the whole image's size, its wire format.
fn tile_response(
    tile: &Tile,
    image: [usize; 2],
    quantised: Option<Quantised>,
    mut headers: Vec<(&'static str, String)>,
    cache: HeaderValue,
) -> Response {
    headers.push(("x-seisocc-image", format!("{},{}", image[0], image[1])));
    headers.push(("x-seisocc-width", tile.width.to_string()));
    headers.push(("x-seisocc-height", tile.height.to_string()));
    match quantised {
        None => headers.push(("x-seisocc-format", "f32".into())),
        Some(q) => {
            headers.push(("x-seisocc-format", "u16".into()));
            headers.push(("x-seisocc-lo", q.lo.to_string()));
            headers.push(("x-seisocc-step", q.step.to_string()));
        }
    }
    let mut r = Response::new(Body::from(tiles::tile_bytes(tile, quantised)));
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(header::CACHE_CONTROL, cache);
    for (k, v) in headers {
        if let Ok(v) = HeaderValue::from_str(&v) {
            h.insert(k, v);
        }
    }
    r
}

async fn slice(State(app): Shared, p: Params, q: Queries) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let array = m["array"].clone();
    let volume = s.volume(&array)?;
    let axis: Axis = m["axis"].parse()?;
    let position = finite(parse::<f64>(&m, "position")?, "position")?;
    let level: usize = parse(&m, "level")?;
    let (tx, ty): (usize, usize) = (parse(&m, "tx")?, parse(&m, "ty")?);
    let grid = s.level(volume, level)?;
    let place = tiles::place_slice(s, &grid, level, axis, position)?;
    let (size, quantised) = tile_options(&app, s, &array, &q)?;
    let window = tiles::tile_window(place.image, tx, ty, size)?;
    let cache = caching(s, &q);
    let tile = on_volume(&app, &s.id, &array, move |c, s, v, cancel| {
        tiles::slice_tile(c, s, v, level, &place, window, cancel)
    })
    .await?;
    let headers = vec![
        ("x-seisocc-index", place.index0.to_string()),
        ("x-seisocc-level-index", place.index.to_string()),
        ("x-seisocc-position", place.position.to_string()),
    ];
    Ok(tile_response(&tile, place.image, quantised, headers, cache))
}

/// Runs `work` on volume `array` of store `id` through the jobs.
async fn on_volume<T: Send + 'static>(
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
            let s = app.catalog.survey(&id)?;
            work(&app.catalog, s, s.volume(&array)?, cancel)
        })
        .await
}

/// `path=il,xl;il,xl;…` as points.
fn polyline(q: &HashMap<String, String>) -> Result<Vec<[f64; 2]>, ApiError> {
    let text = q
        .get("path")
        .ok_or_else(|| ApiError::bad("path", "path: missing (il,xl;il,xl;…)"))?;
    let pts: Vec<&str> = text.split(';').filter(|s| !s.is_empty()).collect();
    if pts.len() > tiles::MAX_SECTION_POINTS {
        return Err(ApiError::bad("path", "path: too many points"));
    }
    pts.iter()
        .map(|p| {
            let v = numbers(p, "path", 2)?;
            match v[..] {
                [a, b] => Ok([a, b]),
                _ => Err(ApiError::bad(
                    "path",
                    format!("path: '{p}' is not inline,crossline"),
                )),
            }
        })
        .collect()
}

async fn section(State(app): Shared, p: Params, q: Queries) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let array = m["array"].clone();
    let volume = s.volume(&array)?;
    let level: usize = parse(&m, "level")?;
    let (tx, ty): (usize, usize) = (parse(&m, "tx")?, parse(&m, "ty")?);
    let grid = s.level(volume, level)?;
    let traces = tiles::section_traces(s, &grid, level, &polyline(&q)?)?;
    let (size, quantised) = tile_options(&app, s, &array, &q)?;
    let image = [traces.len(), grid.shape[2]];
    let window = tiles::tile_window(image, tx, ty, size)?;
    let cache = caching(s, &q);
    let tile = on_volume(&app, &s.id, &array, move |c, s, v, cancel| {
        tiles::section_tile(c, s, v, level, &traces, window, cancel)
    })
    .await?;
    Ok(tile_response(&tile, image, quantised, Vec::new(), cache))
}

async fn brick(
    State(app): Shared,
    p: Params,
    q: Queries,
    request: HeaderMap,
) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let array = m["array"].clone();
    let volume = s.volume(&array)?;
    let level: usize = parse(&m, "level")?;
    let grid = s.level(volume, level)?;
    let b: [usize; 3] = [parse(&m, "i")?, parse(&m, "j")?, parse(&m, "k")?];
    for (a, f) in ["i", "j", "k"].into_iter().enumerate() {
        if b[a] >= grid.bricks()[a] {
            return Err(ApiError::bad(
                f,
                format!(
                    "{f} {}: level {level} has bricks 0..{} along it",
                    b[a],
                    grid.bricks()[a] - 1
                ),
            ));
        }
    }
    let (app2, id, name) = (app.clone(), s.id.clone(), array.clone());
    let frame = app
        .jobs
        .run(move |_| {
            let s = app2.catalog.survey(&id)?;
            Ok(s.volume(&name)?.read_encoded_brick(level, b)?)
        })
        .await?;
    let Some((frame, crc)) = frame else {
        return Ok(StatusCode::NO_CONTENT.into_response());
    };
    let etag = format!("\"{crc:08x}-{}\"", frame.len());
    if request
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag))
    {
        return Ok(StatusCode::NOT_MODIFIED.into_response());
    }
    let accepts_zstd = request
        .get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|e| e.trim().split(';').next() == Some("zstd"));
    let element = match volume.encoding() {
        bricks::Encoding::F32 => 4,
        bricks::Encoding::I16 { .. } => 2,
        bricks::Encoding::I8 { .. } => 1,
    };
    let shuffle = if volume.codec().shuffle && element > 1 {
        element
    } else {
        0
    };
    let e = grid.extent(b);
    let mut headers = vec![
        ("x-seisocc-brick", grid.brick.to_string()),
        (
            "x-seisocc-extent",
            format!(
                "{},{},{}",
                e[0].1 - e[0].0,
                e[1].1 - e[1].0,
                e[2].1 - e[2].0
            ),
        ),
        ("x-seisocc-shuffle", shuffle.to_string()),
        (
            "x-seisocc-encoding",
            volume
                .attributes()
                .get("encoding")
                .map_or("{}".into(), |v| v.to_string()),
        ),
    ];
    let body = if accepts_zstd {
        headers.push(("content-encoding", "zstd".into()));
        frame
    } else {
        zstd::decode_all(&frame[..]).map_err(ApiError::store)?
    };
    let mut r = Response::new(Body::from(body));
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    h.insert(header::CACHE_CONTROL, caching(s, &q));
    h.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    for (k, v) in headers {
        if let Ok(v) = HeaderValue::from_str(&v) {
            h.insert(k, v);
        }
    }
    Ok(r)
}

async fn brick_stats(State(app): Shared, p: Params) -> Result<Response, ApiError> {
    let m = params(p)?;
    let s = survey(&app, &m)?;
    let volume = s.volume(&m["array"])?;
    let level: usize = parse(&m, "level")?;
    let grid = s.level(volume, level)?;
    let path = names::brick_stats(volume.name(), level);
    if !s.store.exists(&path) {
        return Err(ApiError::missing(
            "array",
            format!("'{}' has no brick statistics", volume.name()),
        ));
    }
    let (_, values, _) = s.store.read_plain::<f64>(&path)?;
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let b = grid.bricks();
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (
                header::HeaderName::from_static("x-seisocc-bricks"),
                format!("{},{},{}", b[0], b[1], b[2]),
            ),
            (
                header::HeaderName::from_static("x-seisocc-fields"),
                "min,max,valid,sum".to_string(),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// The bin count of a histogram or spectrum request.
fn bins(q: &HashMap<String, String>) -> Result<usize, ApiError> {
    let bins = optional::<usize>(q, "bins")?.unwrap_or(256);
    if bins == 0 || bins > stats::MAX_BINS {
        return Err(ApiError::bad(
            "bins",
            format!("bins {bins}: 1 to {}", stats::MAX_BINS),
        ));
    }
    Ok(bins)
}

async fn histogram(State(app): Shared, p: Params, q: Queries) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let array = m["array"].clone();
    let volume = s.volume(&array)?;
    let bins = bins(&q)?;
    let level = optional::<usize>(&q, "level")?.unwrap_or(0);
    s.level(volume, level)?;
    let range = match q.get("range") {
        Some(r) => match numbers(r, "range", 2)?[..] {
            [lo, hi] if hi > lo => (lo, hi),
            _ => {
                return Err(ApiError::bad(
                    "range",
                    format!("range '{r}': lo,hi with hi > lo"),
                ))
            }
        },
        None => stats::value_range(s, &array).ok_or_else(|| {
            ApiError::bad(
                "range",
                format!("'{array}' has no recorded range: give range=lo,hi"),
            )
        })?,
    };
    let region = match q.get("region").filter(|r| !r.is_empty()) {
        Some(r) => Some(stats::region(s, &array, r)?),
        None => None,
    };
    let key = format!("h|{}|{array}|{level}|{bins}|{range:?}|{region:?}", s.id);
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |cancel| {
            app2.catalog.memo(key, || {
                let s = app2.catalog.survey(&id)?;
                stats::histogram(s, &array, level, bins, range, region, cancel)
            })
        })
        .await?;
    Ok(Json((*v).clone()))
}

async fn percentiles(State(app): Shared, p: Params, q: Queries) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let ps = numbers(
        q.get("p").map_or("0.1,1,50,99,99.9", String::as_str),
        "p",
        64,
    )?;
    if ps.iter().any(|p| !(0.0..=100.0).contains(p)) {
        return Err(ApiError::bad("p", "p: percentiles are 0 to 100"));
    }
    Ok(Json(stats::percentiles(s, &m["array"], &ps)?))
}

async fn spectrum(State(app): Shared, p: Params, q: Queries) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let name = q
        .get("name")
        .cloned()
        .unwrap_or_else(|| names::OCCLUSION.into());
    let options = SpectrumOptions {
        bins: bins(&q)?,
        region: match q.get("region").filter(|r| !r.is_empty()) {
            Some(r) => Some(stats::region(s, &name, r)?),
            None => None,
        },
        level: optional(&q, "level")?,
        name,
    };
    let key = format!(
        "s|{}|{}|{:?}|{}|{:?}",
        s.id, options.name, options.level, options.bins, options.region
    );
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |_| {
            app2.catalog
                .memo(key, || stats::spectrum(app2.catalog.survey(&id)?, &options))
        })
        .await?;
    Ok(Json((*v).clone()))
}

async fn voxel(State(app): Shared, p: Params, q: Queries) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let at = [
        finite(parse(&q, "inline")?, "inline")?,
        finite(parse(&q, "crossline")?, "crossline")?,
        finite(parse(&q, "time")?, "time")?,
    ];
    let bins = bins(&q)?;
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |cancel| stats::voxel(&app2.catalog, app2.catalog.survey(&id)?, at, bins, cancel))
        .await?;
    Ok(Json(v))
}

/// Most points a batch pick may ask for.
pub const MAX_POINTS: usize = 4096;

async fn voxels(State(app): Shared, p: Params, q: Queries) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = survey(&app, &m)?;
    let text = q
        .get("points")
        .ok_or_else(|| ApiError::bad("points", "points: missing (il,xl,t;il,xl,t;…)"))?;
    let list: Vec<&str> = text.split(';').filter(|p| !p.is_empty()).collect();
    if list.is_empty() || list.len() > MAX_POINTS {
        return Err(ApiError::bad(
            "points",
            format!("points: 1 to {MAX_POINTS} points"),
        ));
    }
    let points: Vec<[f64; 3]> = list
        .iter()
        .map(|p| match numbers(p, "points", 3)?[..] {
            [a, b, c] => Ok([a, b, c]),
            _ => Err(ApiError::bad(
                "points",
                format!("points: '{p}' is not inline,crossline,time"),
            )),
        })
        .collect::<Result<_, _>>()?;
    let bins = bins(&q)?;
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |cancel| {
            let s = app2.catalog.survey(&id)?;
            let picks: Vec<Value> = points
                .iter()
                .map(|&at| stats::voxel(&app2.catalog, s, at, bins, cancel))
                .collect::<Result<_, _>>()?;
            Ok(json!({ "points": picks }))
        })
        .await?;
    Ok(Json(v))
}

async fn zarr_file(
    State(app): Shared,
    p: Params,
    request: HeaderMap,
) -> Result<Response, ApiError> {
    let m = params(p)?;
    let s = survey(&app, &m)?;
    let path = m.get("path").cloned().unwrap_or_default();
    let file = zarr::resolve(s, &path)?;
    let (app2, id, file2) = (app.clone(), s.id.clone(), file.clone());
    let bytes: Arc<Vec<u8>> = app
        .jobs
        .run(move |_| {
            let s = app2.catalog.survey(&id)?;
            let raw = || std::fs::read(&file2).map_err(|e| ApiError::store(format!("{path}: {e}")));
            if let Some((v, level, element)) = zarr::shuffled_shard(s, &path) {
                return app2.shards.get_or_make(&file2, || {
                    let per_shard = chunks_per_shard(s, &v, level)?;
                    zarr::unshuffle_shard(&raw()?, per_shard, element)
                        .map_err(|e| ApiError::store(format!("{path}: {e}")))
                });
            }
            let bytes = raw()?;
            Ok(Arc::new(zarr::metadata(s, &path, &bytes).unwrap_or(bytes)))
        })
        .await?;
    let len = bytes.len() as u64;
    let range = zarr::byte_range(
        request.get(header::RANGE).and_then(|v| v.to_str().ok()),
        len,
    )?;
    let content_type = if file.ends_with("zarr.json") {
        "application/json"
    } else {
        "application/octet-stream"
    };
    let mut r = match range {
        None => Response::new(Body::from(bytes.to_vec())),
        Some((a, b)) => {
            let mut r = Response::new(Body::from(bytes[a as usize..b as usize].to_vec()));
            *r.status_mut() = StatusCode::PARTIAL_CONTENT;
            if let Ok(v) = HeaderValue::from_str(&format!("bytes {a}-{}/{len}", b - 1)) {
                r.headers_mut().insert(header::CONTENT_RANGE, v);
            }
            r
        }
    };
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(r)
}

/// Bricks per shard of a level array, from its metadata.
fn chunks_per_shard(s: &Survey, volume: &str, level: usize) -> Result<usize, ApiError> {
    let path = s
        .root
        .join(volume)
        .join(level.to_string())
        .join("zarr.json");
    let meta: Value = std::fs::read(&path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| ApiError::store(format!("{}: unreadable metadata", path.display())))?;
    let shape =
        |v: &Value| -> Option<Vec<u64>> { v.as_array()?.iter().map(Value::as_u64).collect() };
    let outer = shape(&meta["chunk_grid"]["configuration"]["chunk_shape"]);
    let inner = shape(&meta["codecs"][0]["configuration"]["chunk_shape"]);
    match (outer, inner) {
        (Some(o), Some(i)) if o.len() == i.len() && i.iter().all(|&x| x > 0) => {
            Ok(o.iter().zip(&i).map(|(a, b)| (a / b) as usize).product())
        }
        _ => Err(ApiError::store(format!(
            "{}: no shard and brick shapes",
            path.display()
        ))),
    }
}

/// Answers any other path.
pub async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::missing("path", format!("{}: no such page or API route", uri.path()))
}
