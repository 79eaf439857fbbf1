//! The file system under the store: zarrs' `FilesystemStore` for reads, listing and erasing, with
//! whole-value writes that do not fsync.
//!
//! zarrs' store calls `sync_all` after every write, which makes each shard wait for the disk: an
//! ingest writing thousands of shards becomes bound by sync latency. Here a value is written to a
//! temporary file and renamed into place (so a crashed writer leaves either the old value or the
//! new one, never a torn one), without the writer waiting for the disk: its writeback is started,
//! and a background thread syncs it later. `Store::mark_complete` syncs the whole tree
//! once before it writes the completion marker, which is when durability is promised.
//!
//! Shards can also be written later, by a writer thread, from a page-aligned buffer handed over
//! whole ([`UnsyncedFilesystem::write_later`]): with `O_DIRECT` where the file system takes it,
//! so that the bytes go from that buffer to the disk without the kernel copying them into the
//! page cache (a copy, in `write`, of every byte an ingest stores), and without the encoding
//! thread waiting for the disk. The store stays consistent for its users: a read, a
//! listing, an erase or a plain write of a key still queued first waits for the queue, and
//! [`UnsyncedFilesystem::after_writes`] runs a job (ingest's journal) only once every write
//! queued before it is done.
//!
//! Metadata documents (`zarr.json`) are sealed with their checksum as they are written and
//! verified as they are read ([`crate::seal`]), so every reader through zarrs gets only
//! documents that are what was written.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::aligned::{recycle, AlignedBuffer, PAGE};
use crate::writer::{writer, Queue};

use zarrs::filesystem::{FilesystemStore, FilesystemStoreOptions};
use zarrs::storage::byte_range::{ByteRange, ByteRangeIterator};
use zarrs::storage::{
    Bytes, ListableStorageTraits, MaybeBytesIterator, OffsetBytesIterator, ReadableStorageTraits,
    StorageError, StoreKey, StoreKeys, StoreKeysPrefixes, StorePrefix, WritableStorageTraits,
};

