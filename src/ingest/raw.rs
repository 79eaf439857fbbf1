//! `seisocc import-raw`: a RAW volume (the thesis's RAW path) into a brick store.
//!
//! A RAW file is samples in C order (inline, crossline, sample; the sample fastest) of one type
//! (f32, u8, i16 or u16) and byte order, without a header; its dims come from `--dims` or from a
//! JSON sidecar `FILE.json` as `seisocc export --format raw` writes (which also gives its
//! geometry). `--subvolume` imports only part of it (the thesis's subvolume extraction). The
//! file is memory-mapped and read column of bricks by column, in parallel, into `amplitude` with
//! its LODs, brick statistics and histogram ([`crate::store::levels`]), like an ingest.

use std::path::{Path, PathBuf};

use ndarray::Array3;
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{
    halve, BrickCodec, BrickError, BrickGrid, BrickStats, Encoding, FileError, ShardWrite, Store,
    VolumeSpec,
};

use crate::store::levels::{
    cascade, column_stats, columns_in_order, stats_grid, write_statistics, write_trace_mask,
    Histograms, Pyramid,
};
use crate::store::names;
use crate::util::json::number;

/// Sample types of a RAW file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RawType {
    #[serde(alias = "float32")]
    F32,
    #[serde(alias = "uint8")]
    U8,
    #[serde(alias = "int16")]
    I16,
    #[serde(alias = "uint16")]
    U16,
}

impl RawType {
    pub fn size(self) -> usize {
        match self {
            RawType::F32 => 4,
            RawType::U8 => 1,
            RawType::I16 | RawType::U16 => 2,
        }
    }

    fn decode(self, little: bool, b: &[u8]) -> f32 {
        match self {
            RawType::F32 => f32::from_bits(if little {
                u32::from_le_bytes([b[0], b[1], b[2], b[3]])
            } else {
                u32::from_be_bytes([b[0], b[1], b[2], b[3]])
            }),
            RawType::U8 => b[0] as f32,
            RawType::I16 => {
                (if little {
                    i16::from_le_bytes([b[0], b[1]])
                } else {
                    i16::from_be_bytes([b[0], b[1]])
                }) as f32
            }
            RawType::U16 => {
                (if little {
                    u16::from_le_bytes([b[0], b[1]])
                } else {
                    u16::from_be_bytes([b[0], b[1]])
                }) as f32
            }
        }
    }
}

/// What to import.
#[derive(Clone, Debug)]
pub struct RawImport {
    pub raw: PathBuf,
    pub out: PathBuf,
    /// Dims of the file (default: from the sidecar).
    pub dims: Option<[usize; 3]>,
    /// Sample type (default: the sidecar's, else f32).
    pub dtype: Option<RawType>,
    pub big_endian: bool,
    /// Inclusive index ranges to import, per axis (None: the whole axis).
    pub subvolume: [Option<(usize, usize)>; 3],
    /// Voxel spacing (inline, crossline, sample) where there is no sidecar geometry.
    pub spacing: [f64; 3],
    pub brick: usize,
    /// The bricks' byte shuffle and zstd level.
    pub codec: BrickCodec,
}

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    #[error(transparent)]
    Io(#[from] FileError),
}

impl ImportError {
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            ImportError::Io(_) | ImportError::Store(BrickError::Io(_))
        )
    }
}

