//! `seisocc export`: stored arrays out of a store, for cross-checking in other tools.
//!
//! Three formats, each in its own module: [`vdb`] (OpenVDB, a native writer), [`segy`] (SEG-Y
//! with the source's headers) and [`raw`] (little-endian f32 with a JSON sidecar). This module
//! owns what they share: the [`Layer`]s to export (a stored volume, or the visibility the
//! occlusion was computed from), the level and region, the survey's index → world placement, and
//! [`Staged`], the temporary file that becomes the output only when it is complete.

pub mod raw;
pub mod segy;
pub mod vdb;

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use ndarray::Array3;
use serde_json::Value;

use bricks::{BrickError, Store, Volume};

use crate::occlusion::{Mapping, Normalisation};
use crate::region::{RegionError, RegionSpec, VoxelRegion};

/// The export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Vdb,
    Segy,
    Raw,
}

/// Errors of export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error(transparent)]
    Region(#[from] RegionError),
    #[error(transparent)]
    Segy(#[from] crate::segy::SegyError),
    /// The request cannot be met (unknown array, missing level, an output that exists).
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
}

impl ExportError {
    /// Whether the input (or the command) is at fault: exit code 2.
    pub fn is_bad_input(&self) -> bool {
        match self {
            ExportError::Store(BrickError::Io { .. }) | ExportError::Io { .. } => false,
            ExportError::Segy(e) => e.is_bad_input(),
            _ => true,
        }
    }

    pub fn io(path: &Path, action: &'static str, source: std::io::Error) -> ExportError {
        ExportError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

pub(crate) fn refused(path: &Path, problem: impl Into<String>) -> ExportError {
    ExportError::Refused {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// What one exported array holds.
enum Source {
    /// A stored volume, as stored.
    Stored,
    /// M(S(a)) of the volume's amplitudes: the visibility an occlusion volume was computed
    /// from (its recorded range and mapping), NaN where the amplitude is invalid.
    Visibility {
        norm: Normalisation,
        mapping: Mapping,
    },
}

/// One array to export.
pub struct Layer {
    /// The name it is exported under (a VDB grid's name).
    pub name: String,
    /// What it is, for metadata and summaries.
    pub description: String,
    volume: Volume,
    source: Source,
}

impl Layer {
    /// Opens `name`: a stored volume, or `visibility[:OCCLUSION]`, the mapped intensity of the
    /// occlusion volume OCCLUSION (default `occlusion`).
    pub fn open(store: &Store, name: &str) -> Result<Layer, ExportError> {
        let path = store.path();
        if let Some(rest) = name.strip_prefix("visibility") {
            let occlusion = match rest.strip_prefix(':') {
                Some(o) if !o.is_empty() => o,
                None if rest.is_empty() => "occlusion",
                _ => {
                    return Err(refused(
                        path,
                        format!("--arrays: '{name}': expected visibility or visibility:OCCLUSION"),
                    ))
                }
            };
            if !store.exists(occlusion) {
                return Err(refused(path, format!("--arrays {name}: no occlusion volume '{occlusion}' (run `seisocc occlusion` first)")));
            }
            let occ = store.volume(occlusion)?;
            let record = &occ.attributes()["occlusion"];
            let input = record["input"].as_str().unwrap_or("amplitude").to_string();
            let range = record["range"]
                .as_array()
                .and_then(|r| Some((r.first()?.as_f64()?, r.get(1)?.as_f64()?)));
            let mapping_spec = record["mapping"].as_str();
            let (Some((lo, hi)), Some(spec)) = (range, mapping_spec) else {
                return Err(refused(path, format!("'{occlusion}' records no range and mapping: it was not written by `seisocc occlusion`")));
            };
            let mapping: Mapping = spec.parse().map_err(|e| {
                refused(path, format!("'{occlusion}' records mapping '{spec}': {e}"))
            })?;
            return Ok(Layer {
                name: "visibility".into(),
                description: format!("visibility M(S) of '{input}' with range {lo}:{hi} and mapping {spec}, as '{occlusion}' was computed"),
                volume: store.volume(&input)?,
                source: Source::Visibility { norm: Normalisation { lo, hi }, mapping },
            });
        }
        if name.is_empty()
            || name.contains('/')
            || !store.exists(name)
            || store.volume(name).is_err()
        {
            let known = volume_names(store);
            return Err(refused(path, format!("--arrays: no array '{name}' in the store (it holds: {}; and visibility, from an occlusion volume)", known.join(", "))));
        }
        Ok(Layer {
            name: name.to_string(),
            description: format!("stored volume '{name}'"),
            volume: store.volume(name)?,
            source: Source::Stored,
        })
    }

    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// Whether the values are exactly what is stored.
    pub fn is_stored(&self) -> bool {
        matches!(self.source, Source::Stored)
    }

    /// The voxels of `level` in `start .. start + shape`, NaN where invalid.
    pub fn read(
        &self,
        level: usize,
        start: [usize; 3],
        shape: [usize; 3],
    ) -> Result<Array3<f32>, ExportError> {
        let mut data = self.volume.read_region(level, start, shape)?;
        if let Source::Visibility { norm, mapping } = &self.source {
            data.mapv_inplace(|a| {
                if a.is_finite() {
                    mapping.visibility(norm.apply(a as f64)) as f32
                } else {
                    f32::NAN
                }
            });
        }
        Ok(data)
    }
}

/// The names of the volumes a store holds (groups with a `shape` attribute).
pub fn volume_names(store: &Store) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(store.path())
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| store.volume(n).is_ok())
        .collect();
    names.sort();
    names
}

/// Opens the layers named in `arrays`, checking that they share a grid and that `level` exists.
pub fn open_layers(
    store: &Store,
    arrays: &[String],
    level: usize,
) -> Result<Vec<Layer>, ExportError> {
    let mut layers: Vec<Layer> = Vec::new();
    for name in arrays {
        let layer = Layer::open(store, name)?;
        let levels = layer.volume.levels();
        if level >= levels.len() {
            return Err(refused(
                store.path(),
                format!(
                    "--level {level}: '{name}' has levels 0 to {}",
                    levels.len() - 1
                ),
            ));
        }
        if let Some(first) = layers.first() {
            if first.volume.levels()[0].shape != levels[0].shape {
                return Err(refused(
                    store.path(),
                    format!("'{name}' and '{}' have different shapes", first.name),
                ));
            }
        }
        if layers.iter().any(|l| l.name == layer.name) {
            return Err(refused(
                store.path(),
                format!("--arrays names '{}' twice", layer.name),
            ));
        }
        layers.push(layer);
    }
    if layers.is_empty() {
        return Err(refused(store.path(), "--arrays is empty"));
    }
    Ok(layers)
}

/// The region of `level` to export (the whole level without a spec).
pub fn level_region(
    store: &Store,
    spec: Option<&RegionSpec>,
    level0: [usize; 3],
    level_shape: [usize; 3],
    level: usize,
) -> Result<VoxelRegion, ExportError> {
    Ok(match spec {
        Some(s) => {
            let r = s.resolve(&geometry(store)?, level0)?.at_level(level);
            VoxelRegion {
                lo: r.lo,
                hi: [0, 1, 2].map(|a| r.hi[a].min(level_shape[a])),
            }
        }
        None => VoxelRegion::all(level_shape),
    })
}

/// A JSON number: an integer where `v` is one (line numbers), else a float.
pub fn number(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        Value::from(v as i64)
    } else {
        Value::from(v)
    }
}

/// The store's root `geometry` attribute.
pub fn geometry(store: &Store) -> Result<Value, ExportError> {
    Ok(store
        .root_attributes()?
        .get("geometry")
        .cloned()
        .unwrap_or(Value::Null))
}

/// Where the voxels of a level lie: index (i, j, k) of level K ↦ world (x, y, z), affine.
///
/// Voxel i of level K is the mean of level-0 voxels 2^K·i .. 2^K·i + 2^K − 1, so it sits at
/// level-0 index f = 2^K·i + (2^K − 1)/2. x, y come from the survey's fitted affine over
/// (inline, crossline) numbers (line numbers themselves where the survey has no coordinates);
/// z is the sample axis in its unit (ms for time, increasing downwards).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Placement {
    /// World position of index (0, 0, 0).
    pub origin: [f64; 3],
    /// World step along each index axis: rows i, j, k.
    pub axes: [[f64; 3]; 3],
    /// What x and y are.
    pub world: &'static str,
}

impl Placement {
    pub fn of_level(geometry: &Value, level: usize) -> Placement {
        let f = (1u64 << level) as f64;
        let c = (f - 1.0) / 2.0;
        let axis = |name: &str| {
            let a = &geometry[name];
            (
                a["first"].as_f64().unwrap_or(0.0),
                a["step"].as_f64().unwrap_or(1.0),
            )
        };
        let (il0, ils) = axis("inlines");
        let (xl0, xls) = axis("crosslines");
        let s = &geometry["samples"];
        let t0 = s["start"].as_f64().unwrap_or(0.0);
        let dt = s["interval_us"]
            .as_f64()
            .filter(|d| *d > 0.0)
            .unwrap_or(1000.0)
            / 1000.0;
        // World (x, y) of (inline number, crossline number).
        let a = &geometry["affine"];
        let pair = |v: &Value| Some([v.get(0)?.as_f64()?, v.get(1)?.as_f64()?]);
        let affine = (|| {
            Some((
                a["inline0"].as_f64()?,
                a["crossline0"].as_f64()?,
                pair(&a["origin"])?,
                pair(&a["per_inline"])?,
                pair(&a["per_crossline"])?,
            ))
        })();
        // An affine whose inline and crossline directions are parallel (coordinates that do
        // not describe a grid) cannot place voxels: line numbers do instead.
        let usable = |pi: [f64; 2], px: [f64; 2]| {
            let det = pi[0] * px[1] - pi[1] * px[0];
            let scale = pi[0].hypot(pi[1]) * px[0].hypot(px[1]);
            det.is_finite() && det.abs() > 1e-9 * scale && scale > 0.0
        };
        let (base, pi, px, world) = match affine {
            Some((i0, x0, o, pi, px)) if usable(pi, px) => {
                let base = [0, 1].map(|d| o[d] + (il0 - i0) * pi[d] + (xl0 - x0) * px[d]);
                (base, pi, px, "survey coordinates (the fitted affine)")
            }
            Some(_) => (
                [il0, xl0],
                [1.0, 0.0],
                [0.0, 1.0],
                "line numbers (the survey's coordinates do not span a grid)",
            ),
            None => (
                [il0, xl0],
                [1.0, 0.0],
                [0.0, 1.0],
                "line numbers (the survey has no coordinates)",
            ),
        };
        let step_i = [pi[0] * ils * f, pi[1] * ils * f, 0.0];
        let step_j = [px[0] * xls * f, px[1] * xls * f, 0.0];
        let step_k = [0.0, 0.0, dt * f];
        let origin = [
            base[0] + c * (step_i[0] + step_j[0]) / f,
            base[1] + c * (step_i[1] + step_j[1]) / f,
            t0 + c * dt,
        ];
        Placement {
            origin,
            axes: [step_i, step_j, step_k],
            world,
        }
    }

    pub fn world(&self, ijk: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|d| self.origin[d] + (0..3).map(|a| ijk[a] * self.axes[a][d]).sum::<f64>())
    }
}

