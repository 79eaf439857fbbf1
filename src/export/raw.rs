//! `--format raw`: one array as little-endian f32 in C order (inline, crossline, sample; the
//! sample fastest), NaN where invalid, with a JSON sidecar `OUT.raw.json` saying how to read
//! it: dims, order, dtype, spacing, where index (0, 0, 0) lies, and the survey geometry of the
//! exported grid (which `seisocc import-raw` reads back).
//!
//! Written column of bricks by column, each column's traces at their place in the file, so
//! memory holds a few columns whatever the survey's size.

use rayon::prelude::*;
use serde_json::{json, Value};

use super::error::ExportError;
use super::layer::Layer;
use super::placement::Placement;
use super::staged::Staged;
use crate::store::region::VoxelRegion;
use crate::util::json::number;

/// What a RAW export wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RawReport {
    pub dims: [usize; 3],
    pub invalid_voxels: u64,
    pub sidecar: Value,
}

/// The geometry of the exported grid, in the store's `geometry` keys: line numbers and sample
/// times of its voxels' centres (fractional at coarse levels), its affine.
pub fn grid_geometry(geometry: &Value, level: usize, region: VoxelRegion) -> Value {
    let f = (1u64 << level) as f64;
    let c = (f - 1.0) / 2.0;
    let dims = region.shape();
    let axis = |name: &str, a: usize| {
        let first = geometry[name]["first"].as_f64().unwrap_or(0.0);
        let step = geometry[name]["step"].as_f64().unwrap_or(1.0);
        let first = first + (region.lo[a] as f64 * f + c) * step;
        json!({"first": number(first), "step": number(step * f), "count": dims[a], "last": number(first + (dims[a] as f64 - 1.0) * step * f)})
    };
    let s = &geometry["samples"];
    let dt = s["interval_us"].as_f64().unwrap_or(1000.0);
    let t0 = s["start"].as_f64().unwrap_or(0.0) + (region.lo[2] as f64 * f + c) * dt / 1000.0;
    json!({
        "inlines": axis("inlines", 0),
        "crosslines": axis("crosslines", 1),
        "samples": {"count": dims[2], "interval_us": dt * f, "start": t0},
        "affine": geometry["affine"],
    })
}

/// Writes `layer` at `level` over `region` into `out`; returns the report and the sidecar.
pub fn write(
    layer: &Layer,
    level: usize,
    region: VoxelRegion,
    placement: &Placement,
    geometry: &Value,
    out: &mut Staged,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RawReport, ExportError> {
    let dims = region.shape();
    let b = layer.volume().levels()[level].brick;
    let mut columns = Vec::new();
    for i in (region.lo[0] / b..region.hi[0].div_ceil(b)).map(|c| c * b) {
        for j in (region.lo[1] / b..region.hi[1].div_ceil(b)).map(|c| c * b) {
            let lo = [i.max(region.lo[0]), j.max(region.lo[1])];
            let hi = [(i + b).min(region.hi[0]), (j + b).min(region.hi[1])];
            columns.push((lo, hi));
        }
    }
    let batch = rayon::current_num_threads().max(1);
    let mut invalid = 0u64;
    for chunk in columns.chunks(batch) {
        let read = chunk
            .par_iter()
            .map(|&(lo, hi)| {
                let data = layer.read(
                    level,
                    [lo[0], lo[1], region.lo[2]],
                    [hi[0] - lo[0], hi[1] - lo[1], dims[2]],
                )?;
                let bad = data.iter().filter(|v| !v.is_finite()).count() as u64;
                let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
                Ok((lo, hi, bytes, bad))
            })
            .collect::<Result<Vec<_>, ExportError>>()?;
        for (lo, hi, bytes, bad) in read {
            invalid += bad;
            let run = (hi[1] - lo[1]) * dims[2] * 4;
            for (n, i) in (lo[0]..hi[0]).enumerate() {
                let at =
                    (((i - region.lo[0]) * dims[1] + lo[1] - region.lo[1]) * dims[2] * 4) as u64;
                out.write_at(at, &bytes[n * run..(n + 1) * run])?;
            }
            progress(((hi[0] - lo[0]) * (hi[1] - lo[1]) * dims[2]) as u64);
        }
    }
    let spacing = placement
        .axes
        .map(|a| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt());
    let sidecar = json!({
        "dims": dims,
        "dtype": "float32",
        "endian": "little",
        "order": "C: inline (slowest), crossline, sample (fastest)",
        "invalid": "NaN",
        "array": layer.description,
        "level": level,
        "region": region,
        "spacing": spacing,
        "origin": placement.origin,
        "axes": placement.axes,
        "world": placement.world,
        "geometry": grid_geometry(geometry, level, region),
    });
    Ok(RawReport {
        dims,
        invalid_voxels: invalid,
        sidecar,
    })
}
