//! The store: a Zarr v3 hierarchy on the file system (zarrs), readable by zarr-python and xarray.
//!
//! Layout of `NAME.zarr`:
//! - `/` group; its attributes carry what the writer records (geometry, source, …) and the
//!   state under `bricks.state`: `"writing"` until [`Store::mark_complete`] has synced every file
//!   and written `"complete"` last. [`Store::open`] refuses anything else.
//! - `/{volume}` group (for example `amplitude`), attributes: shape, brick size, levels, encoding.
//! - `/{volume}/{k}`: level k, an array of the volume's shape halved k times. Its chunks are
//!   *shards*, one per column of bricks (brick × brick × all samples), holding bricks of brick³
//!   as inner chunks: bytes → zstd → crc32c, with a crc32c-checked index. Bricks whose voxels are
//!   all invalid are not stored; neither is a shard of such bricks.
//! - anything else the writer adds with [`Store::write_plain`] (statistics, histograms, masks).
//!
//! Invalid voxels are NaN in f32 volumes (the canonical NaN: the fill value is compared bit for
//! bit) and `MIN` in quantised ones, whose values are `q · scale_factor + add_offset` (the CF
//! attributes, which xarray applies when it opens the array).

use std::cell::Cell;
use std::num::NonZeroU64;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::fs::UnsyncedFilesystem as FilesystemStore;
use ndarray::{s, Array3, ArrayView3};
use serde_json::{json, Map, Value};
use zarrs::array::builder::ArrayBuilderFillValue;
use zarrs::array::codec::{
    BytesCodec, Crc32cCodec, ShardingCodecBuilder, ShardingIndexLocation, ShuffleCodec, ZstdCodec,
};
use zarrs::array::{
    data_type, Array, ArrayBuilder, ArrayShardedReadableExt, ArrayShardedReadableExtCache,
    ArrayToBytesCodecTraits, BytesToBytesCodecTraits, ChunkKeySeparator, CodecChain, CodecOptions,
    DataType, Element, ElementOwned, FromArrayBytes,
};
use zarrs::group::{Group, GroupBuilder};
use zarrs::storage::byte_range::ByteRange;
use zarrs::storage::WritableStorageTraits;

use crate::error::{BrickError, Result};
use crate::grid::{valid_brick_size, BrickGrid, BrickIndex};
use crate::halo::BrickSource;
pub use crate::quantise::Encoding;
use crate::quantise::{dequantise, quantise_brick, QuantisationError, Quantised};
use crate::shard::{with_shard_encoder, BrickCodec, ShardElement, ShardEncoder};

/// A plain array to create: its node path, shape, chunk shape, dimension names, attributes.
pub struct PlainSpec<'a> {
    pub path: &'a str,
    pub shape: &'a [usize],
    pub chunks: &'a [usize],
    pub dims: &'a [&'a str],
    pub attrs: Map<String, Value>,
}

/// Element types of plain arrays.
pub trait PlainElement: Element + Copy + Into<ArrayBuilderFillValue> {
    fn data_type() -> DataType;
}

macro_rules! plain {
    ($($t:ty => $d:ident),*) => {$(
        impl PlainElement for $t {
            fn data_type() -> DataType {
                data_type::$d()
            }
        }
    )*};
}
plain!(f64 => float64, f32 => float32, u64 => uint64, u8 => uint8, i32 => int32);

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
    path: PathBuf,
    zarr: Arc<FilesystemStore>,
}

fn nz(v: [usize; 3]) -> Vec<NonZeroU64> {
    v.iter()
        .map(|&x| NonZeroU64::new(x as u64).expect("non-zero"))
        .collect()
}

impl Store {
    fn err(&self, problem: impl std::fmt::Display) -> BrickError {
        BrickError::Format {
            path: self.path.clone(),
            problem: problem.to_string(),
        }
    }

    fn at(path: &Path) -> Result<Store> {
        // Keep zarr.json files to what the specification defines (no `_zarrs` attribute).
        zarrs::config::global_config_mut().set_include_zarrs_metadata(false);
        let zarr = FilesystemStore::new(path).map_err(|e| BrickError::Format {
            path: path.to_path_buf(),
            problem: format!("cannot open the store: {e}"),
        })?;
        Ok(Store {
            path: path.to_path_buf(),
            zarr: Arc::new(zarr),
        })
    }

