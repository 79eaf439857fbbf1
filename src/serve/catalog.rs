//! The stores a server was started with ([`Catalog`]), each opened once as a [`Survey`]: its
//! volumes, the survey axes that map line numbers and times to voxels, and the summary that
//! `GET /api/stores/{id}` returns. One [`BrickCache`] holds decoded bricks for every store and
//! every client; small computed results (histograms, spectra) are memoised beside it.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};

use bricks::{BrickCache, CachedSource, LevelSource, Store, Volume};
use serde_json::{json, Value};

use super::error::{ApiError, ServeError};
use super::jobs::{Cancel, Cancellable};
use crate::store::axes::{survey_axes, SurveyAxis};
use crate::store::names;

/// One survey axis (the store's [`SurveyAxis`]), as the API names it.
pub type AxisMap = SurveyAxis;

/// Positions in survey units snapped to voxels, refused naming their field.
pub trait Snap {
    /// The nearest level-0 voxel to survey coordinate `v`, or an error naming `field` when `v`
    /// lies more than half a step outside the axis.
    fn snap(&self, v: f64, field: &str) -> Result<usize, ApiError>;
}

impl Snap for SurveyAxis {
    fn snap(&self, v: f64, field: &str) -> Result<usize, ApiError> {
        let x = ((v - self.first) / self.step).round();
        if !v.is_finite() || !(0.0..self.count as f64).contains(&x) {
            return Err(ApiError::bad(
                field,
                format!(
                    "{field} {v}: outside the survey's {}s {}..{} (step {})",
                    self.name,
                    self.first,
                    self.value(self.count.saturating_sub(1)),
                    self.step
                ),
            ));
        }
        Ok(x as usize)
    }
}

/// One served store.
pub struct Survey {
    pub id: String,
    /// The store's directory, canonical (what `/zarr/` never leaves).
    pub root: PathBuf,
    pub store: Store,
    pub volumes: BTreeMap<String, Volume>,
    /// Inline, crossline, sample.
    pub axes: [AxisMap; 3],
    pub info: Value,
    /// Each volume's recorded statistics (Null where it has none), read once at open.
    pub statistics: BTreeMap<String, Value>,
    /// A key of the store's content (metadata and shard sizes and times): what immutable
    /// caching of its bricks is keyed by.
    pub version: String,
}

impl Survey {
    pub fn open(id: String, path: &Path) -> Result<Survey, ServeError> {
        let bad = |problem: String| ServeError::Store {
            path: path.to_path_buf(),
            problem,
        };
        let root = path.canonicalize().map_err(|e| bad(e.to_string()))?;
        let store = crate::store::open::open_complete(&root).map_err(|e| bad(e.to_string()))?;
        let attrs = store.root_attributes().map_err(|e| bad(e.to_string()))?;
        let geometry = attrs.get(names::GEOMETRY).cloned().unwrap_or(Value::Null);
        let mut volumes = BTreeMap::new();
        let mut entries: Vec<_> = std::fs::read_dir(&root)
            .map_err(|e| bad(e.to_string()))?
            .flatten()
            .collect();
        entries.sort_by_key(|e| e.file_name());
        for entry in entries {
            let Some(name) = entry.file_name().to_str().map(str::to_string) else {
                continue;
            };
            let meta = entry.path().join("zarr.json");
            let is_volume = std::fs::read(&meta)
                .ok()
                .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
                .is_some_and(|m| m["node_type"] == "group" && m["attributes"]["levels"].is_u64());
            if is_volume && !names::is_staging(&name) {
                let volume = store.volume(&name).map_err(|e| bad(e.to_string()))?;
                volumes.insert(name, volume);
            }
        }
        let shape0 = volumes
            .get(names::AMPLITUDE)
            .or_else(|| volumes.values().next())
            .map(|v| v.levels()[0].shape)
            .ok_or_else(|| bad("it holds no volume".into()))?;
        let axes = survey_axes(&geometry, shape0);
        let version = content_version(&root);
        let mut statistics = BTreeMap::new();
        for n in volumes.keys() {
            let s = crate::store::ranges::stored_statistics(&store, n)
                .map_err(|e| bad(e.to_string()))?;
            statistics.insert(n.clone(), s.unwrap_or(Value::Null));
        }
        let mut survey = Survey {
            id,
            root,
            store,
            volumes,
            axes,
            info: Value::Null,
            statistics,
            version,
        };
        survey.info = survey.describe(&geometry);
        Ok(survey)
    }