/// A file-system store whose whole-value writes are atomic renames without fsync.
#[derive(Debug)]
pub struct UnsyncedFilesystem {
    inner: FilesystemStore,
    base: PathBuf,
    queue: Arc<Queue>,
    /// Whether a metadata document without a checksum is refused (the store's format says
    /// every document has one).
    require_checksums: AtomicBool,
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
            queue: Arc::default(),
            require_checksums: AtomicBool::new(false),
        })
    }

    /// Refuses metadata documents without a checksum from now on (or not).
    pub fn require_checksums(&self, required: bool) {
        self.require_checksums.store(required, Ordering::Relaxed);
    }

    /// The metadata document at `key`, verified against its checksum; `None` if absent.
    pub fn metadata(&self, key: &StoreKey) -> Result<Option<Bytes>, StorageError> {
        self.wait_for(key)?;
        self.fetch(key)?;
        let Some(bytes) = self.inner.get(key)? else {
            return Ok(None);
        };
        crate::seal::verify(&bytes, self.require_checksums.load(Ordering::Relaxed))
            .map_err(|problem| StorageError::Other(format!("{key}: {problem}")))?;
        Ok(Some(bytes))
    }

    /// Queues `buffer[..len]` to be written whole at `key` by the writer thread (as
    /// [`UnsyncedFilesystem::write_value`] would, but from the buffer itself, with `O_DIRECT`
    /// where the file system allows it). Waits while the queue is full. An error of an earlier
    /// queued write is returned here (and by [`UnsyncedFilesystem::wait`]).
    pub fn write_later(
        &self,
        key: &StoreKey,
        buffer: AlignedBuffer,
        len: usize,
    ) -> Result<(), StorageError> {
        self.queue.check()?;
        let path = self.base.join(key.as_str());
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| StorageError::Other(format!("{}: {e}", parent.display())))?;
        }
        let target = path.clone();
        self.queue_job(Some(path), move || {
            let done = write_whole(&target, Source::Aligned(&buffer, len));
            recycle(buffer);
            done.map_err(|e| format!("{}: {e}", target.display()))
        });
        Ok(())
    }

    /// Runs `job` on the writer thread once every write queued before it is done (its error, if
    /// any, is reported like a write's).
    pub fn after_writes(&self, job: impl FnOnce() -> Result<(), String> + Send + 'static) {
        self.queue_job(None, job);
    }

    fn queue_job(
        &self,
        path: Option<PathBuf>,
        work: impl FnOnce() -> Result<(), String> + Send + 'static,
    ) {
        self.queue.add(path.clone());
        let queue = self.queue.clone();
        writer().submit(Box::new(move || {
            // Counted done even if it panics, so that no one waits for it forever.
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work))
                .unwrap_or_else(|_| Err("a queued write panicked".into()));
            queue.done(path.as_deref(), result);
        }));
    }

    /// Waits until every queued write and job is done; returns the first error among them.
    pub fn wait(&self) -> Result<(), StorageError> {
        self.queue.wait_idle();
        self.queue.check()
    }

    /// Waits for the queue when `key` is in it (so that operations on one key keep their order).
    fn wait_for(&self, key: &StoreKey) -> Result<(), StorageError> {
        if self.queue.holds(&self.base.join(key.as_str())) {
            self.wait()?;
        }
        Ok(())
    }

    /// Brings `key` from the store's origin when the folder is a working copy
    /// ([`crate::origin`]) that does not hold it yet.
    pub fn fetch(&self, key: &StoreKey) -> Result<(), StorageError> {
        crate::origin::fetch_if_remote(&self.base.join(key.as_str()))?;
        Ok(())
    }

    /// Writes `value` whole at `key`: into a temporary file renamed into place, its writeback
    /// started but not waited for.
    pub fn write_value(&self, key: &StoreKey, value: &[u8]) -> Result<(), StorageError> {
        self.write_now(key, Source::Bytes(value))
    }

    /// [`Self::write_value`] from an aligned buffer's first `len` bytes, written with
    /// `O_DIRECT` where the file system takes it (as [`Self::write_later`] does, but before this
    /// returns, on the calling thread).
    pub fn write_aligned(
        &self,
        key: &StoreKey,
        buffer: &AlignedBuffer,
        len: usize,
    ) -> Result<(), StorageError> {
        self.write_now(key, Source::Aligned(buffer, len))
    }

    fn write_now(&self, key: &StoreKey, source: Source<'_>) -> Result<(), StorageError> {
        self.wait_for(key)?;
        let path = self.base.join(key.as_str());
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        write_whole(&path, source)?;
        Ok(())
    }
}

impl ReadableStorageTraits for UnsyncedFilesystem {
    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        self.wait()?;
        if !crate::seal::is_metadata(key.as_str()) {
            self.fetch(key)?;
            return self.inner.get_partial_many(key, byte_ranges);
        }
        // A document is verified whole, then cut into the ranges asked for.
        let Some(bytes) = self.metadata(key)? else {
            return Ok(None);
        };
        let len = bytes.len() as u64;
        let key = key.clone();
        Ok(Some(Box::new(byte_ranges.map(move |r| {
            let (start, end) = match r {
                ByteRange::FromStart(at, None) => (Some(at), Some(len)),
                ByteRange::FromStart(at, Some(n)) => (Some(at), at.checked_add(n)),
                ByteRange::Suffix(n) => (len.checked_sub(n), Some(len)),
            };
            match (start, end) {
                (Some(a), Some(b)) if a <= b && b <= len => Ok(bytes.slice(a as usize..b as usize)),
                _ => Err(StorageError::Other(format!(
                    "{key}: byte range {r:?} outside its {len} bytes"
                ))),
            }
        }))))
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        self.wait()?;
        self.fetch(key)?;
        self.inner.size_key(key)
    }

    fn supports_get_partial(&self) -> bool {
        self.inner.supports_get_partial()
    }
}

