//! The file system under the store: zarrs' `FilesystemStore` for reads, listing and erasing, with
//! whole-value writes that do not fsync.
//!
//! zarrs' store calls `sync_all` after every write, which makes each shard wait for the disk: an
//! ingest writing thousands of shards becomes bound by sync latency. Here a value is written to a
//! temporary file and renamed into place (so a crashed writer leaves either the old value or the
//! new one, never a torn one), without the writer waiting for the disk: its writeback is started,
//! and a background thread syncs it later. [`crate::Store::mark_complete`] syncs the whole tree
//! once before it writes the completion marker, which is when durability is promised.

use std::io::Write;
use std::path::PathBuf;

use zarrs::filesystem::{FilesystemStore, FilesystemStoreOptions};
use zarrs::storage::byte_range::ByteRangeIterator;
use zarrs::storage::{
    Bytes, ListableStorageTraits, MaybeBytesIterator, OffsetBytesIterator, ReadableStorageTraits,
    StorageError, StoreKey, StoreKeys, StoreKeysPrefixes, StorePrefix, WritableStorageTraits,
};

/// A file-system store whose whole-value writes are atomic renames without fsync.
#[derive(Debug)]
pub struct UnsyncedFilesystem {
    inner: FilesystemStore,
    base: PathBuf,
}

impl UnsyncedFilesystem {
    pub fn new(base: &std::path::Path) -> Result<UnsyncedFilesystem, String> {
        let mut options = FilesystemStoreOptions::default();
        // No cached read handles: values are replaced by renames behind the inner store's back.
        options.file_handle_cache_size(0);
        let inner = FilesystemStore::new_with_options(base, options).map_err(|e| e.to_string())?;
        Ok(UnsyncedFilesystem {
            inner,
            base: base.to_path_buf(),
        })
    }

    /// Writes `value` whole at `key`: into a temporary file renamed into place, its writeback
    /// started but not waited for.
    pub fn write_value(&self, key: &StoreKey, value: &[u8]) -> Result<(), StorageError> {
        let path = self.base.join(key.as_str());
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        let mut temp = path.clone().into_os_string();
        temp.push(format!(".{}.partial", std::process::id()));
        let temp = PathBuf::from(temp);
        let mut f = std::fs::File::create(&temp)?;
        f.write_all(value)?;
        start_writeback(&f);
        std::fs::rename(&temp, &path)?;
        sync_later(f);
        Ok(())
    }
}

impl ReadableStorageTraits for UnsyncedFilesystem {
    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        self.inner.get_partial_many(key, byte_ranges)
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        self.inner.size_key(key)
    }

    fn supports_get_partial(&self) -> bool {
        self.inner.supports_get_partial()
    }
}

impl ListableStorageTraits for UnsyncedFilesystem {
    fn list(&self) -> Result<StoreKeys, StorageError> {
        self.inner.list()
    }

    fn list_prefix(&self, prefix: &StorePrefix) -> Result<StoreKeys, StorageError> {
        self.inner.list_prefix(prefix)
    }

    fn list_dir(&self, prefix: &StorePrefix) -> Result<StoreKeysPrefixes, StorageError> {
        self.inner.list_dir(prefix)
    }

    fn size_prefix(&self, prefix: &StorePrefix) -> Result<u64, StorageError> {
        self.inner.size_prefix(prefix)
    }
}

impl WritableStorageTraits for UnsyncedFilesystem {
    fn set(&self, key: &StoreKey, value: Bytes) -> Result<(), StorageError> {
        self.write_value(key, &value)
    }

    fn set_partial_many(
        &self,
        key: &StoreKey,
        offset_values: OffsetBytesIterator,
    ) -> Result<(), StorageError> {
        self.inner.set_partial_many(key, offset_values)
    }

    fn erase(&self, key: &StoreKey) -> Result<(), StorageError> {
        self.inner.erase(key)
    }

    fn erase_prefix(&self, prefix: &StorePrefix) -> Result<(), StorageError> {
        self.inner.erase_prefix(prefix)
    }

    fn supports_set_partial(&self) -> bool {
        self.inner.supports_set_partial()
    }
}

/// Hands a written file to a background thread that syncs its data, so that by the time the
/// store's final sync runs ([`crate::Store::mark_complete`], which still syncs every file and is
/// what durability rests on) most files are already on disk and it does not wait for them. The
/// queue is bounded: on a disk slower than the writers, writers wait for it rather than holding
/// ever more open files.
fn sync_later(f: std::fs::File) {
    use std::sync::mpsc::{sync_channel, SyncSender};
    use std::sync::OnceLock;
    static SYNCER: OnceLock<Option<SyncSender<std::fs::File>>> = OnceLock::new();
    let syncer = SYNCER.get_or_init(|| {
        let (tx, rx) = sync_channel::<std::fs::File>(64);
        std::thread::Builder::new()
            .name("bricks-sync".into())
            .spawn(move || {
                for f in rx {
                    // Errors are left to the final sync, which reports them.
                    let _ = f.sync_data();
                }
            })
            .ok()
            .map(|_| tx)
    });
    if let Some(tx) = syncer {
        // A failed send (the thread is gone) drops the file: the final sync still covers it.
        let _ = tx.send(f);
    }
}

/// Asks the kernel to start writing a file's dirty pages to disk now, without waiting, so that
/// the final sync ([`crate::Store::mark_complete`]) finds most of an ingest already on disk
/// instead of waiting for all of it at the end.
fn start_writeback(f: &std::fs::File) {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: a valid open descriptor; the call only schedules writeback (errors ignored:
        // the final fsync reports them).
        unsafe {
            libc::sync_file_range(f.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = f;
}
