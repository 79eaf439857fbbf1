//! The store's hierarchy: a Zarr v3 group tree on the file system (zarrs), readable by
//! zarr-python and xarray. This file owns the groups, their attributes, the store's state and
//! the level arrays' metadata; plain arrays are in `plain.rs`, a volume's write path in
//! `write.rs` and its verified reads in `read.rs`.
//!
//! Layout of `NAME.zarr`:
//! - `/` group; its attributes carry what the writer records (geometry, source, …) and the
//!   state under `bricks.state`: `"writing"` until [`Store::mark_complete`] has synced every file
//!   and written `"complete"` last. [`Store::open`] refuses anything else.
//! - `/{volume}` group (for example `amplitude`), attributes: shape, brick size, levels, encoding.
//! - `/{volume}/{k}`: level k, an array of the volume's shape halved k times. Its chunks are
//!   *shards*, one per column of bricks (brick × brick × all samples), holding bricks of brick³
//!   as inner chunks: bytes → (`numcodecs.shuffle`) → zstd → crc32c ([`crate::codec`]), with a
//!   crc32c-checked index. Bricks whose voxels are all invalid are not stored; neither is a
//!   shard of such bricks.
//! - anything else the writer adds with [`Store::write_plain`] (statistics, histograms, masks).
//!
//! Invalid voxels are NaN in f32 volumes (the canonical NaN: the fill value is compared bit for
//! bit) and `MIN` in quantised ones, whose values are `q · scale_factor + add_offset` (the CF
//! attributes, which xarray applies when it opens the array).

use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::{json, Map, Value};
use zarrs::array::codec::{BytesCodec, Crc32cCodec, ShardingCodecBuilder, ShardingIndexLocation};
use zarrs::array::{data_type, Array, ArrayBuilder};
use zarrs::group::{Group, GroupBuilder};

use crate::codec::{brick_bytes_codecs, brick_codec_of, nz, BrickCodec, CHUNK_KEY_SEPARATOR};
use crate::durable::{sync_file, sync_tree, tree_bytes};
use crate::error::{BrickError, FileError, Result};
use crate::faces;
use crate::fs::UnsyncedFilesystem;
use crate::grid::{valid_brick_size, BrickGrid};
use crate::quantise::Encoding;
use crate::versions::ShardIndexes;
use crate::volume::{queued_write_failed, Volume};

/// The name a volume is written under until it is complete and takes its own name's place
/// ([`Store::replace_volume`]).
pub fn staging_name(volume: &str) -> String {
    format!("{volume}.staging")
}

/// Whether `name` is a volume still being written under [`staging_name`]'s name.
pub fn is_staging_name(name: &str) -> bool {
    name.ends_with(".staging")
}

/// What to create.
#[derive(Clone, Debug)]
pub struct VolumeSpec {
    pub name: String,
    /// Level 0's grid.
    pub grid: BrickGrid,
    pub encoding: Encoding,
    /// The byte shuffle and zstd level of the bricks.
    pub codec: BrickCodec,
    /// Extra group attributes (what produced the volume, with which parameters).
    pub attributes: Map<String, Value>,
}

/// A Zarr v3 store on disk.
pub struct Store {
    pub(crate) path: PathBuf,
    pub(crate) zarr: Arc<UnsyncedFilesystem>,
}

