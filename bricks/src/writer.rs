//! The store's writer thread: shards handed over whole in a page-aligned buffer
//! ([`crate::fs::UnsyncedFilesystem::write_later`]) are written one after another, with
//! `O_DIRECT` where the file system takes it, and jobs queued behind them
//! ([`crate::fs::UnsyncedFilesystem::after_writes`]) run once every write before them is done.
//! Each store counts what it has queued ([`Queue`]), so that its users can wait for it and hear of
//! its errors.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Condvar, Mutex};

use zarrs::storage::StorageError;

/// One store's queued writes and jobs: how many are pending, which files, the first error.
#[derive(Debug, Default)]
pub(crate) struct Queue {
    state: Mutex<QueueState>,
    idle: Condvar,
}

#[derive(Debug, Default)]
struct QueueState {
    pending: usize,
    paths: HashMap<PathBuf, usize>,
    error: Option<String>,
}

impl Queue {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn add(&self, path: Option<PathBuf>) {
        let mut s = self.lock();
        s.pending += 1;
        if let Some(p) = path {
            *s.paths.entry(p).or_default() += 1;
        }
    }

    pub(crate) fn done(&self, path: Option<&Path>, result: Result<(), String>) {
        let mut s = self.lock();
        s.pending -= 1;
        if let Some(p) = path {
            if let Some(n) = s.paths.get_mut(p) {
                *n -= 1;
                if *n == 0 {
                    s.paths.remove(p);
                }
            }
        }
        if let Err(e) = result {
            s.error.get_or_insert(e);
        }
        if s.pending == 0 {
            self.idle.notify_all();
        }
    }

    pub(crate) fn holds(&self, path: &Path) -> bool {
        self.lock().paths.contains_key(path)
    }

    pub(crate) fn wait_idle(&self) {
        let mut s = self.lock();
        while s.pending > 0 {
            s = self.idle.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }

    pub(crate) fn check(&self) -> Result<(), StorageError> {
        match &self.lock().error {
            Some(e) => Err(StorageError::Other(format!("a queued write failed: {e}"))),
            None => Ok(()),
        }
    }
}

pub(crate) type Job = Box<dyn FnOnce() + Send>;

/// The writer thread's queue (shared by every store, run in order). Bounded: encoders wait
/// rather than pile up shards in memory when the disk is slower than they are.
pub(crate) struct Writer {
    tx: Option<std::sync::mpsc::SyncSender<Job>>,
}

impl Writer {
    pub(crate) fn submit(&self, job: Job) {
        match &self.tx {
            Some(tx) => {
                if let Err(std::sync::mpsc::SendError(job)) = tx.send(job) {
                    job();
                }
            }
            // No thread could be started: the job runs here, in order all the same.
            None => job(),
        }
    }
}

pub(crate) fn writer() -> &'static Writer {
    use std::sync::OnceLock;
    static WRITER: OnceLock<Writer> = OnceLock::new();
    WRITER.get_or_init(|| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(2);
        let started = std::thread::Builder::new()
            .name("bricks-write".into())
            .spawn(move || {
                for job in rx {
                    job();
                }
            });
        Writer {
            tx: started.ok().map(|_| tx),
        }
    })
}

/// A page-aligned byte buffer (what `O_DIRECT` needs), grown in whole pages, never shrunk.
#[derive(Default)]
pub struct AlignedBuffer {
    pages: Vec<Page>,
}

#[derive(Clone, Copy)]
#[repr(C, align(4096))]
struct Page([u8; PAGE]);

pub(crate) const PAGE: usize = 4096;

impl AlignedBuffer {
    /// Makes room for at least `len` bytes (new bytes are zero).
    pub fn reserve(&mut self, len: usize) {
        let pages = len.div_ceil(PAGE);
        if self.pages.len() < pages {
            self.pages.resize(pages, Page([0; PAGE]));
        }
    }

    /// All its bytes (a whole number of pages).
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: pages are plain bytes, contiguous in the Vec.
        unsafe { std::slice::from_raw_parts(self.pages.as_ptr().cast(), self.pages.len() * PAGE) }
    }

    pub fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as in `bytes`, borrowed mutably once.
        unsafe {
            std::slice::from_raw_parts_mut(self.pages.as_mut_ptr().cast(), self.pages.len() * PAGE)
        }
    }
}

/// Buffers back from the writer thread, for the next shard.
static SPARE: Mutex<Vec<AlignedBuffer>> = Mutex::new(Vec::new());

/// A buffer for a shard to be handed to [`UnsyncedFilesystem::write_later`]: one back from the
/// writer thread when there is one.
pub fn spare_buffer() -> AlignedBuffer {
    SPARE
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .pop()
        .unwrap_or_default()
}

pub(crate) fn recycle(buffer: AlignedBuffer) {
    let mut spare = SPARE.lock().unwrap_or_else(|p| p.into_inner());
    // Bounded by the shards ever in flight at once; more would only hold memory.
    if spare.len() < 8 {
        spare.push(buffer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fs::UnsyncedFilesystem;
    use std::sync::Arc;
    use zarrs::storage::{ReadableStorageTraits, StoreKey, WritableStorageTraits};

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
