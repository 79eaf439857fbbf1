//! `seisocc slice`: one inline, crossline or time slice of a stored volume through a colour
//! map, reading only the bricks the slice crosses — the tile a user streams to inspect a survey
//! (the thesis's Figs. 8.2–8.4 set amplitude slices beside occlusion slices).
//!
//! Pixel rule (what the tests check): a value v becomes colormap(t) with t = the scene's
//! intensity of v for amplitudes (its recorded 0.1 / 99.9 percentile range), t = clamp(v, 0, 1)
//! for an occlusion volume, and the volume's own percentile range for any other; invalid
//! voxels are the background grey. Inline slices run crosslines left to right and samples top
//! to bottom; crossline slices inlines and samples; time slices inlines left to right and
//! crosslines top to bottom.

use std::path::Path;

use serde_json::Value;

use super::error::RenderError;
use super::scene::{byte, write_png};
use crate::store::names;
use crate::util::colormap::Colormap;
use bricks::Store;

/// Which slice.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SliceAt {
    /// An inline number.
    Inline(f64),
    /// A crossline number.
    Crossline(f64),
    /// A time (or depth) in the samples' unit, ms.
    Time(f64),
}

/// What `seisocc slice` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SliceSummary {
    pub array: String,
    pub level: usize,
    pub at: SliceAt,
    /// The slice's voxel index along its axis, at the level.
    pub index: usize,
    pub width: usize,
    pub height: usize,
    pub bricks_read: usize,
    pub invalid_pixels: usize,
    /// The values mapped to 0..1.
    pub range: [f64; 2],
}

/// The colour of a slice's voxel: what the PNG holds.
pub fn slice_colour(v: f32, range: (f64, f64), map: Colormap) -> [u8; 3] {
    const BACKGROUND: [u8; 3] = [128, 128, 128];
    if !v.is_finite() {
        return BACKGROUND;
    }
    let (lo, hi) = range;
    let t = if hi > lo {
        ((v as f64 - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    map.rgb(t).map(|c| byte(c as f32))
}

/// The value range mapped to 0..1 for `array`.
pub fn slice_range(store: &Store, array: &str) -> Result<(f64, f64), RenderError> {
    let volume = store.volume(array)?;
    if volume.attributes().get(names::OCCLUSION).is_some() {
        return Ok((0.0, 1.0));
    }
    crate::store::ranges::stored_range(store, array)?
        .map(|(lo, hi, _)| (lo, hi))
        .ok_or_else(|| {
            RenderError::Request(format!(
                "'{array}' has no stored percentiles to map to colours"
            ))
        })
}

/// The level-0 voxel index of a survey coordinate, and its axis (0 inline, 1 crossline, 2
/// samples); one outside the survey is refused naming its flag.
pub fn index_of(
    geometry: &Value,
    at: SliceAt,
    shape0: [usize; 3],
) -> Result<(usize, usize), RenderError> {
    let (axis, key, value) = match at {
        SliceAt::Inline(v) => (0, "inlines", v),
        SliceAt::Crossline(v) => (1, "crosslines", v),
        SliceAt::Time(v) => (2, "samples", v),
    };
    let g = &geometry[key];
    let (first, step, flag) = if axis == 2 {
        (
            g["start"].as_f64().unwrap_or(0.0),
            g["interval_us"].as_f64().map_or(1.0, |us| us / 1000.0),
            "--time",
        )
    } else {
        (
            g["first"].as_f64().unwrap_or(0.0),
            g["step"].as_f64().unwrap_or(1.0),
            if axis == 0 { "--inline" } else { "--crossline" },
        )
    };
    let x = (value - first) / step;
    let i = x.round();
    let last = first + step * (shape0[axis] as f64 - 1.0);
    if !(0.0..shape0[axis] as f64).contains(&i) || (axis < 2 && (x - i).abs() > 1e-6) {
        return Err(RenderError::Request(format!(
            "{flag} {value}: outside the survey's {key} {first}..{last} (step {step})"
        )));
    }
    Ok((axis, i as usize))
}

/// Writes the slice as a PNG.
pub fn slice_png(
    store_path: &Path,
    array: &str,
    at: SliceAt,
    level: usize,
    map: Colormap,
    out: &Path,
) -> Result<SliceSummary, RenderError> {
    let store = crate::store::open::open_complete(store_path)?;
    let volume = store.volume(array)?;
    let levels = volume.levels();
    if level >= levels.len() {
        return Err(RenderError::Request(format!(
            "--level {level}: '{array}' has levels 0..{}",
            levels.len() - 1
        )));
    }
    let geometry = store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null);
    let (axis, index0) = index_of(&geometry, at, levels[0].shape)?;
    let grid = levels[level];
    let index = (index0 >> level).min(grid.shape[axis] - 1);
    let mut start = [0; 3];
    let mut shape = grid.shape;
    start[axis] = index;
    shape[axis] = 1;
    // Read through a cache that counts: the bricks decoded are the ones the slice crosses.
    let cache = bricks::BrickCache::new(usize::MAX);
    let source = volume.level(level);
    let counted = bricks::CachedSource {
        source: &source,
        cache: &cache,
        array: volume.name().into(),
        level,
    };
    let origin = start.map(|s| s as isize);
    let values = bricks::window(&counted, &grid, origin, shape, bricks::Boundary::Invalid)?.data;
    let range = slice_range(&store, array)?;
    // (columns, rows) of the image: the two other axes, samples downwards.
    let (cols, rows) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let (width, height) = (grid.shape[cols], grid.shape[rows]);
    let mut rgb = Vec::with_capacity(3 * width * height);
    let mut invalid = 0;
    for y in 0..height {
        for x in 0..width {
            let mut p = [0usize; 3];
            p[cols] = x;
            p[rows] = y;
            let v = values[p];
            invalid += !v.is_finite() as usize;
            rgb.extend(slice_colour(v, range, map));
        }
    }
    write_png(out, width, height, &rgb)?;
    let bricks_read = cache.stats().misses as usize;
    Ok(SliceSummary {
        array: array.into(),
        level,
        at,
        index,
        width,
        height,
        bricks_read,
        invalid_pixels: invalid,
        range: [range.0, range.1],
    })
}