fn refused(path: &Path, problem: impl Into<String>) -> ImportError {
    ImportError::Refused {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// What an import did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ImportSummary {
    pub store: String,
    pub dims: [usize; 3],
    pub subvolume: [[usize; 2]; 3],
    pub levels: usize,
    pub bricks_stored: u64,
    pub bricks_empty: u64,
}

/// The sidecar beside `raw` (`FILE.json`), if any.
fn sidecar(raw: &Path) -> Result<Option<Value>, ImportError> {
    let mut p = raw.as_os_str().to_os_string();
    p.push(".json");
    let p = PathBuf::from(p);
    if !p.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read(&p).map_err(|e| ImportError::Io(FileError::at(&p, "cannot read")(e)))?;
    serde_json::from_slice(&text)
        .map(Some)
        .map_err(|e| refused(&p, format!("not a JSON sidecar: {e}")))
}

/// Imports `job.raw` into a new store; `progress` receives voxels done.
pub fn import_raw(
    job: &RawImport,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<ImportSummary, ImportError> {
    let path = &job.raw;
    let side = sidecar(path)?;
    let dims = match (job.dims, &side) {
        (Some(d), _) => d,
        (None, Some(s)) => serde_json::from_value::<[usize; 3]>(s["dims"].clone())
            .map_err(|_| refused(path, "the sidecar has no dims [ni, nj, nk]"))?,
        (None, None) => {
            return Err(refused(
                path,
                "give --dims NI,NJ,NK (no sidecar FILE.json beside it)",
            ))
        }
    };
    let dtype = match (job.dtype, &side) {
        (Some(t), _) => t,
        (None, Some(s)) => serde_json::from_value(s["dtype"].clone()).unwrap_or(RawType::F32),
        (None, None) => RawType::F32,
    };
    let little = !job.big_endian
        && side
            .as_ref()
            .map_or(true, |s| s["endian"].as_str() != Some("big"));
    if dims.contains(&0) {
        return Err(refused(
            path,
            format!("--dims {dims:?}: every dimension must be at least 1"),
        ));
    }
    let want = dims
        .iter()
        .try_fold(dtype.size() as u64, |a, &d| a.checked_mul(d as u64))
        .ok_or_else(|| refused(path, "--dims overflow"))?;
    let file = std::fs::File::open(path)
        .map_err(|e| ImportError::Io(FileError::at(&path, "cannot open")(e)))?;
    let len = file
        .metadata()
        .map_err(|e| ImportError::Io(FileError::at(&path, "cannot stat")(e)))?
        .len();
    if len != want {
        return Err(refused(
            path,
            format!("holds {len} bytes, but dims {dims:?} of {dtype:?} need {want}"),
        ));
    }
    let mut sub = [[0usize; 2]; 3];
    for a in 0..3 {
        let (lo, hi) = job.subvolume[a].unwrap_or((0, dims[a] - 1));
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        if hi >= dims[a] {
            return Err(refused(
                path,
                format!(
                    "--subvolume: {lo}:{hi} on axis {a} lies outside 0..{}",
                    dims[a] - 1
                ),
            ));
        }
        sub[a] = [lo, hi + 1];
    }
    if !bricks::grid::valid_brick_size(job.brick) {
        return Err(refused(
            &job.out,
            format!("--brick {} is not a power of two from 16 to 256", job.brick),
        ));
    }
    if job.out.exists() {
        return Err(refused(
            &job.out,
            "already exists: remove it or choose another name",
        ));
    }
    // SAFETY: the file is only read, and a RAW file changed under us gives wrong values, not
    // unsafety in this process beyond what mmap of a shared file always implies.
    let map = unsafe { memmap2::Mmap::map(&file) }
        .map_err(|e| ImportError::Io(FileError::at(&path, "cannot map")(e)))?;
    let shape = [0, 1, 2].map(|a| sub[a][1] - sub[a][0]);
    let grid = BrickGrid::new(shape, job.brick);

    let geometry = geometry(side.as_ref(), sub, shape, job.spacing);
    let mut attrs = Map::new();
    attrs.insert("seisocc".into(), json!({"version": env!("CARGO_PKG_VERSION"), "source": {"raw": path.display().to_string(), "dims": dims, "dtype": dtype, "endian": if little {"little"} else {"big"}, "subvolume": sub, "brick": job.brick}}));
    attrs.insert(names::GEOMETRY.into(), geometry);
    let store = Store::create(&job.out, attrs)?;
    let volume = store.create_volume(&VolumeSpec {
        name: names::AMPLITUDE.into(),
        grid,
        encoding: Encoding::F32,
        codec: job.codec,
        attributes: Map::new(),
    })?;

    let order = columns_in_order(&grid);
    let levels = volume.levels().to_vec();
    let pyramid = std::sync::Mutex::new(Pyramid::new(levels.clone()));
    let histograms = Histograms::new();
    let mut stats: Vec<(usize, Vec<BrickStats>)> = Vec::new();
    let mut live = vec![0u8; shape[0] * shape[1]];
    let size = dtype.size();
    let batch = rayon::current_num_threads().max(1);
    for (n0, chunk) in order.chunks(batch).enumerate() {
        let done = chunk
            .par_iter()
            .enumerate()
            .map(|(n, &c)| {
                let e = grid.extent([c[0], c[1], 0]);
                let cs = [e[0].1 - e[0].0, e[1].1 - e[1].0, shape[2]];
                let data = Array3::from_shape_fn(cs, |(i, j, k)| {
                    let g = [
                        sub[0][0] + e[0].0 + i,
                        sub[1][0] + e[1].0 + j,
                        sub[2][0] + k,
                    ];
                    let at = ((g[0] * dims[1] + g[1]) * dims[2] + g[2]) * size;
                    dtype.decode(little, &map[at..at + size])
                });
                volume.write_column(0, c, data.view())?;
                histograms.add(data.view());
                let s = column_stats(&grid, data.view());
                let traces: Vec<(usize, bool)> = (0..cs[0])
                    .flat_map(|i| (0..cs[1]).map(move |j| (i, j)))
                    .map(|(i, j)| {
                        (
                            (e[0].0 + i) * shape[1] + e[1].0 + j,
                            data.slice(ndarray::s![i, j, ..])
                                .iter()
                                .any(|v| v.is_finite()),
                        )
                    })
                    .collect();
                progress((cs[0] * cs[1] * cs[2]) as u64);
                Ok((n0 * batch + n, c, s, halve(data.view()), traces))
            })
            .collect::<Result<Vec<_>, BrickError>>()?;
        let mut children = Vec::new();
        for (n, c, s, h, traces) in done {
            stats.push((n, s));
            children.push((c, h));
            for (t, l) in traces {
                live[t] = l as u8;
            }
        }
        cascade(&volume, &pyramid, children, (1, ShardWrite::Buffered))?;
    }
    let grid0 = stats_grid(&grid, stats.into_iter().map(|(n, s)| (order[n], s)));
    let (stored, empty) = write_statistics(&store, &volume, 0, grid0, &histograms.total())?;
    write_trace_mask(&store, &grid, live)?;
    store.mark_complete()?;
    Ok(ImportSummary {
        store: job.out.display().to_string(),
        dims,
        subvolume: sub.map(|[a, b]| [a, b - 1]),
        levels: levels.len(),
        bricks_stored: stored,
        bricks_empty: empty,
    })
}

/// The store's geometry: the sidecar's (shifted to the subvolume) or unit lines with `spacing`.
fn geometry(
    side: Option<&Value>,
    sub: [[usize; 2]; 3],
    shape: [usize; 3],
    spacing: [f64; 3],
) -> Value {
    let g = side.map(|s| &s[names::GEOMETRY]).filter(|g| g.is_object());
    let axis = |name: &str, a: usize| {
        let (first, step) = match g {
            Some(g) => (
                g[name]["first"].as_f64().unwrap_or(0.0),
                g[name]["step"].as_f64().unwrap_or(1.0),
            ),
            None => (0.0, 1.0),
        };
        let first = first + sub[a][0] as f64 * step;
        json!({"first": number(first), "last": number(first + (shape[a] as f64 - 1.0) * step), "step": number(step), "count": shape[a]})
    };
    let (start, dt_us) = match g {
        Some(g) => (
            g["samples"]["start"].as_f64().unwrap_or(0.0),
            g["samples"]["interval_us"].as_f64().unwrap_or(1000.0),
        ),
        None => (0.0, spacing[2] * 1000.0),
    };
    let affine = match g {
        Some(g) if g["affine"].is_object() => g["affine"].clone(),
        _ => {
            json!({"inline0": 0, "crossline0": 0, "origin": [0.0, 0.0], "per_inline": [spacing[0], 0.0], "per_crossline": [0.0, spacing[1]], "max_residual": 0.0})
        }
    };
    json!({
        "kind": "3d",
        "sorting": "inline",
        "inlines": axis("inlines", 0),
        "crosslines": axis("crosslines", 1),
        "samples": {"count": shape[2], "interval_us": dt_us, "start": start + sub[2][0] as f64 * dt_us / 1000.0},
        "traces": shape[0] * shape[1],
        "missing_traces": 0,
        "affine": affine,
        "header_bytes": 240,
    })
}
