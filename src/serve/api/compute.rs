//! Jobs from the page: `POST /api/stores/{id}/occlusion` starts `seisocc occlusion` on the
//! store (its JSON body: the fields of [`JobRequest`], refused with the field named as the CLI
//! names its flag), `GET …/jobs/{job}` says how it stands, `…/jobs/{job}/events` streams its
//! progress as server-sent events until it ends, and `DELETE …/jobs/{job}` cancels it. The
//! survey is reopened when a job completes, so that the spectrum and the bricks the page asks
//! for next are the new volume's.

use std::convert::Infallible;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::stream::{self, Stream};
use serde_json::{json, Map, Value};

use super::request::{params, survey, Params, Shared};
use crate::occlusion::JobRequest;
use crate::occlusion::{run_until, Device, OcclusionError};
use crate::serve::error::ApiError;
use crate::serve::tasks::{TaskState, Tasks};
use crate::store::names;

/// The request's fields checked one by one, so that a wrong value is refused naming its key.
fn job_request(body: &[u8]) -> Result<JobRequest, ApiError> {
    let value: Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad("body", format!("the body is not JSON: {e}")))?;
    let Value::Object(fields) = value else {
        return Err(ApiError::bad(
            "body",
            "the body is a JSON object of the job's fields",
        ));
    };
    for (key, v) in &fields {
        let one = Value::Object(Map::from_iter([(key.clone(), v.clone())]));
        serde_json::from_value::<JobRequest>(one)
            .map_err(|e| ApiError::bad(key, format!("{key}: {e}")))?;
    }
    let mut request: JobRequest = serde_json::from_value(Value::Object(fields.clone()))
        .map_err(|e| ApiError::bad("body", e.to_string()))?;
    if !fields.contains_key("device") {
        request.device = Device::Auto;
    }
    let (kind, _) = request.mapping.split_once(':').unwrap_or_default();
    if matches!(kind, "opacity" | "lut") {
        return Err(ApiError::bad(
            "mapping",
            format!("mapping '{kind}:' reads a file on the server: send its points as points:S0,M0;S1,M1;…"),
        ));
    }
    Ok(request)
}

pub(super) async fn start_occlusion(State(app): Shared, p: Params, body: Bytes) -> Response {
    match start(app, p, body).await {
        Ok(v) => (StatusCode::ACCEPTED, Json(v)).into_response(),
        Err(e) => e.into_response(),
    }
}

async fn start(
    app: std::sync::Arc<super::request::App>,
    p: Params,
    body: Bytes,
) -> Result<Value, ApiError> {
    let m = params(p)?;
    let s = survey(&app, &m)?;
    let mut request = job_request(&body)?;
    if request.memory == JobRequest::default().memory {
        request.memory = app.job_memory;
    }
    let mut job = request
        .job_unless_auto()
        .map_err(|e| ApiError::bad(e.field, e.message))?;
    let input = s.volume(&request.input)?;
    let total = match input.levels().get(request.level) {
        Some(g) => g.shape.iter().product::<usize>() as u64,
        None => {
            return Err(ApiError::bad(
                "level",
                format!(
                    "level {}: '{}' has levels 0..{}",
                    request.level,
                    request.input,
                    input.levels().len() - 1
                ),
            ))
        }
    };
    if s.volumes.contains_key(&request.name) && !request.overwrite {
        return Err(ApiError::bad(
            "name",
            format!(
                "a volume '{}' exists: choose another name, or overwrite",
                request.name
            ),
        ));
    }
    let (root, id, catalog) = (s.root.clone(), s.id.clone(), app.catalog.clone());
    let echo = echo(&request);
    let task = app
        .tasks
        .start(&id.clone(), "occlusion", total, echo, move |task| {
            if request.mapping == "auto" {
                let r = request
                    .radii()
                    .map_err(failed)?
                    .into_iter()
                    .max()
                    .unwrap_or(0);
                let options = crate::adaptive::SelectOptions {
                    input: request.input.clone(),
                    level: request.level,
                    radius: (r as f64 / (1u64 << request.level) as f64).round() as usize,
                    interval: request.auto_interval.map_or((0.0, 1.0), |[a, b]| (a, b)),
                    ..Default::default()
                };
                let selection = crate::adaptive::select(&root, &options).map_err(failed)?;
                request.mapping = selection.winner;
                job = request.job().map_err(failed)?;
            }
            let summary = run_until(&root, &job, None, &|n| task.advance(n), task.cancelled())
                .map_err(|e| match e {
                    OcclusionError::Cancelled => (TaskState::Cancelled, e.to_string()),
                    e => failed(e),
                })?;
            catalog.reload(&id).map_err(failed)?;
            Ok(serde_json::to_value(&summary).unwrap_or(Value::Null))
        })?;
    Ok(json!({
        "job": task.id,
        "status": format!("/api/stores/{}/jobs/{}", s.id, task.id),
        "events": format!("/api/stores/{}/jobs/{}/events", s.id, task.id),
    }))
}

fn failed(e: impl std::fmt::Display) -> (TaskState, String) {
    (TaskState::Failed, e.to_string())
}