    /// Creates a new, empty store (state `writing`); fails if `path` exists.
    pub fn create(path: &Path, attributes: Map<String, Value>) -> Result<Store> {
        if path.exists() {
            return Err(BrickError::Request(format!(
                "{} already exists",
                path.display()
            )));
        }
        std::fs::create_dir_all(path).map_err(|e| BrickError::Io {
            path: path.to_path_buf(),
            action: "cannot create",
            source: e,
        })?;
        let store = Store::at(path)?;
        let mut attrs = attributes;
        attrs.insert(
            "bricks".into(),
            json!({"format_version": 1, "state": "writing"}),
        );
        store.write_root_attributes(attrs)?;
        Ok(store)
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
        if !path.join("zarr.json").exists() {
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
            .map_err(|e| self.err(format!("cannot read the root group: {e}")))?;
        Ok(g.attributes().clone())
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
            .map_err(|e| self.err(e))?;
        g.store_metadata()
            .map_err(|e| self.err(format!("cannot write the root group: {e}")))
    }

    /// Syncs every file of the store to disk, then records the state `complete` (synced too).
    pub fn mark_complete(&self) -> Result<()> {
        self.flush()?;
        sync_tree(&self.path)?;
        let mut attrs = self.root_attributes()?;
        attrs.insert(
            "bricks".into(),
            json!({"format_version": 1, "state": "complete"}),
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
        let g = GroupBuilder::new()
            .attributes(attrs)
            .build(self.zarr.clone(), &format!("/{}", spec.name))
            .map_err(|e| self.err(e))?;
        g.store_metadata().map_err(|e| self.err(e))?;
        for (k, grid) in levels.iter().enumerate() {
            let array = self
                .level_builder(spec, grid, k)
                .build(self.zarr.clone(), &format!("/{}/{k}", spec.name))
                .map_err(|e| self.err(e))?;
            array.store_metadata().map_err(|e| self.err(e))?;
        }
        self.volume(&spec.name)
    }

    /// Level k's array. Dimension names are `inline`, `crossline`, `sample` at level 0 and
    /// `inline_k`… at coarser levels, so xarray can open a volume's group with every level as a
    /// variable of its own shape.
    fn level_builder(&self, spec: &VolumeSpec, grid: &BrickGrid, k: usize) -> ArrayBuilder {
        let b = grid.brick;
        let depth = grid.shape[2].div_ceil(b) * b;
        let (dtype, mut builder_attrs) = match spec.encoding {
            Encoding::F32 => (data_type::float32(), Map::new()),
            Encoding::I16 { scale, offset } | Encoding::I8 { scale, offset } => {
                let t = if matches!(spec.encoding, Encoding::I16 { .. }) {
                    data_type::int16()
                } else {
                    data_type::int8()
                };
                let mut m = Map::new();
                m.insert("scale_factor".into(), json!(scale));
                m.insert("add_offset".into(), json!(offset));
                // xarray masks the invalid code only through this CF attribute.
                let invalid = if matches!(spec.encoding, Encoding::I16 { .. }) {
                    i16::MIN as i64
                } else {
                    i8::MIN as i64
                };
                m.insert("_FillValue".into(), json!(invalid));
                (t, m)
            }
        };
        builder_attrs.insert("brick".into(), json!(b));
        let sharding = ShardingCodecBuilder::new(nz([b, b, b]), &dtype)
            .array_to_bytes_codec(Arc::new(BytesCodec::little()))
            .bytes_to_bytes_codecs(brick_bytes_codecs(spec.codec, spec.encoding.element_size()))
            .index_array_to_bytes_codec(Arc::new(BytesCodec::little()))
            .index_bytes_to_bytes_codecs(vec![Arc::new(Crc32cCodec::new())])
            .index_location(ShardingIndexLocation::End)
            .build_arc();
        let shape: Vec<u64> = grid.shape.iter().map(|&n| n as u64).collect();
        let mut builder = match spec.encoding {
            Encoding::F32 => ArrayBuilder::new(
                shape,
                vec![b as u64, b as u64, depth as u64],
                dtype,
                f32::NAN,
            ),
            Encoding::I16 { .. } => ArrayBuilder::new(
                shape,
                vec![b as u64, b as u64, depth as u64],
                dtype,
                i16::MIN,
            ),
            Encoding::I8 { .. } => ArrayBuilder::new(
                shape,
                vec![b as u64, b as u64, depth as u64],
                dtype,
                i8::MIN,
            ),
        };
        let names: [String; 3] = if k == 0 {
            ["inline".into(), "crossline".into(), "sample".into()]
        } else {
            [
                format!("inline_{k}"),
                format!("crossline_{k}"),
                format!("sample_{k}"),
            ]
        };
        builder
            .array_to_bytes_codec(sharding)
            .chunk_key_encoding_default_separator(CHUNK_KEY_SEPARATOR)
            .dimension_names(Some(names))
            .attributes(builder_attrs);
        builder
    }

    /// Replaces volume `name`'s group attributes (what produced it, its state), keeping the
    /// layout entries (shape, brick, levels, encoding).
    pub fn set_volume_attributes(&self, name: &str, mut attrs: Map<String, Value>) -> Result<()> {
        let g = Group::open(self.zarr.clone(), &format!("/{name}"))
            .map_err(|e| self.err(format!("no volume '{name}': {e}")))?;
        for key in ["shape", "brick", "levels", "encoding"] {
            if let Some(v) = g.attributes().get(key) {
                attrs.insert(key.into(), v.clone());
            }
        }
        GroupBuilder::new()
            .attributes(attrs)
            .build(self.zarr.clone(), &format!("/{name}"))
            .map_err(|e| self.err(e))?
            .store_metadata()
            .map_err(|e| self.err(format!("cannot write volume '{name}': {e}")))
    }

    /// Deletes volume `name` (its group and every level) from disk.
    pub fn remove_volume(&self, name: &str) -> Result<()> {
        if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
            return Err(BrickError::Request(format!(
                "'{name}' is not a volume name"
            )));
        }
        let dir = self.path.join(name);
        std::fs::remove_dir_all(&dir).map_err(|e| BrickError::Io {
            path: dir,
            action: "cannot remove",
            source: e,
        })
    }

    /// Opens volume `name`.
    pub fn volume(&self, name: &str) -> Result<Volume> {
        let g = Group::open(self.zarr.clone(), &format!("/{name}"))
            .map_err(|e| self.err(format!("no volume '{name}': {e}")))?;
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
                .map_err(|e| self.err(format!("volume '{name}' level {k}: {e}")))?;
            arrays.push(array);
        }
        let caches = arrays
            .iter()
            .map(ArrayShardedReadableExtCache::new)
            .collect();
        let codec = arrays.first().map_or(
            BrickCodec {
                shuffle: false,
                zstd_level: 1,
            },
            brick_codec_of,
        );
        let brick_codecs = CodecChain::new(
            vec![],
            Arc::new(BytesCodec::little()),
            brick_bytes_codecs(codec, encoding.element_size()),
        );
        Ok(Volume {
            path: self.path.clone(),
            name: name.into(),
            levels,
            storage: self.zarr.clone(),
            codec,
            arrays,
            caches,
            encoding,
            attributes: a.clone(),
            brick_codecs,
        })
    }

