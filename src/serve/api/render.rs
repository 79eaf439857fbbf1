//! `GET /api/stores/{id}/render`: a picture of the survey from the server's raycaster, for a
//! camera, a transfer function (the JSON `seisocc render --tf` reads, same validation) and a
//! mode, as PNG with its render statistics (the `--stats` JSON) in `x-seisocc-stats`. A
//! hardware GPU draws it where there is one, else the CPU; `device=cpu` asks for the CPU,
//! the reference renderer. Renders run one at a time, each scene's bricks cached within the
//! server's memory budget.

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::Response;
use std::collections::HashMap;

use super::request::{finite, numbers, optional, params, queries, survey, Params, Queries, Shared};
use crate::gpu::{AdapterChoice, GpuContext};
use crate::render::Plane;
use crate::render::{
    draw_outline, render_cpu, Camera, Frame, GpuRenderer, Mode, RenderError, RenderOptions, Scene,
    TransferFunction,
};
use crate::serve::catalog::{Snap, Survey};
use crate::serve::error::ApiError;
use crate::serve::tiles::Axis;
use crate::store::names;
use crate::store::region::RegionSpec;

/// The largest picture side.
pub const MAX_SIDE: usize = 2048;
/// The most cutting planes (what the GPU draws).
pub const MAX_PLANES: usize = crate::render::MAX_PLANES;

/// The options a render request asks for (defaults: `seisocc render`'s).
fn options(s: &Survey, q: &HashMap<String, String>) -> Result<RenderOptions, ApiError> {
    let levels = s.volume(names::AMPLITUDE)?.levels().len();
    let mut o = RenderOptions::default();
    if let Some(text) = q.get("size") {
        let wh: Vec<usize> = text.split('x').filter_map(|s| s.parse().ok()).collect();
        match wh[..] {
            [w, h] if (16..=MAX_SIDE).contains(&w) && (16..=MAX_SIDE).contains(&h) => {
                (o.width, o.height) = (w, h)
            }
            _ => {
                return Err(ApiError::bad(
                    "size",
                    format!("size '{text}': WIDTHxHEIGHT, each 16 to {MAX_SIDE}"),
                ))
            }
        }
    }
    if let Some(text) = q.get("camera") {
        match numbers(text, "camera", 3)?[..] {
            [az, el, dist] if el.abs() <= 90.0 && dist > 0.0 => {
                o.camera = Camera {
                    azimuth: az,
                    elevation: el,
                    distance: dist,
                    ..o.camera
                }
            }
            _ => {
                return Err(ApiError::bad(
                    "camera",
                    format!(
                    "camera '{text}': AZIMUTH,ELEVATION,DISTANCE (|elevation| ≤ 90, distance > 0)"
                ),
                ))
            }
        }
    }
    if let Some(fov) = optional::<f64>(q, "fov")? {
        if !(1.0..=120.0).contains(&finite(fov, "fov")?) {
            return Err(ApiError::bad("fov", format!("fov {fov}: 1 to 120 degrees")));
        }
        o.camera.fov = fov;
    }
    o.mode = match q.get("mode").map(String::as_str) {
        None | Some("composite") => Mode::Composite,
        Some("mip") => Mode::Mip,
        Some("iso") => Mode::Iso,
        Some(m) => {
            return Err(ApiError::bad(
                "mode",
                format!("mode '{m}': composite, mip or iso"),
            ))
        }
    };
    match (o.mode, optional::<f64>(q, "iso")?) {
        (Mode::Iso, Some(v)) => o.iso = finite(v, "iso")?,
        (Mode::Iso, None) => return Err(ApiError::bad("iso", "iso: mode iso needs a value")),
        (_, Some(_)) => return Err(ApiError::bad("iso", "iso: only for mode iso")),
        (_, None) => {}
    }
    if let Some(level) = optional::<usize>(q, "level")? {
        if level >= levels {
            return Err(ApiError::bad(
                "level",
                format!("level {level}: the store has levels 0..{}", levels - 1),
            ));
        }
        o.level = Some(level);
    }
    if let Some(quality) = optional::<f64>(q, "quality")? {
        if !(finite(quality, "quality")? > 0.0 && quality <= 64.0) {
            return Err(ApiError::bad(
                "quality",
                format!("quality {quality}: (0, 64]"),
            ));
        }
        o.quality = quality;
    }
    if let Some(samples) = optional::<f64>(q, "samples")? {
        if !(0.25..=16.0).contains(&finite(samples, "samples")?) {
            return Err(ApiError::bad(
                "samples",
                format!("samples {samples}: 0.25 to 16 per voxel"),
            ));
        }
        o.samples_per_voxel = samples;
    }
    if let Some(text) = q.get("clip").filter(|t| !t.is_empty()) {
        let spec: RegionSpec = text
            .parse()
            .map_err(|e: crate::store::region::RegionError| ApiError::bad("clip", e.to_string()))?;
        let r = crate::spectrum::resolve_region(&s.store, names::AMPLITUDE, &spec)
            .map_err(|e| ApiError::bad("clip", e.to_string()))?;
        o.clip = Some([0, 1, 2].map(|a| [r.lo[a], r.hi[a] - 1]));
    }
    // Cutting planes: `axis:position;…` in survey units, each at its nearest line.
    for cut in q
        .get("cut")
        .map_or("", String::as_str)
        .split(';')
        .filter(|c| !c.is_empty())
    {
        let (axis, at) = cut
            .split_once(':')
            .ok_or_else(|| ApiError::bad("cut", format!("cut '{cut}': AXIS:POSITION")))?;
        let axis = axis
            .parse::<Axis>()
            .map_err(|_| ApiError::bad("cut", format!("cut '{cut}': inline, crossline or time")))?
            as usize;
        let at = at
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| ApiError::bad("cut", format!("cut '{cut}': not a number")))?;
        let index = s.axes[axis].snap(at, "cut")?;
        o.planes.push(Plane {
            axis,
            at: index as f64,
        });
    }
    if o.planes.len() > MAX_PLANES {
        return Err(ApiError::bad(
            "cut",
            format!("at most {MAX_PLANES} cutting planes"),
        ));
    }
    o.shading = match q.get("shading").map(String::as_str) {
        None | Some("0") | Some("false") => false,
        Some("1") | Some("true") => true,
        Some(s) => return Err(ApiError::bad("shading", format!("shading '{s}': 0 or 1"))),
    };
    Ok(o)
}

