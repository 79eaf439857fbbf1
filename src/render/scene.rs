//! What a picture is made of: the store's volumes, the intensity range that maps amplitudes to
//! [0, 1], the voxel spacing in world units, per-brick (min, max) for empty-space skipping, the
//! brick cache; and writing a picture as PNG.

use crate::store::axes::{survey_axes, SurveyAxis};
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;
use serde_json::Value;

use bricks::{BrickCache, BrickGrid, Store, Volume};

use super::error::RenderError;
use super::tf::Tables;
use crate::store::names;

/// Per-brick min and max of one volume at one level, over the brick and the first voxel of
/// its upper neighbours (what trilinear samples in the brick interpolate): conservative. Read
/// from the stored `brick_reach` (exact: the neighbours' first planes); a store written before
/// it joins each brick's own range with its upper neighbours' whole ones.
#[derive(Clone, Debug)]
pub struct BrickRanges {
    pub bricks: [usize; 3],
    /// (min, max) per brick in C order; NaN, NaN where nothing valid is stored.
    pub ranges: Vec<[f32; 2]>,
}

impl BrickRanges {
    pub fn read(
        store: &Store,
        name: &str,
        level: usize,
        grid: &BrickGrid,
    ) -> Result<BrickRanges, RenderError> {
        let n = grid.bricks();
        let count: usize = n.iter().product();
        let reach = names::brick_reach(name, level);
        if store.exists(&reach) {
            let (_, values, _) = store.read_plain::<f32>(&reach)?;
            if values.len() != 2 * count {
                return Err(RenderError::Request(format!(
                    "{name}/brick_reach/{level} holds {} values, expected {} (2 per brick)",
                    values.len(),
                    2 * count
                )));
            }
            let ranges = values.chunks(2).map(|r| [r[0], r[1]]).collect();
            return Ok(BrickRanges { bricks: n, ranges });
        }
        let (_, stats, _) = store.read_plain::<f64>(&names::brick_stats(name, level))?;
        if stats.len() != 4 * count {
            return Err(RenderError::Request(format!(
                "{name}/brick_stats/{level} holds {} values, expected {} (4 per brick)",
                stats.len(),
                4 * count
            )));
        }
        let own: Vec<[f32; 2]> = stats
            .chunks(4)
            .map(|s| {
                if s[2] > 0.0 {
                    [s[0] as f32, s[1] as f32]
                } else {
                    [f32::NAN; 2]
                }
            })
            .collect();
        Ok(BrickRanges::from_own(n, &own))
    }

    /// From each brick's own (min, max) (NaN: nothing valid), joined with its upper neighbours'.
    pub fn from_own(n: [usize; 3], own: &[[f32; 2]]) -> BrickRanges {
        let count: usize = n.iter().product();
        let at = |i: usize, j: usize, k: usize| (i * n[1] + j) * n[2] + k;
        let mut ranges = vec![[f32::NAN; 2]; count];
        for i in 0..n[0] {
            for j in 0..n[1] {
                for k in 0..n[2] {
                    let mut r = [f32::INFINITY, f32::NEG_INFINITY];
                    for (di, dj, dk) in (0..8).map(|c| (c >> 2, (c >> 1) & 1, c & 1)) {
                        let (a, b, c) = (i + di, j + dj, k + dk);
                        if a < n[0] && b < n[1] && c < n[2] {
                            let s = own[at(a, b, c)];
                            if !s[0].is_nan() {
                                r = [r[0].min(s[0]), r[1].max(s[1])];
                            }
                        }
                    }
                    if r[0] <= r[1] {
                        ranges[at(i, j, k)] = r;
                    }
                }
            }
        }
        BrickRanges { bricks: n, ranges }
    }
}

/// What a picture is made of.
pub struct Scene {
    pub store: Store,
    pub amplitude: Volume,
    /// The occlusion volume, when the TF classifies by it.
    pub occlusion: Option<Volume>,
    /// Amplitudes mapped to intensity 0..1: the occlusion's recorded range, else the stored
    /// 0.1 / 99.9 percentiles.
    pub range: (f64, f64),
    /// The occlusion bricks' own (min, max) at the render level when they are not in the store's
    /// statistics (occlusion on demand).
    pub occlusion_ranges: Option<Vec<[f32; 2]>>,
    /// World size (metres; samples: milliseconds × z-scale) of a level-0 voxel per axis.
    pub spacing: [f64; 3],
    /// The survey's axes in survey units (the outline's labels).
    pub axes: [SurveyAxis; 3],
    pub cache: Arc<BrickCache>,
}