    /// Creates a plain (unsharded) array with zstd and crc32c, creating any missing parent
    /// groups, and returns it to be written whole or chunk by chunk.
    pub fn create_plain<T: PlainElement>(
        &self,
        spec: &PlainSpec<'_>,
        fill: T,
    ) -> Result<PlainArray> {
        self.ensure_parent_groups(spec.path)?;
        let mut builder = ArrayBuilder::new(
            spec.shape.iter().map(|&n| n as u64).collect::<Vec<_>>(),
            spec.chunks
                .iter()
                .map(|&n| n.max(1) as u64)
                .collect::<Vec<_>>(),
            T::data_type(),
            fill,
        );
        builder
            .bytes_to_bytes_codecs(vec![
                Arc::new(ZstdCodec::new(PLAIN_ZSTD_LEVEL, false)),
                Arc::new(Crc32cCodec::new()),
            ])
            .chunk_key_encoding_default_separator(CHUNK_KEY_SEPARATOR)
            .dimension_names(Some(spec.dims.to_vec()))
            .attributes(spec.attrs.clone());
        let array = builder
            .build(self.zarr.clone(), spec.path)
            .map_err(|e| self.err(e))?;
        array.store_metadata().map_err(|e| self.err(e))?;
        Ok(PlainArray {
            path: self.path.clone(),
            array,
        })
    }

    /// Writes a whole plain array (statistics, histograms, masks).
    pub fn write_plain<T: PlainElement>(
        &self,
        spec: &PlainSpec<'_>,
        data: Vec<T>,
        fill: T,
    ) -> Result<()> {
        let a = self.create_plain(spec, fill)?;
        a.array
            .store_array_subset(&a.array.subset_all(), data)
            .map_err(|e| self.err(format!("{}: {e}", spec.path)))
    }

    /// Creates the groups above `path` that do not exist yet.
    fn ensure_parent_groups(&self, path: &str) -> Result<()> {
        let parts: Vec<&str> = path.trim_matches('/').split('/').collect();
        for n in 1..parts.len() {
            let group = format!("/{}", parts[..n].join("/"));
            if !self.exists(&group) {
                GroupBuilder::new()
                    .build(self.zarr.clone(), &group)
                    .map_err(|e| self.err(e))?
                    .store_metadata()
                    .map_err(|e| self.err(e))?;
            }
        }
        Ok(())
    }

    /// Reads a plain array: (shape, values in C order, attributes).
    pub fn read_plain<T: ElementOwned>(
        &self,
        path: &str,
    ) -> Result<(Vec<usize>, Vec<T>, Map<String, Value>)> {
        let array =
            Array::open(self.zarr.clone(), path).map_err(|e| self.err(format!("{path}: {e}")))?;
        let data: Vec<T> = array
            .retrieve_array_subset(&array.subset_all())
            .map_err(|e| self.err(format!("{path}: {e}")))?;
        Ok((
            array.shape().iter().map(|&n| n as usize).collect(),
            data,
            array.attributes().clone(),
        ))
    }

