//! Stores whose files live elsewhere (object storage): a local folder is the store's working
//! copy, and a file the store reads that the folder does not hold yet is fetched whole from the
//! store's origin first, once, into the folder.
//!
//! The crate's guarantees (sealed metadata, verified reads, whole-file writes) are all made over
//! a local file system; an origin only fills that file system on demand, so every read path of
//! the crate works unchanged on a store whose shards are in object storage, and each shard a
//! reader needs crosses the network once. Writing back what changed is the origin's owner's
//! work (seisocc's `store::remote`), not the crate's.
//!
//! An origin is registered for a folder ([`register`]); every read of the crate first asks for
//! its file ([`fetch_if_remote`]: `fs.rs` for zarrs' reads, `versions.rs` before a shard's
//! stamp; [`ensure_local`] where a file's existence is asked, `store.rs`). A file the origin
//! does not have is remembered as absent, so that a store's empty shards cost one request
//! each, not one per read. A process with no working copy pays one atomic load per read.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock, RwLock};

/// Where a working copy's files come from.
pub trait Origin: Send + Sync {
    /// The whole file at `key` (a `/`-separated path under the store's folder), or `None` when
    /// the origin has no such file.
    fn fetch(&self, key: &str) -> Result<Option<Vec<u8>>, String>;
}

/// One key's fetch, done by the first reader that asks (whether the origin had it).
type Fetch = Arc<OnceLock<Result<bool, String>>>;

/// A registered working copy: its folder, its origin, and each key's fetch.
struct Copy {
    root: PathBuf,
    origin: Arc<dyn Origin>,
    fetches: Mutex<HashMap<String, Fetch>>,
}

/// How many working copies are registered: reads of a process with none skip the lookup.
static REGISTERED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn copies() -> &'static RwLock<Vec<Arc<Copy>>> {
    static COPIES: OnceLock<RwLock<Vec<Arc<Copy>>>> = OnceLock::new();
    COPIES.get_or_init(RwLock::default)
}

/// Makes `root` a working copy of `origin` until the guard drops.
pub fn register(root: &Path, origin: Arc<dyn Origin>) -> Registration {
    let copy = Arc::new(Copy {
        root: root.to_path_buf(),
        origin,
        fetches: Mutex::default(),
    });
    copies()
        .write()
        .unwrap_or_else(|e| e.into_inner())
        .push(copy.clone());
    REGISTERED.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    Registration { copy }
}

/// Keeps a folder registered as a working copy; dropping it unregisters the folder.
pub struct Registration {
    copy: Arc<Copy>,
}

impl Drop for Registration {
    fn drop(&mut self) {
        copies()
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|c| !Arc::ptr_eq(c, &self.copy));
        REGISTERED.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

/// [`ensure_local`] where a working copy is registered; nothing at all (not even a look at the
/// disk) in a process with none: what every read of the crate calls first.
pub fn fetch_if_remote(path: &Path) -> std::io::Result<()> {
    if REGISTERED.load(std::sync::atomic::Ordering::Relaxed) > 0 {
        ensure_local(path)?;
    }
    Ok(())
}

/// Brings the file at `path` into its working copy from the origin when `path` is under a
/// registered folder and not there yet. Returns whether the file exists locally now (also
/// `true` for paths under no working copy that exist). An origin's failure is an I/O error
/// naming the key.
pub fn ensure_local(path: &Path) -> std::io::Result<bool> {
    if path.exists() {
        return Ok(true);
    }
    let copy = {
        let all = copies().read().unwrap_or_else(|e| e.into_inner());
        match all.iter().find(|c| path.starts_with(&c.root)) {
            Some(c) => c.clone(),
            None => return Ok(false),
        }
    };
    let key = match path.strip_prefix(&copy.root) {
        Ok(k) => k.to_string_lossy().replace('\\', "/"),
        Err(_) => return Ok(false),
    };
    if key.is_empty() {
        return Ok(true);
    }
    let once = copy
        .fetches
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(key.clone())
        .or_default()
        .clone();
    // Concurrent readers of one key wait for the first one's fetch.
    let fetched = once.get_or_init(|| {
        let Some(bytes) = copy.origin.fetch(&key)? else {
            return Ok(false);
        };
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        let temp = crate::durable::temp_path(path);
        std::fs::write(&temp, &bytes)
            .and_then(|()| std::fs::rename(&temp, path))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(true)
    });
    match fetched {
        // A file fetched and then removed by the store's own writer stays removed.
        Ok(_) => Ok(path.exists()),
        Err(e) => Err(std::io::Error::other(format!("{key}: {e}"))),
    }
}

/// [`ensure_local`] for each of `paths`, up to `concurrency` at a time: what a reader that
/// knows what it will read asks for first, so that a store whose origin answers each request
/// after tens of milliseconds is not read one request at a time.
pub fn prefetch(paths: &[PathBuf], concurrency: usize) -> std::io::Result<()> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let first_error = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..concurrency.clamp(1, paths.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(path) = paths.get(i) else {
                    return;
                };
                if let Err(e) = ensure_local(path) {
                    first_error
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .get_or_insert(e);
                    return;
                }
            });
        }
    });
    match first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    struct Counting(AtomicUsize);

    impl Origin for Counting {
        fn fetch(&self, key: &str) -> Result<Option<Vec<u8>>, String> {
            self.0.fetch_add(1, Ordering::SeqCst);
            match key {
                "a/b" => Ok(Some(b"bytes".to_vec())),
                "bad" => Err("refused".into()),
                _ => Ok(None),
            }
        }
    }

    #[test]
    fn fetches_each_key_once_and_remembers_absence() {
        let dir = tempfile::tempdir().unwrap();
        let origin = Arc::new(Counting(AtomicUsize::new(0)));
        let guard = register(dir.path(), origin.clone());
        let threads: Vec<_> = (0..8)
            .map(|_| {
                let p = dir.path().join("a/b");
                std::thread::spawn(move || ensure_local(&p).unwrap())
            })
            .collect();
        assert!(threads.into_iter().all(|t| t.join().unwrap()));
        assert_eq!(std::fs::read(dir.path().join("a/b")).unwrap(), b"bytes");
        assert!(!ensure_local(&dir.path().join("missing")).unwrap());
        assert!(!ensure_local(&dir.path().join("missing")).unwrap());
        assert_eq!(origin.0.load(Ordering::SeqCst), 2);
        let e = ensure_local(&dir.path().join("bad")).unwrap_err();
        assert!(e.to_string().contains("bad: refused"), "{e}");
        let many: Vec<PathBuf> = (0..5).map(|i| dir.path().join(format!("m{i}"))).collect();
        prefetch(&many, 3).unwrap();
        assert_eq!(origin.0.load(Ordering::SeqCst), 8);
        assert!(
            prefetch(&[dir.path().join("bad")], 3).is_err(),
            "a failure is remembered"
        );
        drop(guard);
        assert!(!ensure_local(&dir.path().join("other")).unwrap());
        assert_eq!(origin.0.load(Ordering::SeqCst), 8);
    }
}
