//! An occlusion job on a store: what to compute ([`Job`]: input, output, level, region, range,
//! mapping, mask, boundary, kernel, memory, device), how it can fail ([`OcclusionError`]),
//! what it reports ([`Summary`]), and the parameters it resolves at its level and records in
//! the output's attributes — shared by the store driver and occlusion on demand.

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use bricks::{BrickCodec, BrickError, Store};

use super::gpu::GpuTimings;
use super::mapping::{Mapping, MappingError, Normalisation};
use super::mask::{Mask, MaskShape};
use super::params::{Algorithm, BoundaryMode, Params, ParamsError};
use crate::gpu::{GpuError, VramBudget};
use crate::store::ranges::stored_range;
use crate::store::region::{RegionError, RegionSpec, VoxelRegion};

/// What to compute.
#[derive(Clone, Debug)]
pub struct Job {
    /// The input volume (amplitude or an attribute).
    pub input: String,
    /// The output volume.
    pub name: String,
    pub level: usize,
    pub region: Option<RegionSpec>,
    /// The amplitude range mapped to [0, 1] (default: the 0.1 and 99.9 percentiles).
    pub range: Option<(f64, f64)>,
    pub mapping: Mapping,
    /// The mask at level 0 (radii and σ in level-0 voxels).
    pub mask: Mask,
    pub boundary: BoundaryMode,
    pub algorithm: Algorithm,
    pub memory: u64,
    /// The output bricks' byte shuffle and zstd level.
    pub codec: BrickCodec,
    /// Replace an existing output volume.
    pub overwrite: bool,
    /// Take over the output's lock when a killed writer left it (`bricks::lock`).
    pub break_lock: bool,
    /// Continue the output a killed job with the same parameters left (its finished columns
    /// are kept); a killed writer's lock is taken over.
    pub resume: bool,
    /// Where the box sums run.
    pub device: Device,
    /// Bytes the GPU may hold at once (default: [`VramBudget::DEFAULT`], at most three
    /// storage bindings' worth).
    pub vram: Option<VramBudget>,
}

/// Where to compute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Device {
    Cpu,
    /// A GPU, a software adapter (lavapipe) included: asked for by name.
    Gpu,
    /// A hardware GPU when there is one and it computes the request, else the CPU.
    Auto,
}

#[derive(Debug, thiserror::Error)]
pub enum OcclusionError {
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Region(#[from] RegionError),
    #[error(transparent)]
    Mapping(#[from] MappingError),
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("cancelled")]
    Cancelled,
}

impl OcclusionError {
    /// Whether the user's input is at fault (exit code 2).
    pub fn is_bad_input(&self) -> bool {
        match self {
            OcclusionError::Store(BrickError::Io(_)) => false,
            OcclusionError::Gpu(g) => g.is_bad_input(),
            _ => true,
        }
    }
}

/// What was done, for the report and `--json`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub store: String,
    pub name: String,
    pub input: String,
    pub level: usize,
    pub shape: [usize; 3],
    pub radii: [usize; 3],
    pub mask: Mask,
    pub mapping: String,
    pub boundary: BoundaryMode,
    pub algorithm: &'static str,
    pub range: [f64; 2],
    pub region: Option<VoxelRegion>,
    pub tile_columns: usize,
    pub slab_samples: usize,
    pub columns: usize,
    /// Columns a killed job had finished, kept (`--resume`).
    pub resumed_at_column: Option<usize>,
    /// Voxels computed by this run.
    pub voxels: u64,
    /// Output voxels left invalid (their own sample is invalid: missing traces, NaN/Inf).
    pub invalid_voxels: u64,
    /// Input voxels read per output voxel (the halo's cost).
    pub read_per_output: f64,
    pub bricks_decoded: u64,
    pub seconds: f64,
    /// Where the sums ran: the CPU, or the GPU adapter's name, backend and type.
    pub device: String,
    /// On a GPU: seconds in each stage, summed over the dispatches (tiles in flight overlap,
    /// so the sum may exceed the wall time), and the dispatch count.
    pub gpu_stages: Option<GpuTimings>,
    /// The owner of the stale lock this job took over (`--break-lock`).
    pub took_over_lock: Option<String>,
}

/// The mask at LOD level k: radii and a Gaussian's σ scaled by 2^-k (a distance weight's σ
/// lives in the mapping: [`Mapping::at_level`]).
pub fn mask_at_level(mask: &Mask, k: usize) -> Mask {
    let f = (1u64 << k) as f64;
    let mut m = *mask;
    m.radii = mask.radii.map(|r| (r as f64 / f).round() as usize);
    if let MaskShape::Gauss { sigma } = mask.shape {
        m.shape = MaskShape::Gauss { sigma: sigma / f };
    }
    m
}

pub(crate) fn refused(path: &Path, problem: impl Into<String>) -> OcclusionError {
    OcclusionError::Refused {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// The kernel parameters of `job` at its level: the range (given, or the input's stored
/// percentiles), the mapping resolved about the median and scaled to the level, the mask at
/// the level. Also the mask and the range. What `run` computes with, and occlusion on demand.
pub fn resolve(store: &Store, job: &Job) -> Result<(Params, Mask, (f64, f64)), OcclusionError> {
    let k = job.level;
    let (lo, hi, median) = match job.range {
        Some((lo, hi)) => (lo, hi, None),
        None => stored_range(store, &job.input)?.ok_or_else(|| {
            refused(
                store.path(),
                format!(
                    "'{}' has no histogram to take the range from: give --range LO:HI",
                    job.input
                ),
            )
        })?,
    };
    let norm = Normalisation { lo, hi };
    let median = median.map(|m| norm.apply(m));
    let mask = mask_at_level(&job.mask, k);
    let params = Params {
        norm,
        mapping: job.mapping.clone().resolved(median).at_level(k),
        mask,
        boundary: job.boundary,
        algorithm: job.algorithm,
    };
    Ok((params, mask, (lo, hi)))
}

/// What `run` records in the output's `occlusion` attribute (and occlusion on demand too).
pub fn record(
    job: &Job,
    params: &Params,
    mask: &Mask,
    range: (f64, f64),
) -> Result<Value, OcclusionError> {
    Ok(json!({
        "input": job.input,
        "range": [range.0, range.1],
        "mapping": params.mapping.describe(),
        "mask": mask,
        "mask_level0": job.mask,
        "boundary": job.boundary,
        "algorithm": params.resolved_algorithm()?.name(),
        "range_levels": match params.resolved_algorithm()? {
            Algorithm::Levels(b) | Algorithm::Histogram(b) => json!(b),
            _ => Value::Null,
        },
        "level": job.level,
        "region": Value::Null,
        "fixed_point": "integer sums of round(M·2^k) for box, sphere and ellipsoid (exact); bilateral levels: integer sums of round(w_r·M·2^k) and round(w_r·2^k) per level; bilateral histogram: wrapping i32 sums of round(L_b·2^k) (and round(L_b·M·2^k)) per intensity node",
    }))
}
