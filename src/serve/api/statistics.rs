//! Statistics routes: the amplitude histogram and percentiles, the occlusion spectrum (of
//! the survey or a region, the same counts as `seisocc spectrum`), and voxel picks.

use std::collections::HashMap;

use axum::extract::State;
use axum::Json;
use serde_json::{json, Value};

use super::request::{
    finite, numbers, optional, params, parse, queries, survey, Params, Queries, Shared,
};
use crate::serve::error::ApiError;
use crate::serve::stats;
use crate::spectrum::SpectrumOptions;
use crate::store::names;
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

pub(super) async fn histogram(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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
    let key = format!("h|{}|{array}|{level}|{bins}|{range:?}|{region:?}", s.key());
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |cancel| {
            app2.catalog.memo(key, || {
                let s = &app2.catalog.survey(&id)?;
                stats::histogram(s, &array, level, bins, range, region, cancel)
            })
        })
        .await?;
    Ok(Json((*v).clone()))
}

pub(super) async fn percentiles(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
    let ps = numbers(
        q.get("p").map_or("0.1,1,50,99,99.9", String::as_str),
        "p",
        64,
    )?;
    if ps.iter().any(|p| !(0.0..=100.0).contains(p)) {
        return Err(ApiError::bad("p", "p: percentiles are 0 to 100"));
    }
    // The histogram (2^19 counts) is read and decoded off the async threads.
    let key = format!("p|{}|{}|{ps:?}", s.key(), m["array"]);
    let (app2, id, array) = (app.clone(), s.id.clone(), m["array"].clone());
    let v = app
        .jobs
        .run(move |_| {
            app2.catalog.memo(key, || {
                let s = app2.catalog.survey(&id)?;
                stats::percentiles(&s, &array, &ps)
            })
        })
        .await?;
    Ok(Json((*v).clone()))
}

pub(super) async fn spectrum(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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
        s.key(),
        options.name,
        options.level,
        options.bins,
        options.region
    );
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |_| {
            app2.catalog.memo(key, || {
                stats::spectrum(&*app2.catalog.survey(&id)?, &options)
            })
        })
        .await?;
    Ok(Json((*v).clone()))
}

pub(super) async fn voxel(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
    let at = [
        finite(parse(&q, "inline")?, "inline")?,
        finite(parse(&q, "crossline")?, "crossline")?,
        finite(parse(&q, "time")?, "time")?,
    ];
    let bins = bins(&q)?;
    let (app2, id) = (app.clone(), s.id.clone());
    let v = app
        .jobs
        .run(move |cancel| {
            stats::voxel(&app2.catalog, &*app2.catalog.survey(&id)?, at, bins, cancel)
        })
        .await?;
    Ok(Json(v))
}

/// Most points a batch pick may ask for.
pub const MAX_POINTS: usize = 4096;

pub(super) async fn voxels(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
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
            let s = &app2.catalog.survey(&id)?;
            let picks: Vec<Value> = points
                .iter()
                .map(|&at| stats::voxel(&app2.catalog, s, at, bins, cancel))
                .collect::<Result<_, _>>()?;
            Ok(json!({ "points": picks }))
        })
        .await?;
    Ok(Json(v))
}
