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
    BrickCodec, BrickError, BrickGrid, Encoding, FileError, Store, VolumeSpec, WriteLock,
};

use crate::store::levels::{columns_in_order, write_trace_mask};
use crate::store::names;
use crate::store::staged::Staged;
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
    /// Continue the store a killed import of the same file and options left.
    pub resume: bool,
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
    /// Brick columns a killed import had finished, kept (`--resume`).
    pub resumed_at_column: Option<usize>,
}

/// The sidecar beside `raw` (`FILE.json`), if any.
fn sidecar(raw: &Path) -> Result<Option<Value>, ImportError> {
    let mut p = raw.as_os_str().to_os_string();
    p.push(".json");
    let p = PathBuf::from(p);
    if !p.exists() {
        return Ok(None);
    }
    let text = bricks::durable::read_small_text(&p)
        .map_err(|e| ImportError::Io(FileError::at(&p, "cannot read")(e)))?;
    serde_json::from_str(&text)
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
            .is_none_or(|s| s["endian"].as_str() != Some("big"));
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
    // SAFETY: the file is only read, and a RAW file changed under us gives wrong values, not
    // unsafety in this process beyond what mmap of a shared file always implies.
    let map = unsafe { memmap2::Mmap::map(&file) }
        .map_err(|e| ImportError::Io(FileError::at(&path, "cannot map")(e)))?;
    crate::util::mapped::watch(&path);
    let shape = [0, 1, 2].map(|a| sub[a][1] - sub[a][0]);
    let grid = BrickGrid::new(shape, job.brick);
    let source = json!({"raw": path.display().to_string(), "dims": dims, "dtype": dtype, "endian": if little {"little"} else {"big"}, "subvolume": sub, "brick": job.brick, "codec": job.codec});
    let (store, _lock) = open_or_create(job, side.as_ref(), &source, sub, shape)?;
    let spec = VolumeSpec {
        name: names::AMPLITUDE.into(),
        grid,
        encoding: Encoding::F32,
        codec: job.codec,
        attributes: Map::new(),
    };
    let order = columns_in_order(&grid);
    let mut staged = Staged::begin(&store, &spec, 0, order, job.resume)?;
    let size = dtype.size();
    let column = |c: [usize; 2]| {
        let e = grid.extent([c[0], c[1], 0]);
        let cs = [e[0].1 - e[0].0, e[1].1 - e[1].0, shape[2]];
        Array3::from_shape_fn(cs, |(i, j, k)| {
            let g = [
                sub[0][0] + e[0].0 + i,
                sub[1][0] + e[1].0 + j,
                sub[2][0] + k,
            ];
            let at = ((g[0] * dims[1] + g[1]) * dims[2] + g[2]) * size;
            dtype.decode(little, &map[at..at + size])
        })
    };
    // Which traces hold a finite sample: the trace mask.
    let live = std::sync::Mutex::new(vec![0u8; shape[0] * shape[1]]);
    let mark = |c: [usize; 2], data: &Array3<f32>| {
        let e = grid.extent([c[0], c[1], 0]);
        let mut live = live.lock().unwrap_or_else(|p| p.into_inner());
        for (n, trace) in data.rows().into_iter().enumerate() {
            let (i, j) = (n / data.shape()[1], n % data.shape()[1]);
            live[(e[0].0 + i) * shape[1] + e[1].0 + j] = trace.iter().any(|v| v.is_finite()) as u8;
        }
    };
    let done = staged.order_done().to_vec();
    done.par_iter().for_each(|&c| mark(c, &column(c)));
    let remaining = staged.remaining().to_vec();
    let batch = rayon::current_num_threads().max(1);
    let written = (|| {
        for chunk in remaining.chunks(batch) {
            let staged_ref = &staged;
            let done = chunk
                .par_iter()
                .map(|&c| {
                    let data = column(c);
                    mark(c, &data);
                    progress(data.len() as u64);
                    staged_ref.write(c, data.view())
                })
                .collect::<Result<Vec<_>, BrickError>>()?;
            staged.batch_done(done)?;
        }
        Ok::<_, BrickError>(())
    })();
    if let Err(e) = written {
        let _ = staged.abandon();
        return Err(e.into());
    }
    let levels = staged.levels();
    let (stored, empty) = staged.finish(Map::new())?;
    let live = live.into_inner().unwrap_or_else(|p| p.into_inner());
    write_trace_mask(&store, &grid, live)?;
    store.mark_complete()?;
    Ok(ImportSummary {
        store: job.out.display().to_string(),
        dims,
        subvolume: sub.map(|[a, b]| [a, b - 1]),
        levels,
        bricks_stored: stored,
        bricks_empty: empty,
        resumed_at_column: (job.resume && !done.is_empty()).then_some(done.len()),
    })
}

/// The store `job.out`, created with its attributes (`source`: what it is imported from), or
/// with `job.resume` reopened where an import of the same source was stopped (nothing there:
/// a fresh start); and its amplitude lock.
fn open_or_create(
    job: &RawImport,
    side: Option<&Value>,
    source: &Value,
    sub: [[usize; 2]; 3],
    shape: [usize; 3],
) -> Result<(Store, WriteLock), ImportError> {
    if job.resume && job.out.exists() {
        let store = Store::open_any(&job.out)?;
        // A killed import's stale lock is what resuming is for; a running one is refused.
        let lock = store.lock_volume(names::AMPLITUDE, true)?;
        if store.state()? == "complete" {
            return Err(refused(
                &job.out,
                "the store is complete: nothing to resume",
            ));
        }
        let started = store.root_attributes()?["seisocc"]["source"].clone();
        if &started != source {
            return Err(refused(
                &job.out,
                format!("was started from {started}; resume with the same file and options"),
            ));
        }
        // The killed import's half-written files (never renamed into place).
        bricks::durable::remove_stale_partials(&job.out, None)?;
        return Ok((store, lock));
    }
    if job.out.exists() {
        return Err(refused(
            &job.out,
            "already exists: remove it, choose another name, or continue an unfinished import with --resume",
        ));
    }
    let mut attrs = Map::new();
    attrs.insert(
        "seisocc".into(),
        json!({"version": env!("CARGO_PKG_VERSION"), "source": source}),
    );
    attrs.insert(
        names::GEOMETRY.into(),
        geometry(side, sub, shape, job.spacing),
    );
    let store = Store::create(&job.out, attrs)?;
    let lock = store.lock_volume(names::AMPLITUDE, false)?;
    Ok((store, lock))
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
