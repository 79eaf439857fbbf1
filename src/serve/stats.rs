//! What the statistics endpoints compute: the amplitude histogram of a survey or a region (brick
//! by brick, binned by the spectrum's own rule), percentiles from a volume's stored histogram,
//! the occlusion spectrum (the same [`crate::spectrum::Plan`] as `seisocc spectrum`), and the
//! values of every volume at a voxel with its (intensity, occlusion) bin.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde_json::{json, Value};

use super::catalog::{Catalog, Snap, Survey};
use super::error::ApiError;
use super::jobs::Cancel;
use crate::spectrum::{bin_of, intensity, Plan, SpectrumError, SpectrumOptions};
use crate::store::names;
use crate::store::region::{RegionSpec, VoxelRegion};
use crate::util::stats::StatsAccumulator;

/// Most bins a histogram or spectrum request may ask for.
pub const MAX_BINS: usize = 1024;

/// A region in survey units as level-0 voxels (400 naming `region`).
pub fn region(survey: &Survey, volume: &str, text: &str) -> Result<VoxelRegion, ApiError> {
    let spec: RegionSpec = text
        .parse()
        .map_err(|e: crate::store::region::RegionError| ApiError::bad("region", e.to_string()))?;
    crate::spectrum::resolve_region(&survey.store, volume, &spec)
        .map_err(|e| ApiError::bad("region", e.to_string()))
}

/// The histogram of `name` at `level` over `range` in `bins` bins (values outside clamp to the
/// edge bins, as the spectrum's intensity does), of `region` or the whole level.
pub fn histogram(
    survey: &Survey,
    name: &str,
    level: usize,
    bins: usize,
    range: (f64, f64),
    region: Option<VoxelRegion>,
    cancel: &Cancel,
) -> Result<Value, ApiError> {
    let volume = survey.volume(name)?;
    let grid = survey.level(volume, level)?;
    let at_level = region
        .map(|r| r.at_level(level))
        .unwrap_or(VoxelRegion::all(grid.shape));
    let list: Vec<_> = grid
        .all_bricks()
        .filter(|&b| {
            let e = grid.extent(b);
            at_level.overlaps(e.map(|x| x.0), e.map(|x| x.1))
        })
        .collect();
    let (counts, invalid, read) = list
        .par_iter()
        .try_fold(
            || (vec![0u64; bins], 0u64, 0u64),
            |(mut counts, mut invalid, mut read), &b| {
                cancel.check()?;
                let origin = grid.origin(b);
                let e = grid.extent(b);
                let Some(brick) = volume.read_brick(level, b)? else {
                    let n: u64 = (0..3)
                        .map(|a| {
                            let lo = at_level.lo[a].max(e[a].0);
                            at_level.hi[a].min(e[a].1).saturating_sub(lo) as u64
                        })
                        .product();
                    return Ok((counts, invalid + n, read));
                };
                read += 1;
                for ((i, j, k), &v) in brick.indexed_iter() {
                    if !at_level.contains([origin[0] + i, origin[1] + j, origin[2] + k]) {
                        continue;
                    }
                    if v.is_finite() {
                        counts[bin_of(intensity(v, range), bins)] += 1;
                    } else {
                        invalid += 1;
                    }
                }
                Ok::<_, bricks::BrickError>((counts, invalid, read))
            },
        )
        .try_reduce(
            || (vec![0u64; bins], 0, 0),
            |(mut a, ia, ra), (b, ib, rb)| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                Ok((a, ia + ib, ra + rb))
            },
        )?;
    let voxels: u64 = counts.iter().sum();
    Ok(json!({
        "array": name,
        "level": level,
        "bins": bins,
        "range": [range.0, range.1],
        "region": region,
        "counts": counts,
        "voxels": voxels,
        "invalid": invalid,
        "bricks_read": read,
    }))
}

/// The recorded (min, max) of a volume: its statistics, [0, 1] for an occlusion volume.
pub fn value_range(survey: &Survey, name: &str) -> Option<(f64, f64)> {
    let volume = survey.volumes.get(name)?;
    if volume.attributes().get(names::OCCLUSION).is_some() {
        return Some((0.0, 1.0));
    }
    let s = &survey.statistics[name];
    Some((s["min"].as_f64()?, s["max"].as_f64()?))
}

