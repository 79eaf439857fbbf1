//! `GET /api/stores/{id}/scene`: what the page's own raycaster needs to draw a store as
//! `seisocc render` does — the level-0 voxel size in world units, the intensity map (the same
//! f32 `lo` and `1 / (hi − lo)` the renderers use), the brick size, each level's shape, and the
//! occlusion volume with the levels a frame that classifies by it may draw. The page reads the
//! bricks themselves (`/brick/…`) and their statistics (`/brick_stats/…`) through the raw
//! routes.

use axum::extract::State;
use axum::Json;
use serde_json::{json, Value};

use super::render::{render_error, z_scale};
use super::request::{params, queries, survey, Params, Queries, Shared};
use crate::render::{occlusion_levels, RenderOptions, Scene};
use crate::serve::error::ApiError;
use crate::store::names;

pub(super) async fn scene(
    State(app): Shared,
    p: Params,
    q: Queries,
) -> Result<Json<Value>, ApiError> {
    let (m, q) = (params(p)?, queries(q)?);
    let s = &survey(&app, &m)?;
    let z = z_scale(&q)?;
    let name = q
        .get("occlusion")
        .cloned()
        .unwrap_or_else(|| names::OCCLUSION.into());
    // A store without that volume is drawn by intensity alone; one whose volume is unusable
    // says why (as `seisocc render` would).
    let exists = s.volumes.contains_key(&name);
    let root = s.root.clone();
    let value = app
        .jobs
        .run(move |_| {
            let opened = Scene::open(&root, exists.then_some(name.as_str()), z, 1 << 20);
            let (scene, why) = match opened {
                Ok(sc) => (sc, None),
                Err(e) => (
                    Scene::open(&root, None, z, 1 << 20).map_err(render_error)?,
                    Some(e.to_string()),
                ),
            };
            let occlusion = match &scene.occlusion {
                Some(o) => {
                    let levels = occlusion_levels(&scene, o).map_err(render_error)?;
                    json!({ "name": name, "levels": levels })
                }
                None => Value::Null,
            };
            let levels: Vec<Value> = scene
                .amplitude
                .levels()
                .iter()
                .map(|g| json!({ "shape": g.shape, "bricks": g.bricks() }))
                .collect();
            // Bricks with their apron (`/brick/…?apron=1`) where every level of the volumes
            // a frame reads has stored faces.
            let all_faces = |v: &bricks::Volume| (0..v.levels().len()).all(|k| v.has_faces(k));
            let apron =
                all_faces(&scene.amplitude) && scene.occlusion.as_ref().is_none_or(all_faces);
            let (lo, inv) = scene.intensity_map();
            let d = RenderOptions::default();
            Ok(json!({
                "brick": scene.amplitude.levels()[0].brick,
                "apron": apron,
                "spacing": scene.spacing,
                "intensity": [lo, inv],
                "levels": levels,
                "occlusion": occlusion,
                "occlusion_unusable": why,
                "background": d.background,
                "samples_per_voxel": d.samples_per_voxel,
            }))
        })
        .await?;
    Ok(Json(value))
}
