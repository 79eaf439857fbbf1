//! `seisocc check STORE`: every checksum of a store verified — each metadata document's
//! ([`bricks::seal`]), every brick of every level of every volume and its stored faces (shard
//! index and frame, crc32c, decoded), every chunk of every plain array — and, with `reseal`, an intended edit of
//! metadata (by zarr-python, say) recorded with its new checksum, and a store of the older
//! format (documents without checksums) given them.

use std::path::{Path, PathBuf};

use bricks::seal;
use bricks::{BrickError, Store};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;

/// What a check found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CheckReport {
    pub store: PathBuf,
    /// Metadata documents verified.
    pub documents: usize,
    /// Documents given a new checksum (`--reseal`), as paths inside the store.
    pub resealed: Vec<String>,
    /// Volumes whose bricks were read.
    pub volumes: Vec<String>,
    /// Bricks read and verified (stored ones; absent bricks are all invalid voxels).
    pub bricks: u64,
    /// Bricks' stored faces read and verified (`VOLUME/brick_faces/K`).
    pub faces: u64,
    /// Chunks of plain arrays decoded and verified.
    pub chunks: u64,
    /// Everything that failed, each naming the file, array, level or brick.
    pub problems: Vec<String>,
}

impl CheckReport {
    pub fn render(&self) -> String {
        let mut out = format!(
            "{}: {} metadata documents, {} bricks ({} with stored faces) of {} volume(s) ({}), \
             {} plain-array chunks\n",
            self.store.display(),
            self.documents,
            self.bricks,
            self.faces,
            self.volumes.len(),
            self.volumes.join(", "),
            self.chunks
        );
        for r in &self.resealed {
            out += &format!("resealed: {r}\n");
        }
        if self.problems.is_empty() {
            out += "every checksum holds\n";
        }
        for p in &self.problems {
            out += &format!("corrupt: {p}\n");
        }
        out
    }
}

/// The voxels of the bricks `check` will read (for a progress bar); 0 where the store cannot
/// be opened.
pub fn voxel_count(path: &Path) -> u64 {
    let Ok(store) = Store::open_any(path) else {
        return 0;
    };
    volume_names(path)
        .iter()
        .filter_map(|n| store.volume(n).ok())
        .map(|v| {
            v.levels()
                .iter()
                .map(|g| (g.bricks().iter().product::<usize>() * g.brick.pow(3)) as u64)
                .sum::<u64>()
        })
        .sum()
}

/// Checks the store at `path` (complete or not). `progress` is told of each brick's voxels
/// as it is read.
pub fn check(
    path: &Path,
    reseal: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<CheckReport, BrickError> {
    let root = path.join("zarr.json");
    let root_bytes = std::fs::read(&root).map_err(bricks::FileError::at(&root, "cannot read"))?;
    let required = seal::requires_checksums(&root_bytes);
    let mut report = CheckReport {
        store: path.to_path_buf(),
        ..Default::default()
    };
    let mut plain = Vec::new();
    for file in documents(path) {
        let rel = relative(path, &file);
        report.documents += 1;
        let bytes = match std::fs::read(&file) {
            Ok(b) => b,
            Err(e) => {
                report.problems.push(format!("{rel}: cannot read: {e}"));
                continue;
            }
        };
        // A reseal gives a checksum to every document, an older store's included.
        match seal::verify(&bytes, required || reseal) {
            Ok(()) => {}
            Err(_) if reseal && seal::reseal(&file)? => report.resealed.push(rel.clone()),
            Err(problem) => report.problems.push(format!("{rel}: {problem}")),
        }
        let node = rel.trim_end_matches("zarr.json").trim_end_matches('/');
        if is_plain_array(&bytes, node) {
            plain.push(format!("/{node}"));
        }
    }
    // Every document sealed: the store is of the current format (the root last, so that a
    // reseal that stops on the way leaves a store of the format it had).
    if reseal && report.problems.is_empty() && seal::raise_format(&root)? {
        report.resealed.push("zarr.json (format version)".into());
    }
    let store = match Store::open_any(path) {
        Ok(s) => s,
        Err(e) => {
            report.problems.push(e.to_string());
            return Ok(report);
        }
    };
    for name in volume_names(path) {
        let volume = match store.volume(&name) {
            Ok(v) => v,
            Err(e) => {
                report.problems.push(e.to_string());
                continue;
            }
        };
        for (k, grid) in volume.levels().iter().enumerate() {
            let [a, b, c] = grid.bricks();
            let found: Vec<_> = (0..a * b * c)
                .into_par_iter()
                .map(|n| {
                    let index = [n / (b * c), n / c % b, n % c];
                    progress(grid.brick.pow(3) as u64);
                    let brick = volume.read_brick(k, index).map(|o| o.is_some() as u64);
                    let faces = match volume.has_faces(k) {
                        true => volume.read_faces(k, index).map(|o| o.is_some() as u64),
                        false => Ok(0),
                    };
                    (brick, faces)
                })
                .collect();
            for (brick, faces) in found {
                match brick {
                    Ok(n) => report.bricks += n,
                    Err(e) => report.problems.push(e.to_string()),
                }
                match faces {
                    Ok(n) => report.faces += n,
                    Err(e) => report.problems.push(e.to_string()),
                }
            }
        }
        report.volumes.push(name);
    }
    for array in plain {
        match store.verify_plain(&array) {
            Ok(n) => report.chunks += n,
            Err(e) => report.problems.push(e.to_string()),
        }
    }
    Ok(report)
}

/// Every `zarr.json` under the store, in path order, leaving out hidden folders (staging
/// volumes, locks, volumes set aside) and temporary files.
fn documents(path: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![path.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            let p = e.path();
            if name.starts_with('.') {
                continue;
            }
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(p),
                Ok(_) if name == "zarr.json" => found.push(p),
                _ => {}
            }
        }
    }
    found.sort();
    found
}

/// The store's volumes: groups at its top whose attributes give their levels.
fn volume_names(path: &Path) -> Vec<String> {
    let mut names: Vec<String> = documents(path)
        .iter()
        .filter_map(|f| {
            let rel = relative(path, f);
            let name = rel.strip_suffix("/zarr.json")?;
            let meta: Value = serde_json::from_slice(&std::fs::read(f).ok()?).ok()?;
            (!name.contains('/')
                && meta["node_type"] == "group"
                && meta["attributes"]["levels"].is_u64())
            .then(|| name.to_string())
        })
        .collect();
    names.sort();
    names
}

/// Whether the document at `node` is a plain array: an array that is not a volume's level
/// (`VOLUME/K`) nor its faces (`VOLUME/brick_faces/K`), which are read through the volume.
fn is_plain_array(bytes: &[u8], node: &str) -> bool {
    let Ok(meta) = serde_json::from_slice::<Value>(bytes) else {
        return false;
    };
    let through_volume = node.rsplit_once('/').is_some_and(|(parent, k)| {
        let faces = parent
            .split_once('/')
            .is_some_and(|(v, g)| !v.is_empty() && g == bricks::faces::FACES);
        (!parent.contains('/') || faces) && k.parse::<usize>().is_ok()
    });
    meta["node_type"] == "array" && !through_volume
}

fn relative(root: &Path, file: &Path) -> String {
    file.strip_prefix(root)
        .unwrap_or(file)
        .to_string_lossy()
        .into_owned()
}