    /// Reads `start .. start + shape` of a plain array, in C order.
    pub fn read_plain_region<T: ElementOwned>(
        &self,
        path: &str,
        start: &[usize],
        shape: &[usize],
    ) -> Result<Vec<T>> {
        let array =
            Array::open(self.zarr.clone(), path).map_err(|e| self.err(format!("{path}: {e}")))?;
        let subset = zarrs::array::ArraySubset::new_with_start_shape(
            start.iter().map(|&n| n as u64).collect(),
            shape.iter().map(|&n| n as u64).collect(),
        )
        .map_err(|e| self.err(format!("{path}: {e}")))?;
        array
            .retrieve_array_subset(&subset)
            .map_err(|e| self.err(format!("{path}: {e}")))
    }

    /// Whether a node (group or array) exists at `path`.
    pub fn exists(&self, path: &str) -> bool {
        self.path
            .join(path.trim_start_matches('/'))
            .join("zarr.json")
            .exists()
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

fn queued_write_failed(path: &Path, e: zarrs::storage::StorageError) -> BrickError {
    BrickError::Io {
        path: path.to_path_buf(),
        action: "write the store",
        source: std::io::Error::other(e.to_string()),
    }
}

/// A plain array written chunk by chunk.
pub struct PlainArray {
    path: PathBuf,
    array: Array<FilesystemStore>,
}

impl PlainArray {
    /// Writes chunk `index` (a whole chunk's elements in C order; edge chunks padded).
    pub fn store_chunk<T: Element>(&self, index: &[u64], data: Vec<T>) -> Result<()> {
        self.array
            .store_chunk(index, data)
            .map_err(|e| BrickError::Format {
                path: self.path.clone(),
                problem: format!("cannot write {} chunk {index:?}: {e}", self.array.path()),
            })
    }
}

/// Chunk keys are `c.i.j.k` (Zarr v3's `default` encoding with the `.` separator): every shard
/// of an array in one directory, rather than a directory per inline and per column of bricks
/// (`/`, the default). Measured on a 1 GB ingest: creating those directories was about 3.5% of
/// its time (ext4 scans for a free inode, slowly where a store was just deleted).
const CHUNK_KEY_SEPARATOR: ChunkKeySeparator = ChunkKeySeparator::Dot;

/// The zstd level of plain arrays (trace headers, masks, statistics). The trace headers are most
/// of their bytes (240 a trace, mostly zeros and slowly changing fields): level 1 stored the
/// 1 GB bench survey's 38 MB of them in 2.44 MB where level 3 took 2.53 MB, without level 3's
/// double-fast match search (1% of the ingest's CPU time).
const PLAIN_ZSTD_LEVEL: i32 = 1;

thread_local! {
    // Per-thread shard buffers: shards are tens of MB, and a fresh allocation each time costs
    // page faults and zeroing.
    static SCRATCH_F32: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
    static SCRATCH_I16: Cell<Vec<i16>> = const { Cell::new(Vec::new()) };
    static SCRATCH_I8: Cell<Vec<i8>> = const { Cell::new(Vec::new()) };
}

type Scratch<T> = std::thread::LocalKey<Cell<Vec<T>>>;

/// Runs `f` on this thread's buffer of `len` fill values.
fn with_scratch<T: ShardElement, R>(
    key: &'static Scratch<T>,
    len: usize,
    f: impl FnOnce(&mut [T]) -> R,
) -> R {
    let mut buf = key.take();
    buf.clear();
    buf.resize(len, T::FILL);
    let r = f(&mut buf);
    key.set(buf);
    r
}

/// One volume: its levels.
pub struct Volume {
    path: PathBuf,
    name: Arc<str>,
    levels: Vec<BrickGrid>,
    arrays: Vec<Array<FilesystemStore>>,
    /// Where shards are written (see [`crate::shard`]).
    storage: Arc<FilesystemStore>,
    /// How bricks are encoded (from the arrays' metadata).
    codec: BrickCodec,
    caches: Vec<ArrayShardedReadableExtCache>,
    encoding: Encoding,
    attributes: Map<String, Value>,
    /// The bricks' codecs (bytes → [shuffle →] zstd → crc32c), to decode a brick's encoded bytes ourselves:
    /// zarrs 0.23's partial shard decoding skips the inner crc32c, a full decode checks it.
    brick_codecs: CodecChain,
}

/// How a column's shard is written ([`Volume::write_column_stored`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardWrite {
    /// Through the page cache, before returning.
    Buffered,
    /// With `O_DIRECT` where the file system takes it, before returning.
    Direct,
    /// Handed to the store's writer thread (see [`crate::writer`]).
    Behind,
}

impl Volume {
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn levels(&self) -> &[BrickGrid] {
        &self.levels
    }

    /// How the bricks are encoded: the byte shuffle and zstd level (from the metadata).
    pub fn codec(&self) -> BrickCodec {
        self.codec
    }

    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    pub fn attributes(&self) -> &Map<String, Value> {
        &self.attributes
    }

    fn corrupt(
        &self,
        level: usize,
        brick: BrickIndex,
        problem: impl std::fmt::Display,
    ) -> BrickError {
        BrickError::Corrupt {
            path: self.path.clone(),
            array: self.name.to_string(),
            level,
            brick,
            problem: problem.to_string(),
        }
    }