impl ListableStorageTraits for UnsyncedFilesystem {
    fn list(&self) -> Result<StoreKeys, StorageError> {
        self.wait()?;
        self.inner.list()
    }

    fn list_prefix(&self, prefix: &StorePrefix) -> Result<StoreKeys, StorageError> {
        self.wait()?;
        self.inner.list_prefix(prefix)
    }

    fn list_dir(&self, prefix: &StorePrefix) -> Result<StoreKeysPrefixes, StorageError> {
        self.wait()?;
        self.inner.list_dir(prefix)
    }

    fn size_prefix(&self, prefix: &StorePrefix) -> Result<u64, StorageError> {
        self.wait()?;
        self.inner.size_prefix(prefix)
    }
}

impl WritableStorageTraits for UnsyncedFilesystem {
    fn set(&self, key: &StoreKey, value: Bytes) -> Result<(), StorageError> {
        if crate::seal::is_metadata(key.as_str()) {
            let sealed = crate::seal::seal(&value)
                .map_err(|problem| StorageError::Other(format!("{key}: {problem}")))?;
            return self.write_value(key, &sealed);
        }
        self.write_value(key, &value)
    }

    fn set_partial_many(
        &self,
        key: &StoreKey,
        offset_values: OffsetBytesIterator,
    ) -> Result<(), StorageError> {
        self.wait()?;
        self.inner.set_partial_many(key, offset_values)
    }

    fn erase(&self, key: &StoreKey) -> Result<(), StorageError> {
        self.wait_for(key)?;
        self.inner.erase(key)
    }

    fn erase_prefix(&self, prefix: &StorePrefix) -> Result<(), StorageError> {
        self.wait()?;
        self.inner.erase_prefix(prefix)
    }

    fn supports_set_partial(&self) -> bool {
        self.inner.supports_set_partial()
    }
}

/// Hands a written file to a background thread that syncs its data, so that by the time the
/// store's final sync runs (`Store::mark_complete`, which still syncs every file and is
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
/// the final sync (`Store::mark_complete`) finds most of an ingest already on disk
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

