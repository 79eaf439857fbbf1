//! What an export reads: its [`Layer`]s (a stored volume, or the visibility M(S) an occlusion
//! volume was computed from, by its recorded range and mapping), checked to share a grid, the
//! level's region to export, and the survey geometry.

use ndarray::Array3;
use serde_json::Value;

use bricks::{Store, Volume};

use super::error::{refused, ExportError};
use crate::occlusion::{Mapping, Normalisation};
use crate::store::names;
use crate::store::region::{RegionSpec, VoxelRegion};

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
    pub(super) volume: Volume,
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
                None if rest.is_empty() => names::OCCLUSION,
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
            if occ
                .attributes()
                .get(names::STATE)
                .and_then(|s| s.as_str())
                .is_some_and(|s| s != names::COMPLETE)
            {
                return Err(refused(path, format!("'{occlusion}' is not complete: compute it again before exporting its visibility")));
            }
            let record = &occ.attributes()[names::OCCLUSION];
            let input = record["input"]
                .as_str()
                .unwrap_or(names::AMPLITUDE)
                .to_string();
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
        // A volume that is there but cannot be read is that error, not an absence.
        let opened = match !name.is_empty() && !name.contains('/') && store.exists(name) {
            true => match store.volume(name) {
                Ok(v) => Some(v),
                Err(e @ bricks::BrickError::Io(_)) => return Err(e.into()),
                Err(_) => None,
            },
            false => None,
        };
        let Some(volume) = opened else {
            let known = volume_names(store);
            return Err(refused(path, format!("--arrays: no array '{name}' in the store (it holds: {}; and visibility, from an occlusion volume)", known.join(", "))));
        };
        match volume.attributes().get(names::STATE).and_then(|s| s.as_str()) {
            Some(names::PARTIAL) => return Err(refused(path, format!("'{name}' is partial (occlusion computed on demand by `seisocc render` for what a picture needed): compute it whole with `seisocc occlusion --overwrite`"))),
            Some(s) if s != names::COMPLETE => return Err(refused(path, format!("'{name}' is not complete (its computation was interrupted or is still running): compute it again"))),
            _ => {}
        }
        Ok(Layer {
            name: name.to_string(),
            description: format!("stored volume '{name}'"),
            volume,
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

/// The store's root `geometry` attribute.
pub fn geometry(store: &Store) -> Result<Value, ExportError> {
    Ok(store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null))
}