    fn check_level(&self, level: usize) -> Result<&BrickGrid> {
        self.levels.get(level).ok_or_else(|| {
            BrickError::Request(format!(
                "volume '{}' has {} levels, not {}",
                self.name,
                self.levels.len(),
                level + 1
            ))
        })
    }

    /// Writes the column of bricks (ci, cj) of `level`: `data` holds the column's voxels (its
    /// extent: partial at the volume's edges; NaN = invalid). Bricks that hold no valid voxel
    /// are not stored. Rewriting a column replaces it.
    pub fn write_column(
        &self,
        level: usize,
        column: [usize; 2],
        data: ArrayView3<f32>,
    ) -> Result<()> {
        match self.encoding {
            Encoding::F32 => self.write_f32(level, column, data, ShardWrite::Buffered),
            Encoding::I16 { .. } | Encoding::I8 { .. } => {
                let mut stored = data.to_owned();
                self.write_column_stored(level, column, &mut stored, ShardWrite::Buffered)
                    .map(|_| ())
            }
        }
    }

    /// An f32 volume's column, written as `how` says.
    fn write_f32(
        &self,
        level: usize,
        column: [usize; 2],
        data: ArrayView3<f32>,
        how: ShardWrite,
    ) -> Result<()> {
        let b = self.check_column(level, column, data.shape())?;
        let (ny, nz) = (data.shape()[1], data.shape()[2]);
        // The canonical NaN for every invalid voxel: the fill value is compared bit for bit.
        let canonical = |v: f32| if v.is_nan() { f32::NAN } else { v };
        // A column in standard layout (the pyramid's) is read as a slice: an ndarray view and
        // its iterator for each segment cost more than the copy (measured: this gather was
        // 2.6% of a 1 GB ingest's time).
        let all = data.as_slice();
        self.write_converted(
            &SCRATCH_F32,
            (level, column, how),
            data.shape(),
            |[x, y]: [usize; 2], z: usize, dst: &mut [f32]| match all {
                Some(all) => {
                    let row = &all[(x * ny + y) * nz + z * b..][..dst.len()];
                    for (d, &v) in dst.iter_mut().zip(row) {
                        *d = canonical(v);
                    }
                }
                None => {
                    for (d, &v) in dst.iter_mut().zip(data.slice(s![x, y, z * b..])) {
                        *d = canonical(v);
                    }
                }
            },
        )
    }

    /// Checks that a column of `level` at `column` has `shape` (partial at the volume's
    /// edges); returns the level's brick size.
    fn check_column(&self, level: usize, column: [usize; 2], shape: &[usize]) -> Result<usize> {
        let grid = *self.check_level(level)?;
        let e = grid.extent([column[0], column[1], 0]);
        let want = [e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]];
        if shape != want {
            return Err(BrickError::Request(format!(
                "column {column:?} of level {level} is {want:?}, got {shape:?}"
            )));
        }
        Ok(grid.brick)
    }

    /// [`Volume::write_column`] from an owned column, each of whose values is replaced by the
    /// value it is stored as ([`Encoding::round_trip`]'s) in the same pass, so that a caller can
    /// go on (halve it, take statistics) with what reads back. Returns the quantisation error
    /// (nothing for f32). `how`: through the page cache, with `O_DIRECT`, or by the store's
    /// writer thread (see [`Volume::write_shard`]).
    pub fn write_column_stored(
        &self,
        level: usize,
        column: [usize; 2],
        data: &mut Array3<f32>,
        how: ShardWrite,
    ) -> Result<QuantisationError> {
        let mut error = QuantisationError::default();
        match self.encoding {
            Encoding::F32 => self.write_f32(level, column, data.view(), how)?,
            Encoding::I16 { scale, offset } => self.write_quantised(
                (&SCRATCH_I16, level, column, how),
                data,
                (scale, offset),
                &mut error,
            )?,
            Encoding::I8 { scale, offset } => self.write_quantised(
                (&SCRATCH_I8, level, column, how),
                data,
                (scale, offset),
                &mut error,
            )?,
        }
        Ok(error)
    }

