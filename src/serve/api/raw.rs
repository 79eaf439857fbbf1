//! Raw routes: a stored brick's frame as stored, or for display as u16 over the array's range
//! (`/brick/…?format=u16`, with its apron from the neighbours' faces with `apron=1`), a
//! level's brick statistics
//! (`/brick_stats/…`), and the store's files as a Zarr v3 tree (`/zarr/…`, see
//! `serve::zarr`).

use std::sync::Arc;

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

use super::request::{caching, params, parse, queries, survey, Params, Queries, Shared};
use crate::serve::catalog::Survey;
use crate::serve::error::ApiError;
use crate::serve::tiles::Quantised;
use crate::serve::{stats, zarr};
use crate::store::names;
pub(super) async fn brick(
    State(app): Shared,
    p: Params,
    q: Queries,
    request: HeaderMap,
) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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
    // For display: u16 over the array's range (0 invalid), shuffled and zstd-compressed here.
    let quantised = match q.get("format").map(String::as_str) {
        None | Some("stored") => None,
        Some("u16") => {
            let (lo, hi) = stats::value_range(s, &array).ok_or_else(|| {
                ApiError::bad("format", format!("'{array}' has no recorded range for u16"))
            })?;
            Some(Quantised::over(lo, hi))
        }
        Some(f) => {
            return Err(ApiError::bad(
                "format",
                format!("format '{f}': stored or u16"),
            ))
        }
    };
    // With its apron (the upper neighbours' first voxels, from their stored faces): for display.
    let apron = match q.get("apron").map(String::as_str) {
        None | Some("0") => false,
        Some("1") if quantised.is_none() => {
            return Err(ApiError::bad("apron", "apron=1 needs format=u16"))
        }
        Some("1") if !volume.has_faces(level) => {
            return Err(ApiError::bad(
                "apron",
                format!("'{array}' level {level} has no stored faces (written before them)"),
            ))
        }
        Some("1") => true,
        Some(a) => return Err(ApiError::bad("apron", format!("apron '{a}': 0 or 1"))),
    };
    let (app2, id, name) = (app.clone(), s.id.clone(), array.clone());
    let frame = app
        .jobs
        .run(move |_| {
            let s = &app2.catalog.survey(&id)?;
            let volume = s.volume(&name)?;
            let Some(q) = quantised else {
                return Ok(volume.read_encoded_brick(level, b)?);
            };
            let Some(mut data) = volume.read_brick(level, b)? else {
                return Ok(None);
            };
            let grid = volume.levels()[level];
            if apron {
                let key = Arc::<str>::from(format!("{}/{name}/faces", s.key()));
                data = bricks::faces::with_apron(&grid, b, &data, |nb| {
                    app2.catalog
                        .cache
                        .get_or_load((key.clone(), level, nb), || {
                            volume.read_faces(level, nb).map(|o| o.map(Arc::new))
                        })
                })?;
            }
            // The brick's whole shape (with the apron, one more along each axis), as stored
            // bricks are: voxels past the survey's edge are invalid.
            let n = grid.brick + apron as usize;
            let mut bytes = vec![0u8; 2 * n * n * n];
            for ((i, j, k), &v) in data.indexed_iter() {
                let at = 2 * ((i * n + j) * n + k);
                bytes[at..at + 2].copy_from_slice(&q.encode(v).to_le_bytes());
            }
            let mut shuffled = vec![0u8; bytes.len()];
            bricks::shuffle::shuffle(&bytes, &mut shuffled, 2);
            let frame = zstd::encode_all(&shuffled[..], 1).map_err(ApiError::store)?;
            let crc = crc32c::crc32c(&frame);
            Ok(Some((frame, crc)))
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
        _ if quantised.is_some() => 2,
        bricks::Encoding::F32 => 4,
        bricks::Encoding::I16 { .. } => 2,
        bricks::Encoding::I8 { .. } => 1,
    };
    let shuffle = if (quantised.is_some() || volume.codec().shuffle) && element > 1 {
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
        ("x-seisocc-apron", (apron as u8).to_string()),
        (
            "x-seisocc-encoding",
            match quantised {
                Some(q) => {
                    serde_json::json!({"type": "u16", "lo": q.lo, "step": q.step}).to_string()
                }
                None => volume
                    .attributes()
                    .get("encoding")
                    .map_or("{}".into(), |v| v.to_string()),
            },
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

pub(super) async fn brick_stats(State(app): Shared, p: Params) -> Result<Response, ApiError> {
    let m = params(p)?;
    let s = &survey(&app, &m)?;
    let volume = s.volume(&m["array"])?;
    let level: usize = parse(&m, "level")?;
    let path = names::brick_stats(volume.name(), level);
    if !s.store.exists(&path) {
        return Err(ApiError::missing(
            "array",
            format!("'{}' has no brick statistics", volume.name()),
        ));
    }
    let (_, values, _) = s.store.read_plain::<f64>(&path)?;
    let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    per_brick(s.level(volume, level)?, "min,max,valid,sum", bytes)
}

/// `GET …/brick_reach/{array}/{level}`: per brick, the (min, max) of every voxel its trilinear
/// samples read (f32 pairs, C order; NaN: nothing valid). 404 for a volume written before the
/// store kept them (the page then joins brick statistics).
pub(super) async fn brick_reach(State(app): Shared, p: Params) -> Result<Response, ApiError> {
    let m = params(p)?;
    let s = &survey(&app, &m)?;
    let volume = s.volume(&m["array"])?;
    let level: usize = parse(&m, "level")?;
    let path = names::brick_reach(volume.name(), level);
    if !s.store.exists(&path) {
        return Err(ApiError::missing(
            "array",
            format!("'{}' has no brick reach ranges", volume.name()),
        ));
    }
    let (_, values, _) = s.store.read_plain::<f32>(&path)?;
    let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    per_brick(s.level(volume, level)?, "min,max", bytes)
}

/// A per-brick array's bytes, with the brick grid and the fields in its headers.
fn per_brick(grid: bricks::BrickGrid, fields: &str, bytes: Vec<u8>) -> Result<Response, ApiError> {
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
                fields.to_string(),
            ),
        ],
        bytes,
    )
        .into_response())
}

