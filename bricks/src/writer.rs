//! The store's writer thread: one thread, shared by every store, that runs queued jobs in order
//! (the file system's shard writes from page-aligned buffers, and the jobs queued behind them).
//! Each store counts what it has queued (`Queue`), so that its users can wait for it and hear of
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
