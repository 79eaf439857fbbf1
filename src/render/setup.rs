//! A frame's setup, shared by the CPU and GPU renderers: the camera frame, the LOD cut (each
//! region at the coarsest level its pixel footprint admits, thesis-style per-brick LOD; one
//! level with `--level` or occlusion on demand), and per level drawn its sample step, its
//! step-corrected TF tables and the bricks the TF leaves any opacity in (by their conservative
//! min/max rectangles, one summed-area-table query each); the clip box.

use std::collections::BTreeMap;

use super::camera::Frame;
use super::error::RenderError;
use super::lod::{Cut, Footprint};
use super::options::RenderOptions;
use super::raycast::{IsoSide, Mode, Tracer, View};
use super::scene::{BrickRanges, Scene};
use super::tf::Tables;
use crate::store::names;

/// The one level for a frame drawn at one level (occlusion on demand): `opts.level`, or the
/// coarsest whose voxels (along their longest side) are no larger than a pixel's footprint at
/// the survey's centre × quality.
pub fn frame_level(scene: &Scene, opts: &RenderOptions) -> usize {
    let top = scene.amplitude.levels().len() - 1;
    let frame = Frame::new(scene, opts);
    opts.level.unwrap_or_else(|| {
        footprint(scene, &frame, opts).level(opts.camera.distance * frame.radius, [0, top])
    })
}

/// How large a pixel is where, for the LOD.
fn footprint(scene: &Scene, frame: &Frame, opts: &RenderOptions) -> Footprint {
    Footprint {
        eye: frame.eye,
        spacing: scene.spacing,
        pixel: 2.0 * frame.tan / opts.height as f64,
        quality: opts.quality,
    }
}

/// The levels a frame that classifies by occlusion volume `o` may draw: from its base level
/// up while its levels' shapes are the amplitude's.
pub fn occlusion_levels(scene: &Scene, o: &bricks::Volume) -> Result<[usize; 2], RenderError> {
    let levels = scene.amplitude.levels();
    let base = o
        .attributes()
        .get(names::BASE_LEVEL)
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0) as usize;
    let ol = o.levels();
    let hi = (base..ol.len().min(levels.len()))
        .take_while(|&k| ol[k].shape == levels[k].shape)
        .last()
        .ok_or_else(|| {
            RenderError::Request(format!(
                "the occlusion volume '{}' has no level matching the amplitude's (from its base level {base})",
                o.name()
            ))
        })?;
    Ok([base, hi])
}

/// What every renderer sets up for a frame: its camera frame, the occlusion volume it reads,
/// and the tracer (the LOD cut and, per level drawn, step, step-corrected tables and visible
/// bricks; the clip box).
pub(super) struct FrameSetup<'s> {
    pub frame: Frame,
    /// The occlusion volume the TF classifies by (None: intensity only, or recording).
    pub occlusion: Option<&'s bricks::Volume>,
    pub tracer: Tracer,
}

/// Sets a frame up; with `record`, for a pass that records the bricks a 2D TF's rays reach
/// whatever the occlusion (at one level: occlusion on demand computes one).
pub(super) fn setup_frame<'s>(
    scene: &'s Scene,
    tables: &Tables,
    opts: &RenderOptions,
    record: bool,
) -> Result<FrameSetup<'s>, RenderError> {
    let levels = scene.amplitude.levels();
    let top = levels.len() - 1;
    let sp = scene.spacing;
    let frame = Frame::new(scene, opts);
    // The levels the cut may use: those the occlusion volume holds too.
    let (occlusion, allowed) = match &scene.occlusion {
        // Iso mode reads the amplitude only.
        Some(o) if !record && opts.mode != Mode::Iso => (Some(o), occlusion_levels(scene, o)?),
        _ => (None, [0, top]),
    };
    let cut = match opts.level {
        Some(k) if k > top => {
            return Err(RenderError::Request(format!(
                "--level {k}: the store has levels 0..{top}"
            )))
        }
        Some(k) if k < allowed[0] || k > allowed[1] => {
            return Err(RenderError::Request(format!(
            "--level {k}: the occlusion volume holds levels {}..{} (compute it at a finer level)",
            allowed[0], allowed[1]
        )))
        }
        Some(k) => Cut::uniform(levels, k),
        // Occlusion on demand computes (and records for) one level.
        None if record || scene.occlusion_ranges.is_some() => Cut::uniform(
            levels,
            frame_level(scene, opts).clamp(allowed[0], allowed[1]),
        ),
        None => Cut::by_footprint(levels, &footprint(scene, &frame, opts), allowed),
    }
    .with_spacing(levels[0].brick, sp);
    let views = (cut.kmin..cut.kmin + cut.views())
        .map(|k| view(scene, tables, opts, occlusion.is_some(), record, k))
        .collect::<Result<Vec<_>, _>>()?;
    let vmin = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let n0f = levels[0].shape.map(|n| n as f64);
    let clip = match opts.clip {
        Some(c) => [0, 1, 2].map(|a| {
            [
                c[a][0] as f64 * sp[a],
                ((c[a][1] + 1) as f64).min(n0f[a]) * sp[a],
            ]
        }),
        None => [0, 1, 2].map(|a| [0.0, frame.extent[a]]),
    };
    let tracer = Tracer {
        views,
        cut,
        eps: 1e-3 * vmin,
        clip,
        planes: opts.planes.clone(),
        spacing: sp,
        intensity: scene.intensity_map(),
        mode: opts.mode,
        iso: opts.iso as f32,
        shading: opts.shading,
        skip: opts.skip,
        colormap: tables.colormap,
        light: frame.forward.map(|x| -x),
    };
    Ok(FrameSetup {
        frame,
        occlusion,
        tracer,
    })
}