pub(super) async fn zarr_file(
    State(app): Shared,
    p: Params,
    request: HeaderMap,
) -> Result<Response, ApiError> {
    let m = params(p)?;
    let s = &survey(&app, &m)?;
    let path = m.get("path").cloned().unwrap_or_default();
    let file = zarr::resolve(s, &path)?;
    let (app2, id, file2) = (app.clone(), s.id.clone(), file.clone());
    let bytes: Arc<Vec<u8>> = app
        .jobs
        .run(move |_| {
            let s = &app2.catalog.survey(&id)?;
            let raw = || std::fs::read(&file2).map_err(|e| ApiError::store(format!("{path}: {e}")));
            if let Some((v, level, element)) = zarr::shuffled_shard(s, &path) {
                let key = std::path::PathBuf::from(format!("{}#{}", s.version, file2.display()));
                return app2.shards.get_or_make(&key, || {
                    let per_shard = chunks_per_shard(s, &v, level)?;
                    zarr::unshuffle_shard(&raw()?, per_shard, element)
                        .map_err(|e| ApiError::store(format!("{path}: {e}")))
                });
            }
            if bricks::seal::is_metadata(&path) {
                let parent = path.trim_end_matches("zarr.json").trim_end_matches('/');
                let meta = s
                    .store
                    .metadata(parent)
                    .map_err(ApiError::store)?
                    .ok_or_else(|| ApiError::store(format!("{path}: no metadata")))?;
                return Ok(Arc::new(zarr::metadata(s, parent, meta)));
            }
            Ok(Arc::new(raw()?))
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
    // The body shares the cached bytes (a client slow to read holds a reference, not a copy).
    let shared = axum::body::Bytes::from_owner(Held(bytes));
    let mut r = match range {
        None => Response::new(Body::from(shared)),
        Some((a, b)) => {
            let mut r = Response::new(Body::from(shared.slice(a as usize..b as usize)));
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

/// A file's bytes as held by the shard cache, as a response body's owner.
struct Held(Arc<Vec<u8>>);

impl AsRef<[u8]> for Held {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

/// Bricks per shard of a level array, from its metadata.
fn chunks_per_shard(s: &Survey, volume: &str, level: usize) -> Result<usize, ApiError> {
    let path = format!("{volume}/{level}/zarr.json");
    let meta = s
        .store
        .metadata(&format!("{volume}/{level}"))
        .map_err(|e| ApiError::store(e.to_string()))?
        .ok_or_else(|| ApiError::store(format!("{path}: no metadata")))?;
    let shape =
        |v: &Value| -> Option<Vec<u64>> { v.as_array()?.iter().map(Value::as_u64).collect() };
    let outer = shape(&meta["chunk_grid"]["configuration"]["chunk_shape"]);
    let inner = shape(&meta["codecs"][0]["configuration"]["chunk_shape"]);
    match (outer, inner) {
        (Some(o), Some(i)) if o.len() == i.len() && i.iter().all(|&x| x > 0) => {
            Ok(o.iter().zip(&i).map(|(a, b)| (a / b) as usize).product())
        }
        _ => Err(ApiError::store(format!(
            "{path}: no shard and brick shapes"
        ))),
    }
}
