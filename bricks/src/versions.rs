//! Reading a shard that its writer may replace meanwhile: each read of a brick sees one version
//! of its shard's file, whole, or is read again.
//!
//! Every write replaces a shard's file whole, by a rename (`fs.rs`), so a path whose file has the
//! same device, inode, size and modification time holds the same bytes. A brick is read in two
//! steps, the shard's index (cached) and then the brick's byte range; a writer's rename between
//! them, or an index cached from an older file, would pair one version's offsets with another's
//! bytes: a checksum failure, or another brick's values where bricks compress to equal sizes. So
//! the index cache is kept per shard and per version ([`ShardIndexes`]), the file is looked at
//! before and after each read, and a read during which it changed is done again.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use zarrs::array::{Array, ArrayShardedReadableExtCache};

use crate::error::{BrickError, Result};
use crate::fs::UnsyncedFilesystem;

/// One version of a shard's file (`None`: no file, the shard is not stored).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Stamp {
    dev: u64,
    ino: u64,
    len: u64,
    modified: i128,
}

#[cfg(unix)]
fn stamp(path: &Path) -> Option<Stamp> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(path).ok()?;
    Some(Stamp {
        dev: m.dev(),
        ino: m.ino(),
        len: m.len(),
        modified: m.mtime() as i128 * 1_000_000_000 + m.mtime_nsec() as i128,
    })
}

#[cfg(not(unix))]
fn stamp(path: &Path) -> Option<Stamp> {
    let m = std::fs::metadata(path).ok()?;
    let modified = m
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos() as i128);
    Some(Stamp {
        dev: 0,
        ino: 0,
        len: m.len(),
        modified,
    })
}

/// A read whose shard changed under it this many times in a row is refused (a writer replacing
/// the shard faster than it can be read); between tries the reader waits 1, 2, 4 … ms.
const TRIES: u32 = 10;

/// A shard's cached index and the version of the file it came from.
type Cached = (Option<Stamp>, Arc<ArrayShardedReadableExtCache>);

/// Per shard of one level: the version its index was cached from, and that cache.
#[derive(Default)]
pub(crate) struct ShardIndexes {
    shards: Mutex<HashMap<[u64; 2], Cached>>,
}

impl ShardIndexes {
    /// `read(cache, len)` for shard `shard` of `array` (a level of the store at `root`), with
    /// the index cache of the shard's current file and that file's length, run again while the
    /// file changes under it. `corrupt` names the failure when it never holds still.
    pub fn read<T>(
        &self,
        root: &Path,
        array: &Array<UnsyncedFilesystem>,
        shard: [u64; 2],
        read: impl Fn(&ArrayShardedReadableExtCache, u64) -> Result<T>,
        corrupt: impl Fn(String) -> BrickError,
    ) -> Result<T> {
        let key = array.chunk_key(&[shard[0], shard[1], 0]);
        let path = root.join(key.as_str());
        crate::origin::fetch_if_remote(&path)
            .map_err(crate::error::FileError::at(&path, "cannot fetch"))?;
        for t in 0..TRIES {
            if t > 0 {
                std::thread::sleep(std::time::Duration::from_millis(1 << (t - 1).min(6)));
            }
            let before = stamp(&path);
            let cache = {
                let mut shards = self.shards.lock().unwrap_or_else(|e| e.into_inner());
                match shards.get(&shard) {
                    Some((seen, cache)) if *seen == before => cache.clone(),
                    _ => {
                        let cache = Arc::new(ArrayShardedReadableExtCache::new(array));
                        shards.insert(shard, (before, cache.clone()));
                        cache
                    }
                }
            };
            let result = read(&cache, before.map_or(0, |s| s.len));
            if stamp(&path) == before {
                return result;
            }
            // Replaced while being read: its cache may hold either version's index.
            let mut shards = self.shards.lock().unwrap_or_else(|e| e.into_inner());
            if shards
                .get(&shard)
                .is_some_and(|(_, c)| Arc::ptr_eq(c, &cache))
            {
                shards.remove(&shard);
            }
        }
        Err(corrupt(format!(
            "{}: replaced {TRIES} times while being read",
            path.display()
        )))
    }
}