/// Level `k` as the frame's rays read it: its step, the TF corrected for it, and which bricks
/// the TF leaves any opacity in (by their conservative rectangles).
fn view(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
    with_occlusion: bool,
    record: bool,
    k: usize,
) -> Result<View, RenderError> {
    let grid = scene.amplitude.levels()[k];
    let sp = scene.spacing;
    let vmin = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let scale = (1u64 << k) as f64;
    let step = vmin * scale / opts.samples_per_voxel;
    // Opacities are per level-0 voxel of travel: corrected for the step once, in the table.
    let corrected = tables.corrected((step / vmin) as f32);
    let amp_ranges = BrickRanges::read(&scene.store, scene.amplitude.name(), k, &grid)?;
    let occ_ranges = match (&scene.occlusion, &scene.occlusion_ranges) {
        _ if !with_occlusion => None,
        (Some(_), Some(own)) => Some(BrickRanges::from_own(grid.bricks(), own)),
        (Some(o), None) => Some(BrickRanges::read(&scene.store, o.name(), k, &grid)?),
        (None, _) => None,
    };
    // Recording for a 2D TF: any occlusion may lie in a brick.
    let occ_unknown = record && tables.rows > 1;
    // Iso mode: each brick against the iso value; visible, those that may hold the surface.
    let iso_side: Vec<IsoSide> = match opts.mode {
        Mode::Iso => amp_ranges
            .ranges
            .iter()
            .map(|&r| IsoSide::of(r, opts.iso as f32))
            .collect(),
        _ => Vec::new(),
    };
    let visible: Vec<bool> = (0..amp_ranges.ranges.len())
        .map(|i| {
            let a = amp_ranges.ranges[i];
            if a[0].is_nan() {
                return false;
            }
            let ia = [scene.intensity(a[0]), scene.intensity(a[1])];
            let io = match &occ_ranges {
                Some(o) if o.ranges[i][0].is_nan() => return false,
                Some(o) => [
                    o.ranges[i][0].clamp(0.0, 1.0),
                    o.ranges[i][1].clamp(0.0, 1.0),
                ],
                None if occ_unknown => [0.0, 1.0],
                None => [0.0, 0.0],
            };
            match opts.mode {
                Mode::Iso => iso_side[i] == IsoSide::Spans,
                _ => tables.any_opacity(ia, io),
            }
        })
        .collect();
    // MIP: each brick's largest intensity (conservative), to skip what cannot raise a ray's.
    let brick_max: Vec<f32> = amp_ranges
        .ranges
        .iter()
        .map(|r| {
            if r[1].is_nan() {
                f32::NEG_INFINITY
            } else {
                scene.intensity(r[1])
            }
        })
        .collect();
    Ok(View {
        level: k,
        grid,
        vs: sp.map(|s| s * scale),
        step,
        tables: corrected,
        visible,
        brick_max,
        iso_side,
    })
}

/// What the cut draws, for the stats: cells per volume read in all, those visible, and cells
/// per level.
pub(super) fn cut_counts(tracer: &Tracer, volumes: u64) -> (u64, u64, BTreeMap<usize, u64>) {
    let (mut total, mut visible) = (0u64, 0u64);
    for (view, b) in tracer.cut.cells() {
        let v = &tracer.views[view];
        let nb = v.grid.bricks();
        total += 1;
        visible += v.visible[(b[0] * nb[1] + b[1]) * nb[2] + b[2]] as u64;
    }
    let per_level = tracer
        .cut
        .cells
        .iter()
        .enumerate()
        .map(|(i, &n)| (tracer.cut.kmin + i, n))
        .filter(|&(_, n)| n > 0)
        .collect();
    (total * volumes, visible * volumes, per_level)
}