impl Scene {
    /// Opens a store; `occlusion`: the occlusion volume's name when one is needed.
    pub fn open(
        path: &Path,
        occlusion: Option<&str>,
        z_scale: f64,
        cache_bytes: usize,
    ) -> Result<Scene, RenderError> {
        let store = crate::store::open::open_complete(path)?;
        let amplitude = store.volume(names::AMPLITUDE)?;
        let occlusion = match occlusion {
            Some(name) => {
                let v = store.volume(name).map_err(|e| {
                    RenderError::Request(format!(
                        "the transfer function classifies by occlusion, but {}: {e} (compute it with `seisocc occlusion`, or pass --occlusion-radius to compute what the picture needs)",
                        path.display()
                    ))
                })?;
                match v.attributes().get(names::STATE).and_then(Value::as_str) {
                    None | Some(names::COMPLETE) => Some(v),
                    Some(state) => {
                        return Err(RenderError::Request(format!(
                            "occlusion volume '{name}' is {state}: pass --occlusion-radius (and its parameters) to compute what the picture needs, or run `seisocc occlusion --overwrite`"
                        )))
                    }
                }
            }
            None => None,
        };
        let recorded = occlusion.as_ref().and_then(|o| {
            let r = o
                .attributes()
                .get(names::OCCLUSION)?
                .get("range")?
                .as_array()?
                .clone();
            Some((r.first()?.as_f64()?, r.get(1)?.as_f64()?))
        });
        let range = match recorded {
            Some(r) => Some(r),
            None => crate::store::ranges::stored_range(&store, names::AMPLITUDE)?
                .map(|(lo, hi, _)| (lo, hi)),
        };
        let range = match range {
            Some(r) => r,
            None => {
                return Err(RenderError::Request(format!(
                    "{}: the amplitude has no stored percentiles (was it ingested by seisocc?)",
                    path.display()
                )))
            }
        };
        let geometry = store
            .root_attributes()?
            .get(names::GEOMETRY)
            .cloned()
            .unwrap_or(Value::Null);
        let spacing = spacing_of(&geometry, z_scale);
        let axes = survey_axes(&geometry, amplitude.levels()[0].shape);
        Ok(Scene {
            store,
            amplitude,
            occlusion,
            range,
            occlusion_ranges: None,
            spacing,
            axes,
            cache: Arc::new(BrickCache::new(cache_bytes)),
        })
    }

    /// (lo, 1 / (hi − lo)) in f32: intensity = clamp((a − lo)·inv, 0, 1). The one formula
    /// for samples and brick ranges alike, so that skipping agrees with sampling.
    pub fn intensity_map(&self) -> (f32, f32) {
        let (lo, hi) = self.range;
        if hi > lo {
            (lo as f32, (1.0 / (hi - lo)) as f32)
        } else {
            (lo as f32 - 0.5, 1.0)
        }
    }

    /// Normalised intensity of an amplitude.
    #[inline]
    pub fn intensity(&self, a: f32) -> f32 {
        let (lo, inv) = self.intensity_map();
        ((a - lo) * inv).clamp(0.0, 1.0)
    }

    /// How many bricks of `level` hold a voxel that `tables` gives opacity (by its intensity
    /// and, where the scene has an occlusion volume, its occlusion): the floor for the bricks
    /// any skipping must keep. Decodes every brick (a measure for tests and benches, not for
    /// a frame).
    pub fn bricks_with_opacity(&self, tables: &Tables, level: usize) -> Result<u64, RenderError> {
        let [ni, nj, nk] = self.amplitude.levels()[level].bricks();
        let counts: Result<Vec<bool>, RenderError> = (0..ni * nj * nk)
            .into_par_iter()
            .map(|n| {
                let index = [n / (nj * nk), n / nk % nj, n % nk];
                let Some(amp) = self.amplitude.read_brick(level, index)? else {
                    return Ok(false);
                };
                let occ = match &self.occlusion {
                    Some(o) => o.read_brick(level, index)?,
                    None => None,
                };
                Ok(amp.iter().enumerate().any(|(k, &x)| {
                    let o = occ
                        .as_ref()
                        .and_then(|o| o.as_slice())
                        .map_or(0.0, |o| o[k]);
                    !x.is_nan() && tables.lookup(self.intensity(x), o.clamp(0.0, 1.0))[3] > 0.0
                }))
            })
            .collect();
        Ok(counts?.into_iter().filter(|&b| b).count() as u64)
    }
}

/// Level-0 voxel size in world units: inline and crossline steps from the survey's affine
/// (metres), the sample interval in ms × `z_scale` (in depth: in metres, unscaled); 1 where
/// the geometry says nothing.
pub fn spacing_of(geometry: &Value, z_scale: f64) -> [f64; 3] {
    let len = |key: &str| {
        geometry["affine"][key]
            .as_array()
            .and_then(|v| Some((v.first()?.as_f64()?, v.get(1)?.as_f64()?)))
            .map(|(x, y)| (x * x + y * y).sqrt())
            .filter(|l| *l > 0.0 && l.is_finite())
    };
    let step = |key: &str| geometry[key]["step"].as_f64().unwrap_or(1.0).abs().max(1.0);
    let dx = len("per_inline").map_or(1.0, |l| l * step("inlines"));
    let dy = len("per_crossline").map_or(1.0, |l| l * step("crosslines"));
    let dz = geometry["samples"]["interval_us"]
        .as_f64()
        .map_or(1.0, |us| us / 1000.0);
    // Depth is in metres already, as the horizontal axes are.
    let dz = if crate::store::axes::is_depth(geometry) {
        dz
    } else {
        dz * z_scale
    };
    [dx, dy, dz]
}

/// Writes an RGB image as PNG, atomically (a partial file is removed on error).
pub fn write_png(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<(), RenderError> {
    crate::util::png::write_rgb(path, width, height, rgb).map_err(|e| RenderError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })
}

/// f32 colour in [0, 1] to a byte.
#[inline]
pub fn byte(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}
