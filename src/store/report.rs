//! The report behind `seisocc info STORE.zarr`: what a brick store holds.
//!
//! The geometry comes out under the same keys as for a SEG-Y file (`inlines`, `crosslines`,
//! `samples`, `traces`, `missing_traces`, `sorting`), so that scripts read both alike.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use serde_json::Value;

use bricks::BrickError;

use super::names::{self, AMPLITUDE};

/// One level of a volume.
#[derive(Clone, Debug, Serialize)]
pub struct LevelReport {
    pub level: usize,
    pub shape: [usize; 3],
    pub bricks: usize,
    pub bricks_stored: usize,
    pub bricks_empty: usize,
}

/// One volume (array) of the store.
#[derive(Clone, Debug, Serialize)]
pub struct VolumeReport {
    pub name: String,
    pub brick: usize,
    pub encoding: Value,
    /// The bricks' byte shuffle and zstd level.
    pub codec: bricks::BrickCodec,
    pub levels: Vec<LevelReport>,
    pub statistics: Value,
}

/// Everything `info` says about a store.
#[derive(Clone, Debug, Serialize)]
pub struct StoreReport {
    pub path: String,
    pub state: String,
    pub bytes_on_disk: u64,
    /// Uncompressed f32 bytes of every level over bytes on disk.
    pub compression_ratio: f64,
    pub arrays: Vec<VolumeReport>,
    pub source: Value,
    pub inlines: Value,
    pub crosslines: Value,
    pub samples: Value,
    pub traces: Value,
    pub missing_traces: Value,
    pub sorting: Value,
    pub corners: Value,
    /// Volumes being written, and stale locks left by writers that were killed.
    pub locks: Vec<LockReport>,
}

/// A volume's writer's lock (`bricks::lock`).
#[derive(Clone, Debug, Serialize)]
pub struct LockReport {
    pub volume: String,
    /// Who holds or held it ("PID … on host … (command), since …"); `None`: unreadable.
    pub owner: Option<String>,
    /// Whether that process still runs (`None`: another host, or no `/proc`).
    pub running: Option<bool>,
}

/// Whether `path` is a store (a directory with a Zarr root).
pub fn is_store(path: &Path) -> bool {
    path.is_dir() && path.join("zarr.json").exists()
}

pub fn store_report(path: &Path) -> Result<StoreReport, BrickError> {
    let store = super::open::open_complete(path)?;
    let attrs = store.root_attributes()?;
    let geometry = attrs.get(names::GEOMETRY).cloned().unwrap_or(Value::Null);
    let volume = store.volume(AMPLITUDE)?;
    let mut levels = Vec::new();
    let mut raw = 0u64;
    for (k, grid) in volume.levels().iter().enumerate() {
        let (_, stats, _) = store.read_plain::<f64>(&names::brick_stats(AMPLITUDE, k))?;
        let stored = stats.chunks(4).filter(|s| s[2] > 0.0).count();
        raw += grid.shape.iter().product::<usize>() as u64 * 4;
        levels.push(LevelReport {
            level: k,
            shape: grid.shape,
            bricks: grid.brick_count(),
            bricks_stored: stored,
            bricks_empty: grid.brick_count() - stored,
        });
    }
    let (_, _, histogram_attrs) = store.read_plain::<u64>(&names::histogram(AMPLITUDE))?;
    let bytes = store.bytes_on_disk();
    let g = |k: &str| geometry.get(k).cloned().unwrap_or(Value::Null);
    Ok(StoreReport {
        path: path.display().to_string(),
        state: store.state()?,
        bytes_on_disk: bytes,
        compression_ratio: raw as f64 / bytes.max(1) as f64,
        arrays: vec![VolumeReport {
            name: AMPLITUDE.into(),
            brick: volume.levels()[0].brick,
            encoding: volume
                .attributes()
                .get("encoding")
                .cloned()
                .unwrap_or(Value::Null),
            codec: volume.codec(),
            levels,
            statistics: histogram_attrs
                .get("statistics")
                .cloned()
                .unwrap_or(Value::Null),
        }],
        source: attrs
            .get("seisocc")
            .and_then(|s| s.get("source"))
            .cloned()
            .unwrap_or(Value::Null),
        inlines: g("inlines"),
        crosslines: g("crosslines"),
        samples: g("samples"),
        traces: g("traces"),
        missing_traces: g("missing_traces"),
        sorting: g("sorting"),
        corners: g("corners"),
        locks: bricks::lock::list(path)
            .into_iter()
            .map(|f| LockReport {
                volume: f.volume,
                owner: f.owner.map(|o| o.describe()),
                running: f.running,
            })
            .collect(),
    })
}

impl StoreReport {
    /// The report of a store whose objects take `bytes` (a remote store's, which its working
    /// copy holds only part of).
    pub fn set_size(&mut self, bytes: u64) {
        let raw = self.compression_ratio * self.bytes_on_disk.max(1) as f64;
        self.bytes_on_disk = bytes;
        self.compression_ratio = raw / bytes.max(1) as f64;
    }

    pub fn render(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}  (brick store, {}, {} bytes on disk, {:.2}× smaller than f32)",
            self.path, self.state, self.bytes_on_disk, self.compression_ratio
        );
        let _ = writeln!(
            s,
            "  source            {}",
            self.source
                .get("path")
                .and_then(Value::as_str)
                .unwrap_or("?")
        );
        let axis = |v: &Value| {
            format!(
                "{} .. {} step {} ({} lines)",
                v["first"], v["last"], v["step"], v["count"]
            )
        };
        let _ = writeln!(s, "  inlines           {}", axis(&self.inlines));
        let _ = writeln!(s, "  crosslines        {}", axis(&self.crosslines));
        let _ = writeln!(
            s,
            "  samples           {} × {} µs, first at {} ms",
            self.samples["count"], self.samples["interval_us"], self.samples["start"]
        );
        let _ = writeln!(
            s,
            "  traces            {} ({} missing)",
            self.traces, self.missing_traces
        );
        for a in &self.arrays {
            let _ = writeln!(
                s,
                "\nArray {} ({}, bricks of {}³, {}zstd level {})",
                a.name,
                a.encoding["type"].as_str().unwrap_or("?"),
                a.brick,
                if a.codec.shuffle {
                    "byte shuffle, "
                } else {
                    ""
                },
                a.codec.zstd_level
            );
            for l in &a.levels {
                let _ = writeln!(
                    s,
                    "  level {}  {:?}  {} bricks: {} stored, {} empty",
                    l.level, l.shape, l.bricks, l.bricks_stored, l.bricks_empty
                );
            }
            let st = &a.statistics;
            let _ = writeln!(
                s,
                "  min {}  max {}  mean {}  rms {}",
                st["min"], st["max"], st["mean"], st["rms"]
            );
        }
        for l in &self.locks {
            let line = match (&l.owner, l.running) {
                (None, _) => "has a lock file with an unreadable owner: its next writer takes it over with --break-lock".to_string(),
                (Some(o), Some(true)) => format!("is being written by {o}"),
                (Some(o), Some(false)) => format!("has a stale lock, left by {o}, which stopped without finishing: its next writer takes it over with --break-lock"),
                (Some(o), None) => format!("is locked by {o}, on another host (it may still run)"),
            };
            let _ = writeln!(s, "\nVolume {} {line}", l.volume);
        }
        s
    }
}