impl Store {
    /// Reading `what` failed with `e`: an I/O error where `e` is a failed read of the disk's,
    /// else a format error.
    pub(crate) fn fail<E: std::fmt::Display + 'static>(&self, what: &str, e: E) -> BrickError {
        match FileError::read(&self.path, what, &e) {
            Some(io) => BrickError::Io(io),
            None if what.is_empty() => self.err(e),
            None => self.err(format!("{what}: {e}")),
        }
    }

    pub(crate) fn err(&self, problem: impl std::fmt::Display) -> BrickError {
        BrickError::Format {
            path: self.path.clone(),
            problem: problem.to_string(),
        }
    }

    fn at(path: &Path) -> Result<Store> {
        // Keep zarr.json files to what the specification defines (no `_zarrs` attribute).
        zarrs::config::global_config_mut().set_include_zarrs_metadata(false);
        let zarr = UnsyncedFilesystem::new(path).map_err(|e| BrickError::Format {
            path: path.to_path_buf(),
            problem: format!("cannot open the store: {e}"),
        })?;
        // The root's own checksum is verified when it is read; a flip in its format version
        // that lowers it fails that check.
        if let Ok(root) = std::fs::read(path.join("zarr.json")) {
            zarr.require_checksums(crate::seal::requires_checksums(&root));
        }
        Ok(Store {
            path: path.to_path_buf(),
            zarr: Arc::new(zarr),
        })
    }

    /// Creates a new, empty store (state `writing`); fails if `path` exists. The store appears
    /// whole: its folder and root metadata are made under a temporary name beside it, then
    /// renamed into place, so a creator killed on the way leaves no folder at `path`.
    pub fn create(path: &Path, attributes: Map<String, Value>) -> Result<Store> {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(FileError::at(parent, "cannot create"))?;
        }
        let exists = || BrickError::Request(format!("{} already exists", path.display()));
        if path.exists() {
            return Err(exists());
        }
        if let (Some(dir), Some(name)) = (path.parent(), path.file_name()) {
            // Best effort: what creators that were killed left beside it.
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            let _ = crate::durable::remove_stale_partials(dir, Some(name));
        }
        let temp = crate::durable::temp_path(path);
        if temp.exists() {
            std::fs::remove_dir_all(&temp).map_err(FileError::at(&temp, "cannot remove"))?;
        }
        std::fs::create_dir(&temp).map_err(FileError::at(&temp, "cannot create"))?;
        let made = (|| {
            let mut attrs = attributes;
            attrs.insert(
                "bricks".into(),
                json!({"format_version": crate::seal::FORMAT_VERSION, "state": "writing"}),
            );
            Store::at(&temp)?.write_root_attributes(attrs)?;
            sync_file(&temp.join("zarr.json"))
        })();
        // One creator wins a race for the same path: the others, and any other file there, find
        // it exists.
        let placed = made.and_then(|()| match rename_new(&temp, path) {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(exists()),
            r => r.map_err(|e| FileError::at(&temp, "cannot rename")(e).into()),
        });
        if let Err(e) = placed {
            let _ = std::fs::remove_dir_all(&temp);
            return Err(e);
        }
        Store::at(path)
    }

    /// Opens a finished store; an unfinished one is refused with `hint` (how to finish it).
    pub fn open(path: &Path, hint: &str) -> Result<Store> {
        let store = Store::open_any(path)?;
        match store.state()?.as_str() {
            "complete" => Ok(store),
            _ => Err(BrickError::Incomplete {
                path: path.to_path_buf(),
                hint: hint.to_string(),
            }),
        }
    }

    /// Opens a store whatever its state (for resuming a writer).
    pub fn open_any(path: &Path) -> Result<Store> {
        let root = path.join("zarr.json");
        if !crate::origin::ensure_local(&root).map_err(FileError::at(&root, "cannot fetch"))? {
            return Err(BrickError::Format {
                path: path.to_path_buf(),
                problem: "not a store (no zarr.json)".into(),
            });
        }
        Store::at(path)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `writing` or `complete`.
    pub fn state(&self) -> Result<String> {
        let attrs = self.root_attributes()?;
        Ok(attrs
            .get("bricks")
            .and_then(|b| b.get("state"))
            .and_then(Value::as_str)
            .unwrap_or("unknown")
            .to_string())
    }

    pub fn root_attributes(&self) -> Result<Map<String, Value>> {
        let g = Group::open(self.zarr.clone(), "/")
            .map_err(|e| self.fail("cannot read the root group", e))?;
        let mut attrs = g.attributes().clone();
        crate::seal::strip(&mut attrs);
        Ok(attrs)
    }

    /// The metadata document of the node at `path` (a group or array inside the store),
    /// verified against its checksum; `None` where there is no such node.
    pub fn metadata(&self, path: &str) -> Result<Option<Value>> {
        let rel = path.trim_matches('/');
        let key = if rel.is_empty() {
            "zarr.json".to_string()
        } else {
            format!("{rel}/zarr.json")
        };
        let file = self.path.join(&key);
        let store_key = zarrs::storage::StoreKey::new(key.clone())
            .map_err(|e| self.err(format!("{key}: {e}")))?;
        let Some(bytes) = self
            .zarr
            .metadata(&store_key)
            .map_err(|e| self.fail("", e))?
        else {
            return Ok(None);
        };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| BrickError::Format {
                path: file,
                problem: format!("not JSON: {e}"),
            })
    }

    /// Replaces the root group's attributes (the `bricks` entry is kept).
    pub fn set_root_attributes(&self, mut attrs: Map<String, Value>) -> Result<()> {
        let old = self.root_attributes()?;
        if let Some(b) = old.get("bricks") {
            attrs.insert("bricks".into(), b.clone());
        }
        self.write_root_attributes(attrs)
    }

    fn write_root_attributes(&self, attrs: Map<String, Value>) -> Result<()> {
        let g = GroupBuilder::new()
            .attributes(attrs)
            .build(self.zarr.clone(), "/")
            .map_err(|e| self.fail("", e))?;
        g.store_metadata()
            .map_err(|e| FileError::write(&self.path, "the root group", e).into())
    }

    /// Syncs every file of the store to disk, then records the state `complete` (synced too).
    pub fn mark_complete(&self) -> Result<()> {
        self.flush()?;
        sync_tree(&self.path)?;
        let mut attrs = self.root_attributes()?;
        // A store keeps the format it was created with (an older one's documents have no
        // checksums to require).
        let version = attrs
            .get("bricks")
            .and_then(|b| b.get("format_version"))
            .and_then(Value::as_u64)
            .unwrap_or(1);
        attrs.insert(
            "bricks".into(),
            json!({"format_version": version, "state": "complete"}),
        );
        self.write_root_attributes(attrs)?;
        sync_file(&self.path.join("zarr.json"))?;
        sync_file(&self.path)
    }

    /// Syncs volume `name`'s files to disk (and its folder): what a stage does before it
    /// records the volume complete, without re-syncing the rest of the store.
    pub fn sync_volume(&self, name: &str) -> Result<()> {
        self.flush()?;
        let dir = self.path.join(name);
        sync_tree(&dir)?;
        sync_file(&dir)
    }

    /// Creates a volume: its group and one array per level.
    pub fn create_volume(&self, spec: &VolumeSpec) -> Result<Volume> {
        if !valid_brick_size(spec.grid.brick) {
            return Err(BrickError::Request(format!(
                "brick size {} is not a power of two from 16 to 256",
                spec.grid.brick
            )));
        }
        let levels = spec.grid.levels();
        let mut attrs = spec.attributes.clone();
        attrs.insert("shape".into(), json!(spec.grid.shape));
        attrs.insert("brick".into(), json!(spec.grid.brick));
        attrs.insert("levels".into(), json!(levels.len()));
        attrs.insert("encoding".into(), spec.encoding.describe());
        // The levels first, the group last: a volume whose writer was killed on the way does not
        // exist (`exists`, `volume`), and creating it again overwrites what there was.
        for (k, grid) in levels.iter().enumerate() {
            let array = self
                .level_builder(spec, grid, k)
                .build(self.zarr.clone(), &format!("/{}/{k}", spec.name))
                .map_err(|e| self.fail("", e))?;
            array
                .store_metadata()
                .map_err(|e| FileError::write(&self.path, format!("{}/{k}", spec.name), e))?;
            let path = faces::faces_path(&spec.name, k);
            self.faces_builder(spec, grid, k)
                .build(self.zarr.clone(), &path)
                .map_err(|e| self.fail("", e))?
                .store_metadata()
                .map_err(|e| FileError::write(&self.path, &path, e))?;
        }
        let faces_group = format!("/{}/{}", spec.name, faces::FACES);
        GroupBuilder::new()
            .build(self.zarr.clone(), &faces_group)
            .map_err(|e| self.fail("", e))?
            .store_metadata()
            .map_err(|e| FileError::write(&self.path, &faces_group, e))?;
        let g = GroupBuilder::new()
            .attributes(attrs)
            .build(self.zarr.clone(), &format!("/{}", spec.name))
            .map_err(|e| self.fail("", e))?;
        g.store_metadata()
            .map_err(|e| FileError::write(&self.path, &spec.name, e))?;
        self.volume(&spec.name)
    }

    /// Level k's array. Dimension names are `inline`, `crossline`, `sample` at level 0 and
    /// `inline_k`… at coarser levels, so xarray can open a volume's group with every level as a
    /// variable of its own shape.
    fn level_builder(&self, spec: &VolumeSpec, grid: &BrickGrid, k: usize) -> ArrayBuilder {
        let b = grid.brick as u64;
        let depth = grid.shape[2].div_ceil(grid.brick) as u64 * b;
        let names = ["inline", "crossline", "sample"].map(|n| level_name(n, k));
        sharded_builder(
            spec.encoding,
            spec.codec,
            (grid.shape.map(|n| n as u64), [b, b, depth], [b, b, b]),
            (names, grid.brick, Map::new()),
        )
    }

    /// Level k's faces ([`crate::faces`]): per brick, its three lower planes, `3·brick²`
    /// values as one inner chunk, a column's bricks one shard, encoded as the level's bricks.
    fn faces_builder(&self, spec: &VolumeSpec, grid: &BrickGrid, k: usize) -> ArrayBuilder {
        let [bi, bj, bk] = grid.bricks().map(|n| n as u64);
        let face = faces::face_values(grid.brick) as u64;
        let names = ["brick_inline", "brick_crossline", "face_value"].map(|n| level_name(n, k));
        let mut attrs = Map::new();
        attrs.insert("faces".into(), json!(faces::LAYOUT));
        sharded_builder(
            spec.encoding,
            spec.codec,
            ([bi, bj, bk * face], [1, 1, bk * face], [1, 1, face]),
            (names, grid.brick, attrs),
        )
    }

    /// Replaces volume `name`'s group attributes (what produced it, its state), keeping the
    /// layout entries (shape, brick, levels, encoding).
    pub fn set_volume_attributes(&self, name: &str, mut attrs: Map<String, Value>) -> Result<()> {
        let g = Group::open(self.zarr.clone(), &format!("/{name}"))
            .map_err(|e| self.fail(&format!("no volume '{name}'"), e))?;
        for key in ["shape", "brick", "levels", "encoding"] {
            if let Some(v) = g.attributes().get(key) {
                attrs.insert(key.into(), v.clone());
            }
        }
        GroupBuilder::new()
            .attributes(attrs)
            .build(self.zarr.clone(), &format!("/{name}"))
            .map_err(|e| self.fail("", e))?
            .store_metadata()
            .map_err(|e| FileError::write(&self.path, format!("volume '{name}'"), e).into())
    }

    /// Takes the writer's lock of volume `name` (held until the guard drops): refused while
    /// another process writes it, or when a killed writer left it, unless `break_stale`
    /// ([`crate::lock`]).
    pub fn lock_volume(&self, name: &str, break_stale: bool) -> Result<crate::lock::WriteLock> {
        check_name(name)?;
        crate::lock::acquire(&self.path, name, break_stale)
    }

    /// Deletes volume `name` (its group and every level) from disk.
    pub fn remove_volume(&self, name: &str) -> Result<()> {
        check_name(name)?;
        let dir = self.path.join(name);
        std::fs::remove_dir_all(&dir)
            .map_err(FileError::at(&dir, "cannot remove"))
            .map_err(BrickError::from)
    }

    /// Puts volume `from` (complete, synced) in the place of volume `to`, which may exist:
    /// the two folders are swapped in one step (`renameat2`'s `RENAME_EXCHANGE`), the old one
    /// moved to a hidden folder and deleted, and the store's folder synced. Readers see the old
    /// volume or the new one, never neither. Where the file system cannot swap, `to` is moved
    /// aside first: a crash between the two renames then leaves `to` absent and both folders on
    /// disk, nothing half-written.
    pub fn replace_volume(&self, from: &str, to: &str) -> Result<()> {
        for name in [from, to] {
            check_name(name)?;
        }
        let (src, dst) = (self.path.join(from), self.path.join(to));
        let aside = self.path.join(format!(".{to}.replaced"));
        if aside.exists() {
            std::fs::remove_dir_all(&aside).map_err(FileError::at(&aside, "cannot remove"))?;
        }
        if dst.exists() && exchange(&src, &dst).is_ok() {
            // `from` now holds the old volume.
            std::fs::rename(&src, &aside).map_err(FileError::at(&src, "cannot move aside"))?;
        } else {
            if dst.exists() {
                std::fs::rename(&dst, &aside).map_err(FileError::at(&dst, "cannot move aside"))?;
            }
            std::fs::rename(&src, &dst).map_err(FileError::at(&src, "cannot rename"))?;
        }
        sync_file(&self.path)?;
        if aside.exists() {
            std::fs::remove_dir_all(&aside).map_err(FileError::at(&aside, "cannot remove"))?;
        }
        Ok(())
    }

    /// Why volume `name` cannot be opened: absent, or still under its staging name, being
    /// written or left so by a writer that was stopped (then how to go on).
    fn missing(&self, name: &str, e: impl std::fmt::Display) -> String {
        if crate::origin::ensure_local(&self.path.join(name).join("zarr.json")).unwrap_or(false) {
            // There, but unreadable (corrupt, say).
            return format!("volume '{name}': {e}");
        }
        let staging = staging_name(name);
        if !self.path.join(&staging).is_dir() {
            return format!("no volume '{name}': {e}");
        }
        let writing = crate::lock::list(&self.path)
            .iter()
            .any(|f| f.volume == name && f.running != Some(false));
        if writing {
            format!("volume '{name}' is being computed (under '{staging}'): wait for its writer to finish")
        } else {
            format!(
                "volume '{name}' is not finished: the run computing it was stopped (its work so far \
                 is in '{staging}'); run the same command again with --resume to continue it, or \
                 without --resume to start over"
            )
        }
    }

    /// Opens volume `name`.
    pub fn volume(&self, name: &str) -> Result<Volume> {
        let g =
            Group::open(self.zarr.clone(), &format!("/{name}")).map_err(
                |e| match FileError::read(&self.path, format!("volume '{name}'"), &e) {
                    Some(io) => BrickError::Io(io),
                    None => self.err(self.missing(name, e)),
                },
            )?;
        let a = g.attributes();
        let shape: Vec<usize> = a
            .get("shape")
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .ok_or_else(|| self.err(format!("volume '{name}' has no shape")))?;
        let brick = a
            .get("brick")
            .and_then(Value::as_u64)
            .ok_or_else(|| self.err(format!("volume '{name}' has no brick size")))?
            as usize;
        let encoding = a
            .get("encoding")
            .and_then(Encoding::parse)
            .ok_or_else(|| self.err(format!("volume '{name}' has an unknown encoding")))?;
        if shape.len() != 3 || !valid_brick_size(brick) {
            return Err(self.err(format!("volume '{name}': shape {shape:?}, brick {brick}")));
        }
        let levels = BrickGrid::new([shape[0], shape[1], shape[2]], brick).levels();
        let mut arrays = Vec::new();
        for k in 0..levels.len() {
            let array = Array::open(self.zarr.clone(), &format!("/{name}/{k}"))
                .map_err(|e| self.fail(&format!("volume '{name}' level {k}"), e))?;
            arrays.push(array);
        }
        // Stores written before faces were stored have none: readers decode neighbours.
        let mut faces = Vec::new();
        for k in 0..levels.len() {
            let path = faces::faces_path(name, k);
            faces.push(match self.exists(&path) {
                true => Some(
                    Array::open(self.zarr.clone(), &path)
                        .map_err(|e| self.fail(&format!("volume '{name}' faces {k}"), e))?,
                ),
                false => None,
            });
        }
        let indexes = arrays.iter().map(|_| ShardIndexes::default()).collect();
        let face_indexes = arrays.iter().map(|_| ShardIndexes::default()).collect();
        let codec = arrays.first().map_or(
            BrickCodec {
                shuffle: false,
                zstd_level: 1,
            },
            brick_codec_of,
        );
        Ok(Volume {
            path: self.path.clone(),
            name: name.into(),
            levels,
            storage: self.zarr.clone(),
            codec,
            arrays,
            indexes,
            faces,
            face_indexes,
            encoding,
            attributes: {
                let mut a = a.clone();
                crate::seal::strip(&mut a);
                a
            },
        })
    }

    /// Whether a node (group or array) exists at `path`.
    pub fn exists(&self, path: &str) -> bool {
        let doc = self
            .path
            .join(path.trim_start_matches('/'))
            .join("zarr.json");
        crate::origin::ensure_local(&doc).unwrap_or(false)
    }

    /// Bytes of every file under the store.
    pub fn bytes_on_disk(&self) -> u64 {
        let _ = self.flush();
        tree_bytes(&self.path)
    }

    /// Waits until every write queued on this store is done (see [`Volume::write_shard`]);
    /// returns the first error among them.
    pub fn flush(&self) -> Result<()> {
        self.zarr
            .wait()
            .map_err(|e| queued_write_failed(&self.path, e))
    }
}