/// The `z_scale` a request asks for (world units per ms of the samples; default 1).
pub(super) fn z_scale(q: &HashMap<String, String>) -> Result<f64, ApiError> {
    match optional::<f64>(q, "z_scale")? {
        Some(z) if finite(z, "z_scale")? > 0.0 => Ok(z),
        Some(z) => Err(ApiError::bad("z_scale", format!("z_scale {z}: > 0"))),
        None => Ok(1.0),
    }
}

/// A renderer's refusal as a 400 (the TF's own field named), its failures as 500.
pub(super) fn render_error(e: RenderError) -> ApiError {
    match e {
        RenderError::TransferFunctionSyntax { .. } | RenderError::TransferFunction { .. } => {
            ApiError::bad("tf", e.to_string())
        }
        RenderError::Request(why) => ApiError::bad("render", why),
        e => ApiError::store(e),
    }
}

pub(super) async fn render(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Response, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
    let opts = options(s, &q)?;
    let tf = match q.get("tf") {
        Some(text) => TransferFunction::parse(text, "tf").map_err(render_error)?,
        None => TransferFunction::default(),
    };
    let cpu_only = match q.get("device").map(String::as_str) {
        None | Some("auto") => false,
        Some("cpu") => true,
        Some(d) => {
            return Err(ApiError::bad(
                "device",
                format!("device '{d}': auto or cpu"),
            ))
        }
    };
    let occlusion = q
        .get("occlusion")
        .cloned()
        .unwrap_or_else(|| names::OCCLUSION.into());
    let frame = match q.get("frame").map(String::as_str) {
        None | Some("1") | Some("true") => true,
        Some("0") | Some("false") => false,
        Some(f) => return Err(ApiError::bad("frame", format!("frame '{f}': 0 or 1"))),
    };
    let z_scale = z_scale(&q)?;
    let root = s.root.clone();
    let _turn = app
        .renders
        .acquire()
        .await
        .map_err(|_| ApiError::store("the server is stopping"))?;
    let app2 = app.clone();
    let (png, stats) = app
        .jobs
        .run(move |_| {
            let uses = opts.mode != Mode::Iso && tf.uses_occlusion();
            let scene = Scene::open(
                &root,
                uses.then_some(occlusion.as_str()),
                z_scale,
                app2.render_cache,
            )
            .map_err(render_error)?;
            let tables = tf.bake();
            let gpu = match cpu_only {
                true => None,
                false => app2
                    .gpu
                    .get_or_init(|| {
                        GpuContext::open(AdapterChoice::Hardware)
                            .ok()
                            .map(GpuRenderer::new)
                    })
                    .as_ref(),
            };
            let (mut image, stats) = match gpu {
                // What this GPU cannot draw (its limits), the CPU draws.
                Some(g) => match g.render(&scene, &tables, &opts, None) {
                    Err(RenderError::Request(_)) => render_cpu(&scene, &tables, &opts),
                    r => r,
                },
                None => render_cpu(&scene, &tables, &opts),
            }
            .map_err(render_error)?;
            if frame {
                draw_outline(&mut image, &Frame::new(&scene, &opts), &scene.axes);
            }
            let mut png = Vec::new();
            crate::util::png::encode_rgb(&mut png, image.width, image.height, &image.rgb)
                .map_err(ApiError::store)?;
            Ok((png, stats))
        })
        .await?;
    let mut r = Response::new(Body::from(png));
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    let stats = serde_json::to_string(&stats).unwrap_or_default();
    if let Ok(v) = HeaderValue::from_str(&stats.replace(|c: char| !c.is_ascii(), "?")) {
        h.insert("x-seisocc-stats", v);
    }
    Ok(r)
}

/// `GET /api/transfer-function?tf=JSON`: the TF checked as `seisocc render --tf` checks it,
/// returned as parsed (the page loads files through it), or 400 with the renderer's message.
pub(super) async fn check_transfer_function(
    q: Queries,
) -> Result<axum::Json<serde_json::Value>, ApiError> {
    let q = queries(q)?;
    let text = q
        .get("tf")
        .ok_or_else(|| ApiError::bad("tf", "tf: missing (the TF JSON)"))?;
    let tf = TransferFunction::parse(text, "tf").map_err(render_error)?;
    Ok(axum::Json(
        serde_json::to_value(&tf).map_err(ApiError::store)?,
    ))
}