/// Percentiles `ps` (0–100) of `name`'s finite samples, from its stored histogram (each within
/// 0.1 % of the exact order statistic).
pub fn percentiles(survey: &Survey, name: &str, ps: &[f64]) -> Result<Value, ApiError> {
    survey.volume(name)?;
    let no = || {
        ApiError::missing(
            "array",
            format!("'{name}' has no stored histogram to read percentiles from"),
        )
    };
    let path = names::histogram(name);
    if !survey.store.exists(&path) {
        return Err(no());
    }
    let (_, counts, attrs) = survey.store.read_plain::<u64>(&path)?;
    let stats = &attrs.get("statistics").cloned().unwrap_or(Value::Null);
    let (min, max) = (stats["min"].as_f64(), stats["max"].as_f64());
    let acc = match (min, max) {
        (Some(lo), Some(hi)) => StatsAccumulator::from_histogram(&counts, lo as f32, hi as f32),
        _ => None,
    }
    .ok_or_else(no)?;
    let values: Vec<Value> = ps
        .iter()
        .map(|&p| json!({"percent": p, "value": acc.percentile(p)}))
        .collect();
    Ok(json!({"array": name, "percentiles": values}))
}

/// The occlusion spectrum, as `seisocc spectrum` counts it, with its counts (index
/// `occlusion_bin · bins + intensity_bin`).
pub fn spectrum(survey: &Survey, options: &SpectrumOptions) -> Result<Value, ApiError> {
    let plan = Plan::new(&survey.store, options).map_err(spectrum_error)?;
    let s = plan.run(&|_| {}).map_err(spectrum_error)?;
    let mut v = serde_json::to_value(&s).map_err(ApiError::store)?;
    v["counts"] = json!(s.counts);
    v["store"] = json!(survey.id);
    Ok(v)
}

fn spectrum_error(e: SpectrumError) -> ApiError {
    let field = match &e {
        SpectrumError::NoVolume { .. } | SpectrumError::Attributes { .. } => "name",
        SpectrumError::Unfinished { .. } | SpectrumError::GridMismatch { .. } => "name",
        SpectrumError::Level { .. } => "level",
        SpectrumError::Bins(_) => "bins",
        SpectrumError::RegionOutside { .. } | SpectrumError::Region { .. } => "region",
        SpectrumError::Write { .. } | SpectrumError::Store(_) => return ApiError::store(e),
    };
    let e = ApiError::bad(field, e.to_string());
    if field == "name" {
        ApiError {
            status: axum::http::StatusCode::NOT_FOUND,
            ..e
        }
    } else {
        e
    }
}

/// Every volume's value at the voxel nearest survey point `at` (inline, crossline, time), and
/// its (intensity, occlusion) bin among `bins` by the occlusion's normalisation.
pub fn voxel(
    catalog: &Catalog,
    survey: &Survey,
    at: [f64; 3],
    bins: usize,
    cancel: &Cancel,
) -> Result<Value, ApiError> {
    let fields = ["inline", "crossline", "time"];
    let mut index = [0usize; 3];
    for a in 0..3 {
        index[a] = survey.axes[a].snap(at[a], fields[a])?;
    }
    let mut values = BTreeMap::new();
    for (name, volume) in &survey.volumes {
        // A derived volume computed at a coarser level holds its values there.
        let level = volume
            .attributes()
            .get(names::BASE_LEVEL)
            .and_then(Value::as_u64)
            .unwrap_or(0) as usize;
        let level = level.min(volume.levels().len() - 1);
        let grid = volume.levels()[level];
        let p = index.map(|i| (i >> level) as isize);
        let p = [0, 1, 2].map(|a| p[a].min(grid.shape[a] as isize - 1));
        let v = survey.with_source(catalog, volume, level, cancel, |source| {
            bricks::window(source, &grid, p, [1, 1, 1], bricks::Boundary::Invalid)
        })?;
        let v = v.data[[0, 0, 0]];
        values.insert(
            name.clone(),
            if v.is_finite() { json!(v) } else { Value::Null },
        );
    }
    let occlusion = survey.volumes.get(names::OCCLUSION);
    let bin = occlusion.and_then(|o| {
        let p = o.attributes().get(names::OCCLUSION)?;
        let input = p
            .get("input")
            .and_then(Value::as_str)
            .unwrap_or(names::AMPLITUDE);
        let r = p.get("range")?.as_array()?;
        let range = (r.first()?.as_f64()?, r.get(1)?.as_f64()?);
        let a = values.get(input)?.as_f64()?;
        let o = values.get(names::OCCLUSION)?.as_f64()?;
        let s = intensity(a as f32, range);
        Some(json!({
            "bins": bins,
            "intensity": s,
            "intensity_bin": bin_of(s, bins),
            "occlusion": o,
            "occlusion_bin": bin_of(o, bins),
        }))
    });
    Ok(json!({
        "inline": survey.axes[0].value(index[0]),
        "crossline": survey.axes[1].value(index[1]),
        "time": survey.axes[2].value(index[2]),
        "index": index,
        "values": values,
        "bin": bin,
    }))
}