/// The output, written under a temporary name beside it and renamed into place only by
/// [`Staged::commit`]: an error or a panic on the way leaves the old file (if any) untouched
/// and no partial file behind.
pub struct Staged {
    out: BufWriter<File>,
    temp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl Staged {
    /// Creates the temporary file for `path`; refuses an existing `path` unless `overwrite`.
    pub fn create(path: &Path, overwrite: bool) -> Result<Staged, ExportError> {
        if path.exists() && !overwrite {
            return Err(refused(
                path,
                "exists: choose another output, or --overwrite",
            ));
        }
        if path.is_dir() {
            return Err(refused(path, "is a directory"));
        }
        let mut temp = path.as_os_str().to_os_string();
        temp.push(format!(".partial-{}", std::process::id()));
        let temp = PathBuf::from(temp);
        let file = File::create(&temp)
            .map_err(|e| ExportError::io(path, "cannot create the output", e))?;
        Ok(Staged {
            out: BufWriter::with_capacity(8 << 20, file),
            temp,
            path: path.to_path_buf(),
            committed: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write(&mut self, bytes: &[u8]) -> Result<(), ExportError> {
        self.out
            .write_all(bytes)
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))
    }

    /// The position the next byte goes to.
    pub fn position(&mut self) -> Result<u64, ExportError> {
        self.out
            .stream_position()
            .map_err(|e| ExportError::io(&self.temp, "cannot seek", e))
    }

    /// Overwrites bytes at `at` (before the current position), then returns to the end.
    pub fn patch(&mut self, at: u64, bytes: &[u8]) -> Result<(), ExportError> {
        let end = self.position()?;
        let seek = |s: &mut Self, p| {
            s.out
                .seek(SeekFrom::Start(p))
                .map(|_| ())
                .map_err(|e| ExportError::io(&s.temp, "cannot seek", e))
        };
        seek(self, at)?;
        self.write(bytes)?;
        seek(self, end)
    }

    /// Writes `bytes` at `at` (anywhere: RAW output is written out of order), without moving
    /// the sequential position.
    pub fn write_at(&mut self, at: u64, bytes: &[u8]) -> Result<(), ExportError> {
        use std::os::unix::fs::FileExt;
        self.out
            .flush()
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))?;
        self.out
            .get_ref()
            .write_all_at(bytes, at)
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))
    }

    /// Flushes, syncs and renames into place; returns the file's size.
    pub fn commit(mut self) -> Result<u64, ExportError> {
        self.out
            .flush()
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))?;
        let file = self.out.get_ref();
        file.sync_all()
            .map_err(|e| ExportError::io(&self.temp, "cannot sync", e))?;
        let size = file.metadata().map(|m| m.len()).unwrap_or(0);
        std::fs::rename(&self.temp, &self.path)
            .map_err(|e| ExportError::io(&self.path, "cannot rename into place", e))?;
        self.committed = true;
        Ok(size)
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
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
pub struct Prepared {
    job: ExportJob,
    store: Store,
    layers: Vec<Layer>,
    region: VoxelRegion,
    geometry: Value,
}

impl Prepared {
    /// Checks the job: the arrays, level, region and output.
    pub fn new(job: ExportJob) -> Result<Prepared, ExportError> {
        let store = Store::open_any(&job.store)?;
        let arrays = match &job.arrays {
            Some(a) => a.clone(),
            None if job.format == Format::Vdb && store.exists("occlusion") => {
                vec!["amplitude".into(), "occlusion".into()]
            }
            None => vec!["amplitude".into()],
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
        Ok(Prepared {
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
                let mut out = Staged::create(&job.output, job.overwrite)?;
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
                summary.bytes = out.commit()?;
            }
            Format::Raw => {
                let mut sidecar_path = job.output.as_os_str().to_os_string();
                sidecar_path.push(".json");
                let sidecar_path = PathBuf::from(sidecar_path);
                let mut out = Staged::create(&job.output, job.overwrite)?;
                let mut side = Staged::create(&sidecar_path, job.overwrite)?;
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
                summary.bytes = out.commit()?;
                side.commit()?;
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
