//! An export job: checking the request ([`ExportPlan::new`]) and running it in its format.

use std::path::PathBuf;

use serde_json::Value;

use bricks::durable::Durability;
use bricks::Store;

use super::error::{refused, ExportError};
use super::layer::{geometry, level_region, open_layers, Layer};
use super::placement::Placement;
use super::{raw, segy, staged, vdb};
use crate::store::names;
use crate::store::region::{RegionSpec, VoxelRegion};

/// The export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Vdb,
    Segy,
    Raw,
}

/// What to export and how.
#[derive(Clone, Debug)]
pub struct ExportJob {
    pub store: PathBuf,
    pub output: PathBuf,
    pub format: Format,
    /// Arrays to export; `None`: amplitude, and for VDB also occlusion where the store has it.
    pub arrays: Option<Vec<String>>,
    pub level: usize,
    pub region: Option<RegionSpec>,
    pub compression: vdb::Compression,
    pub half: bool,
    pub ibm: bool,
    pub overwrite: bool,
}

/// What an export did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExportSummary {
    pub output: String,
    pub format: Format,
    pub level: usize,
    pub region: VoxelRegion,
    pub arrays: Vec<String>,
    pub bytes: u64,
    pub seconds: f64,
    /// Voxels exported × 4 bytes per second, over every array.
    pub mb_per_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grids: Option<Vec<vdb::GridReport>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segy: Option<segy::SegyReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw: Option<raw::RawReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sidecar: Option<String>,
}

/// An export, checked and ready to run.
pub struct ExportPlan {
    job: ExportJob,
    store: Store,
    layers: Vec<Layer>,
    region: VoxelRegion,
    geometry: Value,
}

impl ExportPlan {
    /// Checks the job: the arrays, level, region and output.
    pub fn new(job: ExportJob) -> Result<ExportPlan, ExportError> {
        let store = crate::store::open::open_complete(&job.store)?;
        let arrays = match &job.arrays {
            Some(a) => a.clone(),
            None if job.format == Format::Vdb && store.exists(names::OCCLUSION) => {
                vec![names::AMPLITUDE.into(), names::OCCLUSION.into()]
            }
            None => vec![names::AMPLITUDE.into()],
        };
        if job.format != Format::Vdb && arrays.len() != 1 {
            return Err(refused(
                &job.output,
                format!(
                    "--format {:?} holds one array, not {}: export them one by one",
                    job.format,
                    arrays.len()
                )
                .to_lowercase(),
            ));
        }
        if job.half && job.format != Format::Vdb {
            return Err(refused(&job.output, "--half applies to --format vdb only"));
        }
        if job.ibm && job.format != Format::Segy {
            return Err(refused(&job.output, "--ibm applies to --format segy only"));
        }
        let layers = open_layers(&store, &arrays, job.level)?;
        let levels = layers[0].volume.levels();
        let region = level_region(
            &store,
            job.region.as_ref(),
            levels[0].shape,
            levels[job.level].shape,
            job.level,
        )?;
        if region.shape().contains(&0) {
            return Err(refused(
                &job.output,
                "the region holds no voxel at this level",
            ));
        }
        let geometry = geometry(&store)?;
        if let Some(parent) = job.output.parent().filter(|p| !p.as_os_str().is_empty()) {
            if !parent.is_dir() {
                return Err(refused(
                    &job.output,
                    format!("cannot be written: {} is not a directory", parent.display()),
                ));
            }
        }
        Ok(ExportPlan {
            job,
            store,
            layers,
            region,
            geometry,
        })
    }

    /// Voxel reads the export will report through `progress`.
    pub fn work(&self) -> u64 {
        let voxels: u64 = self.region.shape().iter().map(|&n| n as u64).product();
        let passes = if self.job.format == Format::Vdb { 2 } else { 1 };
        voxels * passes * self.layers.len() as u64
    }

    pub fn run(self, progress: &(dyn Fn(u64) + Sync)) -> Result<ExportSummary, ExportError> {
        let t = std::time::Instant::now();
        let job = &self.job;
        let placement = Placement::of_level(&self.geometry, job.level);
        let mut summary = ExportSummary {
            output: job.output.display().to_string(),
            format: job.format,
            level: job.level,
            region: self.region,
            arrays: self.layers.iter().map(|l| l.name.clone()).collect(),
            bytes: 0,
            seconds: 0.0,
            mb_per_s: 0.0,
            grids: None,
            segy: None,
            raw: None,
            sidecar: None,
        };
        match job.format {
            Format::Vdb => {
                let mut out = staged::create(&job.output, job.overwrite)?;
                let codec = vdb::values::Codec {
                    compression: job.compression,
                    half: job.half,
                };
                let grids = vdb::Grids {
                    layers: &self.layers,
                    level: job.level,
                    region: self.region,
                    placement: &placement,
                    geometry: &self.geometry,
                    codec,
                };
                summary.grids = Some(vdb::write(&grids, &mut out, progress)?);
                summary.bytes = out.commit(Durability::Synced)?;
            }
            Format::Raw => {
                let mut sidecar_path = job.output.as_os_str().to_os_string();
                sidecar_path.push(".json");
                let sidecar_path = PathBuf::from(sidecar_path);
                let mut out = staged::create(&job.output, job.overwrite)?;
                let mut side = staged::create(&sidecar_path, job.overwrite)?;
                let report = raw::write(
                    &self.layers[0],
                    job.level,
                    self.region,
                    &placement,
                    &self.geometry,
                    &mut out,
                    progress,
                )?;
                side.write(
                    serde_json::to_string_pretty(&report.sidecar)
                        .expect("json")
                        .as_bytes(),
                )?;
                summary.bytes = out.commit(Durability::Synced)?;
                side.commit(Durability::Synced)?;
                summary.sidecar = Some(sidecar_path.display().to_string());
                summary.raw = Some(report);
            }
            Format::Segy => {
                let report = segy::write(
                    &self.store,
                    &self.layers[0],
                    job.level,
                    self.region,
                    &placement,
                    &self.geometry,
                    job.ibm,
                    &job.output,
                    job.overwrite,
                    progress,
                )?;
                summary.bytes = std::fs::metadata(&job.output).map(|m| m.len()).unwrap_or(0);
                summary.segy = Some(report);
            }
        }
        summary.seconds = t.elapsed().as_secs_f64();
        let voxels: u64 = self
            .region
            .shape()
            .iter()
            .map(|&n| n as u64)
            .product::<u64>()
            * self.layers.len() as u64;
        summary.mb_per_s = voxels as f64 * 4.0 / 1e6 / summary.seconds.max(1e-9);
        Ok(summary)
    }
}
