//! One volume of a store: its levels' grids and arrays, encoding, codec and attributes. What a
//! volume does is in `write.rs` (its write path) and `read.rs` (its verified reads).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::{Map, Value};
use zarrs::array::Array;

use crate::codec::BrickCodec;
use crate::error::{BrickError, FileError, Result};
use crate::fs::UnsyncedFilesystem;
use crate::grid::{BrickGrid, BrickIndex};
use crate::quantise::Encoding;
use crate::versions::ShardIndexes;

/// Which of a level's sharded arrays a read is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    /// The bricks.
    Bricks,
    /// The bricks' lower faces (`faces.rs`).
    Faces,
}

/// One volume: its levels.
pub struct Volume {
    pub(crate) path: PathBuf,
    pub(crate) name: Arc<str>,
    pub(crate) levels: Vec<BrickGrid>,
    pub(crate) arrays: Vec<Array<UnsyncedFilesystem>>,
    /// Where shards are written.
    pub(crate) storage: Arc<UnsyncedFilesystem>,
    /// How bricks are encoded (from the arrays' metadata).
    pub(crate) codec: BrickCodec,
    /// Per level, the shards' cached indexes, each with the version of the file it is from.
    pub(crate) indexes: Vec<ShardIndexes>,
    /// Per level, the bricks' lower faces (`faces.rs`); `None` in older stores.
    pub(crate) faces: Vec<Option<Array<UnsyncedFilesystem>>>,
    /// Per level, the faces' shards' cached indexes.
    pub(crate) face_indexes: Vec<ShardIndexes>,
    pub(crate) encoding: Encoding,
    pub(crate) attributes: Map<String, Value>,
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

    /// The file that holds column `c` of `level`'s bricks (absent where the column is all
    /// empty: such a shard is not stored).
    pub fn column_file(&self, level: usize, c: [usize; 2]) -> PathBuf {
        let key = self.arrays[level].chunk_key(&[c[0] as u64, c[1] as u64, 0]);
        self.path.join(key.as_str())
    }

    /// Brick `brick` of `level` could not be read: corruption, or an I/O error where
    /// `problem` is a failed read of the disk's.
    pub(crate) fn corrupt<P: std::fmt::Display + 'static>(
        &self,
        level: usize,
        brick: BrickIndex,
        problem: P,
    ) -> BrickError {
        let what = || format!("array {}, level {level}, brick {brick:?}", self.name);
        if let Some(e) = FileError::read(&self.path, what(), &problem) {
            return BrickError::Io(e);
        }
        BrickError::Corrupt {
            path: self.path.clone(),
            array: self.name.to_string(),
            level,
            brick,
            problem: problem.to_string(),
        }
    }

    pub(crate) fn check_level(&self, level: usize) -> Result<&BrickGrid> {
        self.levels.get(level).ok_or_else(|| {
            BrickError::Request(format!(
                "volume '{}' has {} levels, not {}",
                self.name,
                self.levels.len(),
                level + 1
            ))
        })
    }
}

pub(crate) fn queued_write_failed(path: &Path, e: zarrs::storage::StorageError) -> BrickError {
    BrickError::Io(FileError::at(path, "write the store")(
        std::io::Error::other(e.to_string()),
    ))
}