    /// What caches of this survey's content are keyed by: its id and content version.
    pub fn key(&self) -> String {
        format!("{}@{}", self.id, self.version)
    }

    /// A volume by name, or 404 naming `field`.
    pub fn volume(&self, name: &str) -> Result<&Volume, ApiError> {
        self.volumes.get(name).ok_or_else(|| {
            ApiError::missing(
                "array",
                format!(
                    "no volume '{name}' in store '{}' (it has {})",
                    self.id,
                    self.volumes.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })
    }

    /// A level of `volume`, or 400 naming the level.
    pub fn level(&self, volume: &Volume, level: usize) -> Result<bricks::BrickGrid, ApiError> {
        volume.levels().get(level).copied().ok_or_else(|| {
            ApiError::bad(
                "level",
                format!(
                    "level {level}: '{}' has levels 0..{}",
                    volume.name(),
                    volume.levels().len() - 1
                ),
            )
        })
    }

    /// The store summary: geometry, axes, volumes with their levels, encodings, codecs,
    /// statistics and attributes.
    fn describe(&self, geometry: &Value) -> Value {
        let volumes: Vec<Value> = self
            .volumes
            .iter()
            .map(|(name, v)| {
                let levels: Vec<Value> = v
                    .levels()
                    .iter()
                    .enumerate()
                    .map(|(k, g)| json!({"level": k, "shape": g.shape, "bricks": g.bricks()}))
                    .collect();
                let mut attributes = v.attributes().clone();
                attributes.remove("produced_by");
                json!({
                    "name": name,
                    "brick": v.levels()[0].brick,
                    "levels": levels,
                    "encoding": v.attributes().get("encoding").cloned().unwrap_or(Value::Null),
                    "codec": v.codec(),
                    "statistics": self.statistics[name],
                    "occlusion": v.attributes().get(names::OCCLUSION).cloned().unwrap_or(Value::Null),
                    "state": v.attributes().get(names::STATE).cloned().unwrap_or(Value::Null),
                })
            })
            .collect();
        json!({
            "id": self.id,
            "name": self.root.file_name().map(|n| n.to_string_lossy().into_owned()),
            "state": self.store.state().unwrap_or_default(),
            "version": self.version,
            "axes": self.axes,
            "geometry": geometry,
            "volumes": volumes,
        })
    }

    /// Level `level` of `volume` read through the shared cache, failing once `cancel` is set.
    pub fn with_source<R>(
        &self,
        catalog: &Catalog,
        volume: &Volume,
        level: usize,
        cancel: &Cancel,
        f: impl FnOnce(&dyn bricks::BrickSource) -> R,
    ) -> R {
        let source: LevelSource<'_> = volume.level(level);
        let cached = CachedSource {
            source: &source,
            cache: &catalog.cache,
            array: format!("{}/{}", self.key(), volume.name()).into(),
            level,
        };
        f(&Cancellable {
            source: &cached,
            cancel,
        })
    }
}

/// A hash of every file's path, size and modification time under `root` (FNV-1a, hex).
fn content_version(root: &Path) -> String {
    let mut files = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let path = entry.path();
            // A writer's lock comes and goes without changing what is stored.
            if bricks::lock::volume_of(&entry.file_name().to_string_lossy()).is_some() {
                continue;
            }
            match entry.metadata() {
                Ok(m) if m.is_dir() => stack.push(path),
                Ok(m) => {
                    let modified = m
                        .modified()
                        .ok()
                        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                        .map_or(0, |d| d.as_nanos());
                    files.push(format!("{}:{}:{modified}", path.display(), m.len()));
                }
                Err(_) => {}
            }
        }
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in files.join("\n").bytes() {
        h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Most memoised results kept (histograms and spectra are a few hundred KiB at most).
const MEMO_ENTRIES: usize = 64;

/// The served stores and what they share.
pub struct Catalog {
    slots: Vec<Slot>,
    pub cache: BrickCache,
    memo: Mutex<HashMap<String, Arc<Value>>>,
}

/// A served store: its id, where it is, and what it holds now (reopened when a job the
/// server ran changed it; requests in flight keep the survey they started with).
struct Slot {
    id: String,
    path: PathBuf,
    current: RwLock<Arc<Survey>>,
}

impl Catalog {
    /// Opens each store; ids are their file stems, made unique with `-2`, `-3`, ….
    pub fn open(paths: &[PathBuf], cache_bytes: usize) -> Result<Catalog, ServeError> {
        if paths.is_empty() {
            return Err(ServeError::NoStores);
        }
        let mut slots: Vec<Slot> = Vec::new();
        for path in paths {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "store".into());
            let stem: String = stem
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let mut id = stem.clone();
            let mut n = 1;
            while slots.iter().any(|s| s.id == id) {
                n += 1;
                id = format!("{stem}-{n}");
            }
            let survey = Arc::new(Survey::open(id.clone(), path)?);
            slots.push(Slot {
                id,
                path: path.clone(),
                current: RwLock::new(survey),
            });
        }
        Ok(Catalog {
            slots,
            cache: BrickCache::new(cache_bytes),
            memo: Mutex::new(HashMap::new()),
        })
    }

    /// The served stores' ids, in the order given.
    pub fn ids(&self) -> Vec<String> {
        self.slots.iter().map(|s| s.id.clone()).collect()
    }

    /// Every survey as it is now.
    pub fn surveys(&self) -> Vec<Arc<Survey>> {
        self.slots.iter().map(Slot::get).collect()
    }

    /// A survey by id, or 404.
    pub fn survey(&self, id: &str) -> Result<Arc<Survey>, ApiError> {
        self.slots
            .iter()
            .find(|s| s.id == id)
            .map(Slot::get)
            .ok_or_else(|| {
                ApiError::missing(
                    "store",
                    format!("no store '{id}' (served: {})", self.ids().join(", ")),
                )
            })
    }

    /// Reopens store `id` from disk (after a job changed it). Cached bricks and results are
    /// keyed by the survey's content version, so nothing of the old content is served again.
    pub fn reload(&self, id: &str) -> Result<Arc<Survey>, ServeError> {
        let slot = self
            .slots
            .iter()
            .find(|s| s.id == id)
            .ok_or_else(|| ServeError::Store {
                path: id.into(),
                problem: "not a store this server serves".into(),
            })?;
        let survey = Arc::new(Survey::open(id.to_string(), &slot.path)?);
        *slot.current.write().unwrap_or_else(|p| p.into_inner()) = survey.clone();
        Ok(survey)
    }

    /// The memoised result under `key`, computing it with `compute` when absent.
    pub fn memo(
        &self,
        key: String,
        compute: impl FnOnce() -> Result<Value, ApiError>,
    ) -> Result<Arc<Value>, ApiError> {
        let lock = |m: &Mutex<HashMap<String, Arc<Value>>>| {
            m.lock()
                .unwrap_or_else(|p| p.into_inner())
                .get(&key)
                .cloned()
        };
        if let Some(v) = lock(&self.memo) {
            return Ok(v);
        }
        let value = Arc::new(compute()?);
        let mut memo = self.memo.lock().unwrap_or_else(|p| p.into_inner());
        if memo.len() >= MEMO_ENTRIES {
            if let Some(k) = memo.keys().next().cloned() {
                memo.remove(&k);
            }
        }
        memo.insert(key, value.clone());
        Ok(value)
    }
}

impl Slot {
    fn get(&self) -> Arc<Survey> {
        self.current
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}
