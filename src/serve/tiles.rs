//! Tiles of slices and of vertical sections, cut from the bricks they cross.
//!
//! A slice at a level is an image whose columns and rows are the two other axes, as
//! `seisocc slice` draws it: inline slices run crosslines left to right and samples down,
//! crossline slices inlines and samples, time slices inlines and crosslines. Tile (tx, ty) of
//! size s holds its columns `tx·s ..` and rows `ty·s ..`, clipped to the image. A section
//! follows a polyline of (inline, crossline) points: one column per trace spacing of the level
//! along it (the nearest trace), samples down. Values travel as f32, or as u16 over the
//! volume's range ([`Quantised`]).

use bricks::{Boundary, BrickGrid, Volume};

use super::catalog::{Catalog, Snap, Survey};
use super::error::ApiError;
use super::jobs::Cancel;

/// A slice's axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    Inline = 0,
    Crossline = 1,
    Time = 2,
}

impl std::str::FromStr for Axis {
    type Err = ApiError;
    fn from_str(s: &str) -> Result<Axis, ApiError> {
        match s {
            "inline" => Ok(Axis::Inline),
            "crossline" => Ok(Axis::Crossline),
            "time" | "depth" | "sample" => Ok(Axis::Time),
            _ => Err(ApiError::bad(
                "axis",
                format!("axis '{s}': expected inline, crossline or time"),
            )),
        }
    }
}

impl Axis {
    /// The voxel axes of the image's columns and rows.
    pub fn image_axes(self) -> (usize, usize) {
        match self {
            Axis::Inline => (1, 2),
            Axis::Crossline => (0, 2),
            Axis::Time => (0, 1),
        }
    }
}

/// A tile's values, row by row.
#[derive(Clone, Debug)]
pub struct Tile {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

/// Where a slice lies.
#[derive(Clone, Copy, Debug)]
pub struct SlicePlace {
    pub axis: Axis,
    /// The level-0 voxel index along the axis (the position snapped to the nearest line).
    pub index0: usize,
    /// Its survey coordinate.
    pub position: f64,
    /// The index at the level.
    pub index: usize,
    /// The image's width and height at the level.
    pub image: [usize; 2],
}

/// Where the slice through survey coordinate `position` lies at `grid`'s level.
pub fn place_slice(
    survey: &Survey,
    grid: &BrickGrid,
    level: usize,
    axis: Axis,
    position: f64,
) -> Result<SlicePlace, ApiError> {
    let a = axis as usize;
    let index0 = survey.axes[a].snap(position, "position")?;
    let (c, r) = axis.image_axes();
    Ok(SlicePlace {
        axis,
        index0,
        position: survey.axes[a].value(index0),
        index: (index0 >> level).min(grid.shape[a] - 1),
        image: [grid.shape[c], grid.shape[r]],
    })
}

/// The tile's first column and row and its size, or 400 naming `tx` or `ty`.
pub fn tile_window(
    image: [usize; 2],
    tx: usize,
    ty: usize,
    size: usize,
) -> Result<([usize; 2], [usize; 2]), ApiError> {
    let mut lo = [0; 2];
    let mut n = [0; 2];
    for (a, (t, field)) in [(tx, "tx"), (ty, "ty")].into_iter().enumerate() {
        let tiles = image[a].div_ceil(size);
        if t >= tiles {
            return Err(ApiError::bad(
                field,
                format!(
                    "{field} {t}: the image has tiles 0..{} of {size} along it",
                    tiles - 1
                ),
            ));
        }
        lo[a] = t * size;
        n[a] = size.min(image[a] - lo[a]);
    }
    Ok((lo, n))
}

/// Tile (tx, ty) of the slice `place` of `volume` at `level`.
pub fn slice_tile(
    catalog: &Catalog,
    survey: &Survey,
    volume: &Volume,
    level: usize,
    place: &SlicePlace,
    (lo, n): ([usize; 2], [usize; 2]),
    cancel: &Cancel,
) -> Result<Tile, ApiError> {
    let grid = volume.levels()[level];
    let a = place.axis as usize;
    let (c, r) = place.axis.image_axes();
    let mut origin = [0isize; 3];
    let mut shape = [1usize; 3];
    origin[a] = place.index as isize;
    (origin[c], origin[r]) = (lo[0] as isize, lo[1] as isize);
    (shape[c], shape[r]) = (n[0], n[1]);
    let data = survey.with_source(catalog, volume, level, cancel, |source| {
        bricks::window(source, &grid, origin, shape, Boundary::Invalid)
    })?;
    let mut values = Vec::with_capacity(n[0] * n[1]);
    for y in 0..n[1] {
        for x in 0..n[0] {
            let mut p = [0usize; 3];
            (p[c], p[r]) = (x, y);
            values.push(data.data[p]);
        }
    }
    Ok(Tile {
        width: n[0],
        height: n[1],
        values,
    })
}

/// Most polyline points a section may follow.
pub const MAX_SECTION_POINTS: usize = 256;

/// The traces (level voxel (i, j)) a section along `points` (survey inline, crossline) visits
/// at `grid`'s level: one per trace spacing of the level along each segment, the nearest
/// trace, consecutive repeats dropped.
pub fn section_traces(
    survey: &Survey,
    grid: &BrickGrid,
    level: usize,
    points: &[[f64; 2]],
) -> Result<Vec<[usize; 2]>, ApiError> {
    if points.len() < 2 || points.len() > MAX_SECTION_POINTS {
        return Err(ApiError::bad(
            "path",
            format!(
                "path: {} points; a section needs 2 to {MAX_SECTION_POINTS}",
                points.len()
            ),
        ));
    }
    let scale = (1usize << level) as f64;
    // Level voxel coordinates (unsnapped): the polyline is resampled, not its vertices.
    let mut at = Vec::with_capacity(points.len());
    for p in points {
        let mut q = [0.0; 2];
        for a in 0..2 {
            let axis = &survey.axes[a];
            axis.snap(p[a], "path")?;
            // Level-k voxel i is centred on level-0 voxel 2^k·i + (2^k − 1)/2.
            q[a] = ((p[a] - axis.first) / axis.step - (scale - 1.0) / 2.0) / scale;
        }
        at.push(q);
    }
    let mut traces: Vec<[usize; 2]> = Vec::new();
    let limit = 1 << 16;
    for w in at.windows(2) {
        let (d0, d1) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let steps = d0.abs().max(d1.abs()).ceil().max(1.0) as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let ij = [
                (w[0][0] + d0 * t)
                    .round()
                    .clamp(0.0, (grid.shape[0] - 1) as f64) as usize,
                (w[0][1] + d1 * t)
                    .round()
                    .clamp(0.0, (grid.shape[1] - 1) as f64) as usize,
            ];
            if traces.last() != Some(&ij) {
                traces.push(ij);
            }
            if traces.len() > limit {
                return Err(ApiError::bad(
                    "path",
                    format!("path: longer than {limit} traces"),
                ));
            }
        }
    }
    Ok(traces)
}