/// What a job was asked, as the page shows it.
fn echo(r: &JobRequest) -> Value {
    json!({
        "radii": r.radii().ok(),
        "mask": format!("{:?}", r.mask).to_lowercase(),
        "mapping": r.mapping,
        "boundary": r.boundary,
        "range_sigma": r.range_sigma,
        "level": r.level,
        "input": r.input,
        "name": r.name,
        "region": r.region,
    })
}

fn task_of(
    tasks: &Tasks,
    m: &std::collections::HashMap<String, String>,
) -> Result<std::sync::Arc<crate::serve::tasks::Task>, ApiError> {
    tasks.get(
        m.get("id").map_or("", String::as_str),
        m.get("job").map_or("", String::as_str),
    )
}

pub(super) async fn status(State(app): Shared, p: Params) -> Result<Json<Value>, ApiError> {
    let m = params(p)?;
    survey(&app, &m)?;
    let task = task_of(&app.tasks, &m)?;
    Ok(Json(
        serde_json::to_value(task.snapshot()).unwrap_or(Value::Null),
    ))
}

pub(super) async fn cancel(State(app): Shared, p: Params) -> Result<Response, ApiError> {
    let m = params(p)?;
    survey(&app, &m)?;
    let task = task_of(&app.tasks, &m)?;
    task.cancel();
    let snapshot = serde_json::to_value(task.snapshot()).unwrap_or(Value::Null);
    Ok((StatusCode::ACCEPTED, Json(snapshot)).into_response())
}

/// `progress` events while the job runs, then one `end` event, and the stream closes.
pub(super) async fn events(
    State(app): Shared,
    p: Params,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let m = params(p)?;
    survey(&app, &m)?;
    let task = task_of(&app.tasks, &m)?;
    let rx = task.follow();
    // (receiver, whether the current snapshot is still to be sent, ended)
    let stream = stream::unfold((rx, true, false), |(mut rx, first, ended)| async move {
        if ended {
            return None;
        }
        if !first && rx.changed().await.is_err() {
            // The job's sender is gone only once it ended and was replaced: its last state
            // was sent.
            return None;
        }
        let s = rx.borrow_and_update().clone();
        let end = s.state != TaskState::Running;
        let event = Event::default()
            .event(if end { "end" } else { "progress" })
            .json_data(&s)
            .unwrap_or_default();
        Some((Ok(event), (rx, false, end)))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

/// The latest job on a store, so that a reloaded page finds one in flight.
pub(super) async fn latest(State(app): Shared, p: Params) -> Result<Json<Value>, ApiError> {
    let m = params(p)?;
    let s = survey(&app, &m)?;
    let latest = app.tasks.latest(&s.id).map(|t| t.snapshot());
    Ok(Json(
        json!({ "job": latest, "volumes": s.volumes.keys().filter(|n| *n != names::AMPLITUDE).collect::<Vec<_>>() }),
    ))
}

/// Cells per axis of a candidate's spectrum thumbnail.
const THUMB: usize = 32;

/// `GET …/mappings?radius=R&interval=LO,HI&level=K`: `seisocc select-mapping` — the mapping
/// families ranked by how well they separate the interval's structures — with each
/// candidate's sampled spectrum as a THUMB² grid of counts (intensity fastest, occlusion
/// upwards), for the page's "auto" choice. Memoised per store version and request.
pub(super) async fn mappings(
    State(app): Shared,
    p: Params,
    q: super::request::Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, super::request::queries(q)?);
    let s = survey(&app, &m)?;
    let radius: usize = super::request::parse(&q, "radius")?;
    let level = super::request::optional::<usize>(&q, "level")?.unwrap_or(0);
    let interval = match q.get("interval") {
        None => (0.0, 1.0),
        Some(text) => match super::request::numbers(text, "interval", 2)?[..] {
            [a, b] => (a, b),
            _ => {
                return Err(ApiError::bad(
                    "interval",
                    format!("interval '{text}': LO,HI"),
                ))
            }
        },
    };
    let key = format!("m|{}|{radius}|{level}|{interval:?}", s.key());
    let (root, app2) = (s.root.clone(), app.clone());
    let v = app
        .jobs
        .run(move |_| {
            app2.catalog.memo(key, || {
                let options = crate::adaptive::SelectOptions {
                    level,
                    radius,
                    interval,
                    ..Default::default()
                };
                let sel = crate::adaptive::select(&root, &options).map_err(|e| match e {
                    crate::adaptive::AdaptiveError::Request(why) => {
                        let field = ["interval", "level"]
                            .into_iter()
                            .find(|f| why.contains(f))
                            .unwrap_or("radius");
                        ApiError::bad(field, why)
                    }
                    e => ApiError::store(e),
                })?;
                let thumbnails: Vec<Vec<u32>> = sel
                    .spectra
                    .iter()
                    .map(|points| {
                        let mut grid = vec![0u32; THUMB * THUMB];
                        let cell = |x: f64| ((x * THUMB as f64) as usize).min(THUMB - 1);
                        for [i, o] in points {
                            grid[cell(*o) * THUMB + cell(*i)] += 1;
                        }
                        grid
                    })
                    .collect();
                let mut v = serde_json::to_value(&sel).map_err(ApiError::store)?;
                v["thumbnails"] = json!(thumbnails);
                v["thumbnail_size"] = json!(THUMB);
                Ok(v)
            })
        })
        .await?;
    Ok(Json((*v).clone()))
}