    fn write_quantised<T: Quantised>(
        &self,
        (scratch, level, column, how): (&'static Scratch<T>, usize, [usize; 2], ShardWrite),
        data: &mut Array3<f32>,
        scale_offset: (f64, f64),
        error: &mut QuantisationError,
    ) -> Result<()> {
        let b = self.check_column(level, column, data.shape())?;
        if !data.is_standard_layout() {
            *data = data.as_standard_layout().to_owned();
        }
        let shape = [data.shape()[0], data.shape()[1], data.shape()[2]];
        let Some(values) = data.as_slice_mut() else {
            unreachable!("a column in standard layout is one slice")
        };
        self.write_converted(
            scratch,
            (level, column, how),
            &shape,
            |[x, y]: [usize; 2], z: usize, codes: &mut [T]| {
                let start = (x * shape[1] + y) * shape[2] + z * b;
                quantise_brick(
                    &mut values[start..][..codes.len()],
                    codes,
                    scale_offset,
                    error,
                );
            },
        )
    }

    /// [`Volume::write_column`]'s shard, of a column of `shape`, converted into this thread's
    /// buffer `scratch` brick after brick (each brick³ in C order, the fill value around the
    /// data) by `convert([x, y], z, dst)`, which fills trace (x, y)'s part of brick z (`dst`:
    /// brick values from its first sample), then encoded and written.
    fn write_converted<T: ShardElement>(
        &self,
        scratch: &'static Scratch<T>,
        (level, column, how): (usize, [usize; 2], ShardWrite),
        shape: &[usize],
        mut convert: impl FnMut([usize; 2], usize, &mut [T]),
    ) -> Result<()> {
        let b = self.levels[level].brick;
        let chunks = self.levels[level].shape[2].div_ceil(b);
        let n3 = b * b * b;
        with_scratch(scratch, n3 * chunks, |buf| {
            for x in 0..shape[0] {
                for y in 0..shape[1] {
                    for z in 0..shape[2].div_ceil(b) {
                        let len = b.min(shape[2] - z * b);
                        convert([x, y], z, &mut buf[z * n3 + (x * b + y) * b..][..len]);
                    }
                }
            }
            self.store_bricks::<T>(level, column, (chunks, b), how, |w| {
                buf.chunks_exact(n3).try_for_each(|brick| w.push(brick))
            })
        })
    }

    /// Encodes and writes one column's shard, its bricks pushed by `push`, as `how` says; a
    /// shard with no stored brick is removed rather than written.
    fn store_bricks<T: ShardElement>(
        &self,
        level: usize,
        column: [usize; 2],
        (chunks, b): (usize, usize),
        how: ShardWrite,
        push: impl FnOnce(&mut ShardEncoder<'_, T>) -> std::result::Result<(), String>,
    ) -> Result<()> {
        let index = [column[0] as u64, column[1] as u64, 0];
        let key = self.arrays[level].chunk_key(&index);
        let failed = |e: String| BrickError::Format {
            path: self.path.clone(),
            problem: format!("cannot write {}/{level} column {column:?}: {e}", self.name),
        };
        let written = with_shard_encoder(chunks, b * b * b, self.codec, |w| {
            push(w)?;
            w.finish(|buffer, len| {
                let done = match how {
                    ShardWrite::Buffered => self.storage.write_value(&key, &buffer.bytes()[..len]),
                    ShardWrite::Direct => self.storage.write_aligned(&key, buffer, len),
                    ShardWrite::Behind => {
                        let full = std::mem::replace(buffer, crate::writer::spare_buffer());
                        self.storage.write_later(&key, full, len)
                    }
                };
                done.map_err(|e| e.to_string())
            })
        })
        .map_err(failed)?;
        if !written {
            self.storage
                .erase(&key)
                .map_err(|e| failed(e.to_string()))?;
        }
        Ok(())
    }

    /// Writes column (ci, cj) from f32 values already brick after brick (`bricks`: the
    /// column's bricks down the samples, each brick³ in C order, the canonical NaN outside the
    /// volume and where invalid), in any encoding. In a quantised volume each value is replaced
    /// by the value it is stored as ([`Encoding::round_trip`]'s), and the quantisation error is
    /// returned (nothing for f32). `visit(z, brick)` then sees brick z's values as stored while
    /// they are in cache, so that a caller can take statistics or halve them without another
    /// pass over the column.
    ///
    /// `how`: with [`ShardWrite::Behind`] the shard is handed to the store's writer thread
    /// rather than written before this returns, so that the caller goes on while the disk
    /// writes (up to three shards wait in memory): reads of the store wait for it,
    /// [`Volume::flush`] waits for it and reports its error, and so do [`Store::mark_complete`]
    /// and [`Store::sync_volume`]. With [`ShardWrite::Direct`] the caller writes it (`O_DIRECT`
    /// where the file system takes it) and nothing waits, for callers whose memory budget is
    /// tight.
    pub fn write_shard(
        &self,
        (level, column): (usize, [usize; 2]),
        bricks: &mut [f32],
        how: ShardWrite,
        mut visit: impl FnMut(usize, &[f32]),
    ) -> Result<QuantisationError> {
        let grid = *self.check_level(level)?;
        let b = grid.brick;
        let n3 = b * b * b;
        let chunks = grid.shape[2].div_ceil(b);
        if bricks.len() != n3 * chunks {
            return Err(BrickError::Request(format!(
                "write_shard needs {} values, got {}",
                n3 * chunks,
                bricks.len()
            )));
        }
        let mut error = QuantisationError::default();
        match self.encoding {
            Encoding::F32 => self.store_bricks::<f32>(level, column, (chunks, b), how, |w| {
                bricks
                    .chunks_exact(n3)
                    .enumerate()
                    .try_for_each(|(z, brick)| {
                        visit(z, brick);
                        w.push(brick)
                    })
            })?,
            Encoding::I16 { scale, offset } => self.store_quantised::<i16>(
                (level, column, chunks, how),
                bricks.chunks_exact_mut(n3).enumerate(),
                (scale, offset),
                (visit, &mut error),
            )?,
            Encoding::I8 { scale, offset } => self.store_quantised::<i8>(
                (level, column, chunks, how),
                bricks.chunks_exact_mut(n3).enumerate(),
                (scale, offset),
                (visit, &mut error),
            )?,
        }
        Ok(error)
    }

    /// [`Volume::write_shard`] for a quantised volume: each f32 brick is quantised into the
    /// stored type, replaced by the values it reads back as, and visited.
    fn store_quantised<'a, T: Quantised>(
        &self,
        (level, column, chunks, how): (usize, [usize; 2], usize, ShardWrite),
        bricks: impl Iterator<Item = (usize, &'a mut [f32])>,
        scale_offset: (f64, f64),
        (mut visit, error): (impl FnMut(usize, &[f32]), &mut QuantisationError),
    ) -> Result<()> {
        let b = self.levels[level].brick;
        self.store_bricks::<T>(level, column, (chunks, b), how, |w| {
            for (z, brick) in bricks {
                w.push_with(|codes: &mut [T]| {
                    quantise_brick(brick, codes, scale_offset, error);
                    Ok::<(), String>(())
                })?;
                visit(z, brick);
            }
            Ok(())
        })
    }

    /// Runs `job` on the store's writer thread once every shard queued before it is written
    /// (so that a record of progress never runs ahead of the data); its error is reported by
    /// [`Volume::flush`] like a write's.
    pub fn after_writes(
        &self,
        job: impl FnOnce() -> std::result::Result<(), String> + Send + 'static,
    ) {
        self.storage.after_writes(job)
    }

    /// Waits until every write this volume's store has queued is done; returns the first
    /// error among them.
    pub fn flush(&self) -> Result<()> {
        self.storage
            .wait()
            .map_err(|e| queued_write_failed(&self.path, e))
    }

    /// Whether brick `b` of `level` is stored (holds any valid voxel).
    pub fn is_stored(&self, level: usize, b: BrickIndex) -> Result<bool> {
        self.check_level(level)?;
        let idx = b.map(|i| i as u64);
        let range = self.arrays[level]
            .subchunk_byte_range(&self.caches[level], &idx)
            .map_err(|e| self.corrupt(level, b, e))?;
        // An empty brick inside a stored shard has the index entry (u64::MAX, u64::MAX).
        Ok(!matches!(
            range,
            None | Some(ByteRange::FromStart(u64::MAX, _))
        ))
    }

    /// Brick `b` of `level` (its extent's shape, values decoded), or `None` where not stored.
    /// A brick whose checksum fails is an error naming it.
    pub fn read_brick(&self, level: usize, b: BrickIndex) -> Result<Option<Array3<f32>>> {
        let grid = *self.check_level(level)?;
        if !self.is_stored(level, b)? {
            return Ok(None);
        }
        let n = grid.brick;
        let idx = b.map(|i| i as u64);
        let array = &self.arrays[level];
        let encoded = array
            .retrieve_encoded_subchunk(&self.caches[level], &idx)
            .map_err(|e| self.corrupt(level, b, e))?;
        let Some(encoded) = encoded else {
            return Ok(None);
        };
        let shape = nz([n, n, n]);
        let decoded = self
            .brick_codecs
            .decode(
                encoded.into(),
                &shape,
                array.data_type(),
                array.fill_value(),
                &CodecOptions::default(),
            )
            .map_err(|e| self.corrupt(level, b, e))?
            .into_owned();
        let dims = [n as u64, n as u64, n as u64];
        let full: Vec<f32> = match self.encoding {
            Encoding::F32 => Vec::<f32>::from_array_bytes(decoded, &dims, array.data_type())
                .map_err(|e| self.corrupt(level, b, e))?,
            Encoding::I16 { scale, offset } => {
                Vec::<i16>::from_array_bytes(decoded, &dims, array.data_type())
                    .map_err(|e| self.corrupt(level, b, e))?
                    .into_iter()
                    .map(|q| dequantise(q as i64, i16::MIN as i64, scale, offset))
                    .collect()
            }
            Encoding::I8 { scale, offset } => {
                Vec::<i8>::from_array_bytes(decoded, &dims, array.data_type())
                    .map_err(|e| self.corrupt(level, b, e))?
                    .into_iter()
                    .map(|q| dequantise(q as i64, i8::MIN as i64, scale, offset))
                    .collect()
            }
        };
        let full =
            Array3::from_shape_vec([n, n, n], full).map_err(|e| self.corrupt(level, b, e))?;
        let e = grid.extent(b);
        Ok(Some(
            full.slice(s![..e[0].1 - e[0].0, ..e[1].1 - e[1].0, ..e[2].1 - e[2].0])
                .to_owned(),
        ))
    }

    /// The voxels of `level` in `start .. start + shape` (which must lie in the level).
    pub fn read_region(
        &self,
        level: usize,
        start: [usize; 3],
        shape: [usize; 3],
    ) -> Result<Array3<f32>> {
        let grid = *self.check_level(level)?;
        if (0..3).any(|a| start[a] + shape[a] > grid.shape[a]) {
            return Err(BrickError::Request(format!(
                "region {start:?} + {shape:?} is outside level {level} of shape {:?}",
                grid.shape
            )));
        }
        let mut out = Array3::from_elem(shape, f32::NAN);
        let b = grid.brick;
        let first = start.map(|s| s / b);
        let last = [0, 1, 2].map(|a| (start[a] + shape[a]).saturating_sub(1) / b);
        for bi in first[0]..=last[0] {
            for bj in first[1]..=last[1] {
                for bk in first[2]..=last[2] {
                    if shape.contains(&0) {
                        continue;
                    }
                    let Some(brick) = self.read_brick(level, [bi, bj, bk])? else {
                        continue;
                    };
                    let o = [bi * b, bj * b, bk * b];
                    let lo = [0, 1, 2].map(|a| start[a].max(o[a]));
                    let hi = [0, 1, 2].map(|a| (start[a] + shape[a]).min(o[a] + brick.shape()[a]));
                    out.slice_mut(s![
                        lo[0] - start[0]..hi[0] - start[0],
                        lo[1] - start[1]..hi[1] - start[1],
                        lo[2] - start[2]..hi[2] - start[2]
                    ])
                    .assign(&brick.slice(s![
                        lo[0] - o[0]..hi[0] - o[0],
                        lo[1] - o[1]..hi[1] - o[1],
                        lo[2] - o[2]..hi[2] - o[2]
                    ]));
                }
            }
        }
        Ok(out)
    }

    /// Level `level` as a brick source.
    pub fn level(&self, level: usize) -> LevelSource<'_> {
        LevelSource {
            volume: self,
            level,
        }
    }
}

/// One level of a volume, as a [`BrickSource`].
pub struct LevelSource<'a> {
    volume: &'a Volume,
    level: usize,
}

