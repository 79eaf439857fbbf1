//! Image routes: slice tiles (an inline, crossline or time slice at a level) and the tiles of
//! a vertical section along a polyline, as f32 or u16 with their geometry in headers. What
//! they hold is cut in `serve::tiles`.

use std::collections::HashMap;

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::Response;

use super::request::{
    caching, finite, numbers, on_volume, optional, params, parse, queries, survey, App, Params,
    Queries, Shared,
};
use crate::serve::catalog::Survey;
use crate::serve::error::ApiError;
use crate::serve::stats;
use crate::serve::tiles::{self, Axis, Quantised, Tile};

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

pub(super) async fn slice(State(app): Shared, p: Params, q: Queries) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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

pub(super) async fn section(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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