/// Tile (tx, ty) of the section through `traces`: columns are traces, rows samples.
pub fn section_tile(
    catalog: &Catalog,
    survey: &Survey,
    volume: &Volume,
    level: usize,
    traces: &[[usize; 2]],
    (lo, n): ([usize; 2], [usize; 2]),
    cancel: &Cancel,
) -> Result<Tile, ApiError> {
    let grid = volume.levels()[level];
    let mut values = vec![f32::NAN; n[0] * n[1]];
    survey.with_source(catalog, volume, level, cancel, |source| {
        for x in 0..n[0] {
            let [i, j] = traces[lo[0] + x];
            let origin = [i as isize, j as isize, lo[1] as isize];
            let trace = bricks::window(source, &grid, origin, [1, 1, n[1]], Boundary::Invalid)?;
            for (y, v) in trace.data.iter().enumerate() {
                values[y * n[0] + x] = *v;
            }
        }
        Ok::<(), bricks::BrickError>(())
    })?;
    Ok(Tile {
        width: n[0],
        height: n[1],
        values,
    })
}

/// The u16 wire form: 0 is invalid, q in 1..=65535 is `lo + (q − 1) · step`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantised {
    pub lo: f64,
    pub step: f64,
}

impl Quantised {
    /// Over [lo, hi] (a point range gets step 1).
    pub fn over(lo: f64, hi: f64) -> Quantised {
        let step = if hi > lo { (hi - lo) / 65534.0 } else { 1.0 };
        Quantised { lo, step }
    }

    pub fn encode(&self, v: f32) -> u16 {
        if !v.is_finite() {
            return 0;
        }
        (((v as f64 - self.lo) / self.step)
            .round()
            .clamp(0.0, 65534.0) as u16)
            + 1
    }

    pub fn decode(&self, q: u16) -> f32 {
        if q == 0 {
            f32::NAN
        } else {
            (self.lo + (q - 1) as f64 * self.step) as f32
        }
    }
}

/// A tile's bytes: f32 or u16 little endian.
pub fn tile_bytes(tile: &Tile, quantised: Option<Quantised>) -> Vec<u8> {
    match quantised {
        None => tile.values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        Some(q) => tile
            .values
            .iter()
            .flat_map(|&v| q.encode(v).to_le_bytes())
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantised_round_trips_within_half_a_step() {
        let q = Quantised::over(-3.0, 5.0);
        for v in [-3.0f32, -1.234, 0.0, 4.999, 5.0] {
            let back = q.decode(q.encode(v));
            assert!(
                (back - v).abs() as f64 <= q.step / 2.0 + 1e-6,
                "{v} → {back}"
            );
        }
        assert_eq!(q.encode(f32::NAN), 0);
        assert!(q.decode(0).is_nan());
        assert_eq!(q.encode(100.0), 65535, "clamped to the range");
        assert_eq!(q.encode(-100.0), 1);
    }

    #[test]
    fn tile_windows_clip_and_refuse_outside() {
        assert_eq!(
            tile_window([300, 100], 1, 0, 256).unwrap(),
            ([256, 0], [44, 100])
        );
        let e = tile_window([300, 100], 2, 0, 256).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("tx"));
        let e = tile_window([300, 100], 0, 1, 256).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("ty"));
    }
}