impl BrickSource for LevelSource<'_> {
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> Result<Option<Arc<Array3<f32>>>> {
        debug_assert_eq!(*grid, self.volume.levels[self.level]);
        Ok(self.volume.read_brick(self.level, b)?.map(Arc::new))
    }
}

/// A brick's bytes-to-bytes codecs: the shuffle (where `codec` has it and elements are wider
/// than a byte), zstd, crc32c.
fn brick_bytes_codecs(
    codec: BrickCodec,
    element_size: usize,
) -> Vec<Arc<dyn BytesToBytesCodecTraits>> {
    let mut codecs: Vec<Arc<dyn BytesToBytesCodecTraits>> = Vec::new();
    if codec.shuffle && element_size > 1 {
        codecs.push(Arc::new(ShuffleCodec::new(element_size)));
    }
    codecs.push(Arc::new(ZstdCodec::new(codec.zstd_level, false)));
    codecs.push(Arc::new(Crc32cCodec::new()));
    codecs
}

/// How a level array's bricks are encoded, from its metadata (`sharding_indexed`'s inner
/// codecs): shuffled where they name `numcodecs.shuffle`, at the inner `zstd`'s level (1 if
/// absent).
fn brick_codec_of(array: &Array<FilesystemStore>) -> BrickCodec {
    let meta = serde_json::to_value(array.metadata()).unwrap_or_default();
    let inner: Vec<&Value> = meta["codecs"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|c| {
            c["configuration"]["codecs"]
                .as_array()
                .into_iter()
                .flatten()
        })
        .collect();
    BrickCodec {
        shuffle: inner.iter().any(|c| c["name"] == "numcodecs.shuffle"),
        zstd_level: inner
            .iter()
            .find(|c| c["name"] == "zstd")
            .and_then(|c| c["configuration"]["level"].as_i64())
            .map_or(1, |l| l as i32),
    }
}

fn sync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| BrickError::Io {
            path: path.to_path_buf(),
            action: "cannot sync",
            source: e,
        })
}

fn sync_tree(path: &Path) -> Result<()> {
    for entry in std::fs::read_dir(path)
        .map_err(|e| BrickError::Io {
            path: path.to_path_buf(),
            action: "cannot list",
            source: e,
        })?
        .flatten()
    {
        let p = entry.path();
        if p.is_dir() {
            sync_tree(&p)?;
        }
        sync_file(&p)?;
    }
    Ok(())
}

fn tree_bytes(path: &Path) -> u64 {
    std::fs::read_dir(path)
        .map(|d| {
            d.flatten()
                .map(|e| {
                    if e.path().is_dir() {
                        tree_bytes(&e.path())
                    } else {
                        e.metadata().map_or(0, |m| m.len())
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}