/// Dimension `name` of level k: `name` at level 0, `name_k` at coarser ones.
fn level_name(name: &str, k: usize) -> String {
    if k == 0 {
        name.to_string()
    } else {
        format!("{name}_{k}")
    }
}

/// A sharded array of the volume's encoding and brick codec: (array, shard, inner chunk)
/// shapes, dimension names, brick size and further attributes.
fn sharded_builder(
    encoding: Encoding,
    codec: BrickCodec,
    (shape, shard, inner): ([u64; 3], [u64; 3], [u64; 3]),
    (names, brick, extra): ([String; 3], usize, Map<String, Value>),
) -> ArrayBuilder {
    let (dtype, mut attrs) = match encoding {
        Encoding::F32 => (data_type::float32(), Map::new()),
        Encoding::I16 { scale, offset } | Encoding::I8 { scale, offset } => {
            let t = if matches!(encoding, Encoding::I16 { .. }) {
                data_type::int16()
            } else {
                data_type::int8()
            };
            let mut m = Map::new();
            m.insert("scale_factor".into(), json!(scale));
            m.insert("add_offset".into(), json!(offset));
            // xarray masks the invalid code only through this CF attribute.
            let invalid = if matches!(encoding, Encoding::I16 { .. }) {
                i16::MIN as i64
            } else {
                i8::MIN as i64
            };
            m.insert("_FillValue".into(), json!(invalid));
            (t, m)
        }
    };
    attrs.insert("brick".into(), json!(brick));
    attrs.extend(extra);
    let inner = inner.map(|n| n as usize);
    let sharding = ShardingCodecBuilder::new(nz(inner), &dtype)
        .array_to_bytes_codec(Arc::new(BytesCodec::little()))
        .bytes_to_bytes_codecs(brick_bytes_codecs(codec, encoding.element_size()))
        .index_array_to_bytes_codec(Arc::new(BytesCodec::little()))
        .index_bytes_to_bytes_codecs(vec![Arc::new(Crc32cCodec::new())])
        .index_location(ShardingIndexLocation::End)
        .build_arc();
    let mut builder = match encoding {
        Encoding::F32 => ArrayBuilder::new(shape.to_vec(), shard.to_vec(), dtype, f32::NAN),
        Encoding::I16 { .. } => ArrayBuilder::new(shape.to_vec(), shard.to_vec(), dtype, i16::MIN),
        Encoding::I8 { .. } => ArrayBuilder::new(shape.to_vec(), shard.to_vec(), dtype, i8::MIN),
    };
    builder
        .array_to_bytes_codec(sharding)
        .chunk_key_encoding_default_separator(CHUNK_KEY_SEPARATOR)
        .dimension_names(Some(names))
        .attributes(attrs);
    builder
}