/// What [`write_whole`] writes: plain bytes, or the first `len` bytes of a page-aligned buffer
/// (which may go with `O_DIRECT`, in whole pages).
enum Source<'a> {
    Bytes(&'a [u8]),
    Aligned(&'a AlignedBuffer, usize),
}

/// Writes a value as the whole of `path`: into a temporary file renamed into place (removed if
/// the rename fails), synced later by the background thread. An aligned source is written with
/// `O_DIRECT` (whole pages, then truncated) where the file system takes it; anything else, or an
/// aligned write the file system refuses, goes through the page cache with its writeback started.
fn write_whole(path: &Path, source: Source<'_>) -> std::io::Result<()> {
    let temp = crate::durable::temp_path(path);
    let bytes = match source {
        Source::Bytes(b) => b,
        Source::Aligned(buffer, len) => &buffer.bytes()[..len],
    };
    let direct = match source {
        Source::Aligned(buffer, len) => open_direct(&temp).and_then(|mut f| {
            match f.write_all(&buffer.bytes()[..len.div_ceil(PAGE) * PAGE]) {
                Ok(()) => Some(f.set_len(len as u64).map(|()| f)),
                // The file system took the flag but not this write (its alignment, say).
                Err(e) if e.raw_os_error() == Some(libc::EINVAL) => None,
                Err(e) => Some(Err(e)),
            }
        }),
        Source::Bytes(_) => None,
    };
    let f = match direct {
        Some(f) => f?,
        None => {
            let mut f = std::fs::File::create(&temp)?;
            f.write_all(bytes)?;
            start_writeback(&f);
            f
        }
    };
    if let Err(e) = std::fs::rename(&temp, path) {
        let _ = std::fs::remove_file(&temp);
        return Err(e);
    }
    sync_later(f);
    Ok(())
}

/// The file created for writing with `O_DIRECT`, or None where that cannot be had.
fn open_direct(path: &Path) -> Option<std::fs::File> {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::OpenOptionsExt;
        std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .custom_flags(libc::O_DIRECT)
            .open(path)
            .ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = path;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aligned::spare_buffer;
    use std::sync::Mutex;

    fn filled(len: usize, seed: u8) -> AlignedBuffer {
        let mut b = spare_buffer();
        b.reserve(len);
        for (i, v) in b.bytes_mut()[..len].iter_mut().enumerate() {
            *v = (i as u8).wrapping_mul(31).wrapping_add(seed);
        }
        b
    }

    #[test]
    fn queued_writes_land_whole_in_order_before_reads_and_jobs() {
        let dir = tempfile::tempdir().unwrap();
        let fs = UnsyncedFilesystem::new(dir.path()).unwrap();
        let key = StoreKey::new("a/c/0/0/0").unwrap();
        // Lengths off the page size (truncated after a whole-page O_DIRECT write), then the same
        // key rewritten shorter: the last write wins and nothing of the first is left.
        let (first, second) = (3 * PAGE + 123, PAGE - 5);
        fs.write_later(&key, filled(first, 1), first).unwrap();
        fs.write_later(&key, filled(second, 2), second).unwrap();
        let seen = Arc::new(Mutex::new(None));
        let (path, s) = (dir.path().join("a/c/0/0/0"), seen.clone());
        fs.after_writes(move || {
            *s.lock().unwrap() = Some(std::fs::read(&path).map_err(|e| e.to_string())?);
            Ok(())
        });
        // A read waits for the queue.
        let size = fs.size_key(&key).unwrap();
        assert_eq!(size, Some(second as u64));
        fs.wait().unwrap();
        let want = filled(second, 2).bytes()[..second].to_vec();
        assert_eq!(seen.lock().unwrap().as_deref(), Some(&want[..]));
        assert_eq!(std::fs::read(dir.path().join("a/c/0/0/0")).unwrap(), want);
        // An erase after a queued write erases it.
        fs.write_later(&key, filled(100, 3), 100).unwrap();
        fs.erase(&key).unwrap();
        fs.wait().unwrap();
        assert!(!dir.path().join("a/c/0/0/0").exists());
    }

    #[test]
    fn a_failed_queued_write_is_reported() {
        let dir = tempfile::tempdir().unwrap();
        // A file where the shard's folder would go: the write cannot happen.
        std::fs::write(dir.path().join("x"), b"in the way").unwrap();
        let fs = UnsyncedFilesystem::new(dir.path()).unwrap();
        let key = StoreKey::new("x/c/0").unwrap();
        let err = match fs.write_later(&key, filled(10, 0), 10) {
            Err(e) => e.to_string(),
            Ok(()) => fs.wait().unwrap_err().to_string(),
        };
        assert!(err.contains('x'), "{err}");
        // A folder (not empty) where the shard would go: the queued write fails on the writer
        // thread, and the store reports it, naming the shard, at the next write and at wait.
        std::fs::create_dir_all(dir.path().join("d/c/0/inside")).unwrap();
        let fs = UnsyncedFilesystem::new(dir.path()).unwrap();
        let key = StoreKey::new("d/c/0").unwrap();
        fs.write_later(&key, filled(10, 0), 10).unwrap();
        let err = fs.wait().unwrap_err().to_string();
        assert!(err.contains("d/c/0"), "{err}");
        assert!(fs.write_later(&key, filled(10, 0), 10).is_err());
        // A job that fails is reported by wait, naming what it said.
        let fs = UnsyncedFilesystem::new(dir.path()).unwrap();
        fs.after_writes(|| Err("the journal could not be saved".into()));
        let err = fs.wait().unwrap_err().to_string();
        assert!(err.contains("journal could not be saved"), "{err}");
    }
}