/// A volume's name: one path component, not hidden (staging, lock and aside names are).
fn check_name(name: &str) -> Result<()> {
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(BrickError::Request(format!(
            "'{name}' is not a volume name"
        )));
    }
    Ok(())
}

/// Swaps two paths in one step (Linux's `renameat2` with `RENAME_EXCHANGE`).
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    renameat2(a, b, RENAME_EXCHANGE)
}

/// Renames `a` to `b`, failing with `AlreadyExists` when `b` exists (`RENAME_NOREPLACE` where
/// the file system has it; else a check, then a rename that fails on a non-empty folder).
fn rename_new(a: &Path, b: &Path) -> std::io::Result<()> {
    match renameat2(a, b, RENAME_NOREPLACE) {
        Err(e)
            if matches!(e.raw_os_error(), Some(EINVAL | ENOSYS))
                || e.kind() == ErrorKind::Unsupported =>
        {
            if b.exists() {
                return Err(ErrorKind::AlreadyExists.into());
            }
            std::fs::rename(a, b)
        }
        r => r,
    }
}

#[cfg(target_os = "linux")]
use libc::{EINVAL, ENOSYS, RENAME_EXCHANGE, RENAME_NOREPLACE};
#[cfg(not(target_os = "linux"))]
const EINVAL: i32 = 22;
#[cfg(not(target_os = "linux"))]
const ENOSYS: i32 = 38;
#[cfg(not(target_os = "linux"))]
const RENAME_EXCHANGE: u32 = 2;
#[cfg(not(target_os = "linux"))]
const RENAME_NOREPLACE: u32 = 1;

#[cfg(target_os = "linux")]
fn renameat2(a: &Path, b: &Path, flags: u32) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::from(ErrorKind::InvalidInput))
    };
    let (a, b) = (c(a)?, c(b)?);
    // SAFETY: both are NUL-terminated paths that outlive the call.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            flags,
        )
    };
    match r {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}

#[cfg(not(target_os = "linux"))]
fn renameat2(_: &Path, _: &Path, _: u32) -> std::io::Result<()> {
    Err(ErrorKind::Unsupported.into())
}
