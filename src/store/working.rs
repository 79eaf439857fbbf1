//! A remote store's local working copy: a temporary folder the store's code reads and writes as
//! it would any store, filled from object storage on demand (each file whole, once, through
//! [`bricks::origin`]) and written back by [`WorkingCopy::push`]: every file the command
//! created or changed uploaded whole, the keys that mark progress (a task's record, the store's
//! root document) last, then the moves and removals the command made.
//!
//! The folder holds only what the command touched: a task's block of shards and its halo, the
//! metadata documents, the plan and records. It is deleted when the copy drops.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use serde::Serialize;

use super::remote::{Remote, RemoteError, Requests};

/// Each file brought from the remote: its length and checksum as it arrived.
type Pulled = Arc<Mutex<HashMap<String, (u64, u32)>>>;

/// The origin the bricks crate fetches from.
struct Fetcher {
    remote: Arc<Remote>,
    pulled: Pulled,
}

impl bricks::origin::Origin for Fetcher {
    fn fetch(&self, key: &str) -> Result<Option<Vec<u8>>, String> {
        let bytes = self.remote.get(key).map_err(|e| e.to_string())?;
        if let Some(b) = &bytes {
            self.pulled
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(key.to_string(), (b.len() as u64, crc32c::crc32c(b)));
        }
        Ok(bytes)
    }
}

/// A remote store's working copy, registered as a working copy of it while this lives.
pub struct WorkingCopy {
    remote: Arc<Remote>,
    root: PathBuf,
    pulled: Pulled,
    _registration: bricks::origin::Registration,
    /// Last: the folder goes once the registration has.
    _base: Scratch,
}

/// What a push sent, what the command fetched (documents: metadata, the plan and records;
/// data: shards and chunks), and every request of the command.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct Pushed {
    pub uploaded: u64,
    pub copied: u64,
    pub deleted: u64,
    pub fetched_documents: u64,
    pub fetched_document_bytes: u64,
    pub fetched_data: u64,
    pub fetched_data_bytes: u64,
    pub requests: Requests,
}

/// What a push does beside uploading the changed files.
#[derive(Default)]
pub struct Push<'a> {
    /// Uploaded after everything else, in this order (the keys that mark progress).
    pub last: &'a [String],
    /// Folders the command moved (`from` → `to`, relative keys): the remote objects under
    /// `from` the copy never held are copied on the server, and whatever else `to` held
    /// remotely is deleted.
    pub moved: &'a [(String, String)],
    /// Folders the command removed: deleted remotely after everything else.
    pub removed: &'a [String],
    /// Folders the command made anew: the remote objects under them that the copy does not
    /// hold (an older version's) are deleted before anything is uploaded.
    pub replaced: &'a [String],
}

impl WorkingCopy {
    /// A new, empty working copy of `remote`'s store, in a [`Scratch`] folder.
    pub fn new(remote: Arc<Remote>) -> Result<WorkingCopy, RemoteError> {
        let base = Scratch::new().map_err(|e| RemoteError::Request {
            url: remote.url().to_string(),
            problem: format!("cannot create the working copy: {e}"),
        })?;
        let name = remote
            .url()
            .prefix
            .rsplit('/')
            .next()
            .unwrap_or("store")
            .to_string();
        let root = base.path().join(name);
        let pulled = Pulled::default();
        let fetcher = Fetcher {
            remote: remote.clone(),
            pulled: pulled.clone(),
        };
        let registration = bricks::origin::register(&root, Arc::new(fetcher));
        Ok(WorkingCopy {
            remote,
            _base: base,
            root,
            pulled,
            _registration: registration,
        })
    }

    /// The store's folder in the copy (absent until something is fetched or written).
    pub fn path(&self) -> &Path {
        &self.root
    }

    pub fn remote(&self) -> &Remote {
        &self.remote
    }

    /// Brings the file at `rel` (when the remote has it); returns whether it is here now.
    pub fn pull(&self, rel: &str) -> Result<bool, RemoteError> {
        bricks::origin::ensure_local(&self.root.join(rel)).map_err(|e| RemoteError::Request {
            url: self.remote.url().to_string(),
            problem: e.to_string(),
        })
    }

    /// Records the metadata documents the copy holds now in `seisocc_tasks/documents.json`
    /// (uploaded by the next push), for the commands that follow to fetch all at once
    /// ([`Target::open`]) rather than one request at a time as they are read.
    pub fn write_documents(&self) -> Result<(), RemoteError> {
        let fail = |e: std::io::Error| RemoteError::Request {
            url: self.remote.url().to_string(),
            problem: format!("cannot write the documents' list: {e}"),
        };
        let mut docs: Vec<String> = files(&self.root)
            .map_err(fail)?
            .into_iter()
            .filter(|k| k.ends_with("zarr.json"))
            .collect();
        docs.sort();
        let path = self.root.join(documents_key());
        std::fs::create_dir_all(path.parent().expect("under the tasks' folder")).map_err(fail)?;
        std::fs::write(&path, serde_json::to_vec(&docs).expect("serialisable")).map_err(fail)
    }

    /// Fetches the documents [`WorkingCopy::write_documents`] listed, 16 at a time.
    fn prefetch_documents(&self) -> Result<(), RemoteError> {
        if !self.pull(&documents_key())? {
            return Ok(());
        }
        let text = std::fs::read(self.root.join(documents_key())).unwrap_or_default();
        let docs: Vec<String> = serde_json::from_slice(&text).unwrap_or_default();
        let paths: Vec<PathBuf> = docs
            .iter()
            .filter(|k| !k.split('/').any(|p| p == ".." || p.is_empty()))
            .map(|k| self.root.join(k))
            .collect();
        bricks::origin::prefetch(&paths, 16).map_err(|e| RemoteError::Request {
            url: self.remote.url().to_string(),
            problem: e.to_string(),
        })
    }

    /// Claims the first task of `tasks` that has no record on the server and no claim younger
    /// than `lease` seconds: its claim object (`seisocc_tasks/claims/task-NNNNNN.json`: host,
    /// process, time) is created only where none is (`If-None-Match: *`), so two runners never
    /// claim one task at once; an older claim (a runner killed, or slower than the lease) is
    /// deleted and claimed anew. A task run twice all the same writes the same bytes. `None`:
    /// every task is done or claimed.
    pub fn claim_next(&self, tasks: usize, lease: u64) -> Result<Option<Claim<'_>>, RemoteError> {
        let listed = self.remote.list(super::tasks::TASKS_DIR)?;
        let now = unix_now();
        for i in 0..tasks {
            if listed.contains_key(&super::tasks::record_key(i)) {
                continue;
            }
            let key = claim_key(i);
            if listed.contains_key(&key) {
                let age = self
                    .remote
                    .get(&key)?
                    .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                    .and_then(|v| v["claimed_at"].as_u64())
                    .map_or(u64::MAX, |t| now.saturating_sub(t));
                if age < lease {
                    continue;
                }
                self.remote.delete(&key)?;
            }
            let body = serde_json::json!({
                "task": i,
                "host": hostname(),
                "pid": std::process::id(),
                "claimed_at": now,
            });
            if self.remote.put_new(&key, body.to_string().into_bytes())? {
                return Ok(Some(Claim {
                    copy: self,
                    task: i,
                }));
            }
        }
        Ok(None)
    }

    /// Brings every file under `rel/`; returns how many.
    pub fn pull_prefix(&self, rel: &str) -> Result<usize, RemoteError> {
        let keys = self.remote.list(rel)?;
        use rayon::prelude::*;
        keys.par_iter()
            .map(|(k, _)| self.pull(k))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(keys.len())
    }

    /// Writes back what the command changed ([`Push`]).
    pub fn push(&self, push: Push<'_>) -> Result<Pushed, RemoteError> {
        use rayon::prelude::*;
        let pulled = self
            .pulled
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        let here = files(&self.root).map_err(|e| RemoteError::Request {
            url: self.remote.url().to_string(),
            problem: format!("cannot list the working copy {}: {e}", self.root.display()),
        })?;
        let is_changed = |k: &String| match (pulled.get(k), std::fs::read(self.root.join(k))) {
            (Some(&(len, crc)), Ok(b)) => b.len() as u64 != len || crc32c::crc32c(&b) != crc,
            _ => true,
        };
        let changed: Vec<&String> = here
            .iter()
            .filter(|k| !push.last.contains(k) && is_changed(k))
            .collect();
        let mut deleted = 0u64;
        for prefix in push.replaced {
            let old: Vec<String> = self
                .remote
                .list(prefix)?
                .into_keys()
                .filter(|k| !here.contains(k))
                .collect();
            old.par_iter().try_for_each(|k| self.remote.delete(k))?;
            deleted += old.len() as u64;
        }
        let upload = |k: &String| -> Result<(), RemoteError> {
            let path = self.root.join(k);
            let bytes = std::fs::read(&path).map_err(|e| RemoteError::Request {
                url: self.remote.url().to_string(),
                problem: format!("cannot read {}: {e}", path.display()),
            })?;
            self.remote.put(k, bytes)
        };
        changed.par_iter().try_for_each(|k| upload(k))?;
        let mut pushed = Pushed {
            uploaded: changed.len() as u64,
            deleted,
            ..Pushed::default()
        };
        let mut stale_prefixes = Vec::new();
        for (from, to) in push.moved {
            let source = self.remote.list(from)?;
            let target = self.remote.list(to)?;
            let mut kept: HashSet<String> = here
                .iter()
                .filter(|k| k.starts_with(&format!("{to}/")))
                .cloned()
                .collect();
            let copies: Vec<(String, String)> = source
                .keys()
                .filter_map(|k| {
                    let moved = format!("{to}{}", &k[from.len()..]);
                    (!kept.contains(&moved)).then(|| (k.clone(), moved))
                })
                .collect();
            copies
                .par_iter()
                .try_for_each(|(f, t)| self.remote.copy(f, t))?;
            pushed.copied += copies.len() as u64;
            kept.extend(copies.into_iter().map(|(_, t)| t));
            let stale: Vec<&String> = target.keys().filter(|k| !kept.contains(*k)).collect();
            stale.par_iter().try_for_each(|k| self.remote.delete(k))?;
            pushed.deleted += stale.len() as u64;
            stale_prefixes.push(from.clone());
        }
        for k in push.last {
            if here.contains(k) && is_changed(k) {
                upload(k)?;
                pushed.uploaded += 1;
            }
        }
        for prefix in stale_prefixes.iter().chain(push.removed) {
            let gone: Vec<String> = self.remote.list(prefix)?.into_keys().collect();
            gone.par_iter().try_for_each(|k| self.remote.delete(k))?;
            pushed.deleted += gone.len() as u64;
        }
        for (k, (len, _)) in &pulled {
            if k.ends_with("zarr.json") || k.starts_with(super::tasks::TASKS_DIR) {
                pushed.fetched_documents += 1;
                pushed.fetched_document_bytes += len;
            } else {
                pushed.fetched_data += 1;
                pushed.fetched_data_bytes += len;
            }
        }
        pushed.requests = self.remote.requests();
        Ok(pushed)
    }
}

/// A temporary folder of this process's (under `SEISOCC_WORK_DIR` when it is set, else the
/// system's temporary folder), deleted when dropped; one a killed process left is deleted by
/// the next one made.
pub struct Scratch(PathBuf);

impl Scratch {
    pub fn new() -> std::io::Result<Scratch> {
        let parent = std::env::var_os("SEISOCC_WORK_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        remove_abandoned(&parent);
        let dir = parent.join(format!("seisocc-work-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", dir.display())))?;
        Ok(Scratch(dir))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A task claimed on the server by [`WorkingCopy::claim_next`]: released (its claim object
/// deleted) once the task's record is up, by [`Claim::release`].
pub struct Claim<'a> {
    copy: &'a WorkingCopy,
    pub task: usize,
}

impl Claim<'_> {
    pub fn release(self) -> Result<(), RemoteError> {
        self.copy.remote.delete(&claim_key(self.task))
    }
}

fn claim_key(i: usize) -> String {
    format!("{}/claims/task-{i:06}.json", super::tasks::TASKS_DIR)
}

fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

/// The list of a plan's metadata documents (`WorkingCopy::write_documents`).
fn documents_key() -> String {
    format!("{}/documents.json", super::tasks::TASKS_DIR)
}

/// Removes the working copies that killed commands left in `parent` (named by their process,
/// which no longer runs).
fn remove_abandoned(parent: &Path) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix("seisocc-work-")
            .and_then(|rest| rest.split('-').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// Every file under `root` as a `/`-separated relative key, but a writer's locks and partial
/// files (which are the copy's own, never the store's content).
fn files(root: &Path) -> std::io::Result<HashSet<String>> {
    let mut out = HashSet::new();
    if !root.exists() {
        return Ok(out);
    }
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir)? {
            let entry = entry?;
            let path = entry.path();
            if entry.file_type()?.is_dir() {
                stack.push(path);
                continue;
            }
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".lock") || name.contains(".partial-") {
                continue;
            }
            if let Ok(rel) = path.strip_prefix(root) {
                out.insert(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    Ok(out)
}

/// A store named on the command line: a local folder, or a remote store's working copy.
pub enum Target {
    Local(PathBuf),
    Remote(WorkingCopy),
}

impl Target {
    /// The store at `store` (a path, `file://…` or `s3://…`; [`super::remote::Location`]),
    /// with `endpoint` for an S3-compatible server. A remote store's root document and plan
    /// are brought at once (two requests), the rest as the command reads it.
    pub fn open(store: &Path, endpoint: Option<&str>) -> Result<Target, RemoteError> {
        match super::remote::Location::parse(&store.to_string_lossy())? {
            super::remote::Location::Local(p) => Ok(Target::Local(p)),
            super::remote::Location::S3(url) => {
                let copy = WorkingCopy::new(Remote::connect(&url, endpoint)?)?;
                copy.pull("zarr.json")?;
                if copy.pull(&super::tasks::plan_key())? {
                    copy.prefetch_documents()?;
                }
                Ok(Target::Remote(copy))
            }
        }
    }

    /// The folder the command works in.
    pub fn path(&self) -> &Path {
        match self {
            Target::Local(p) => p,
            Target::Remote(c) => c.path(),
        }
    }

    /// The store as its user named it (a path or URL), for messages and summaries.
    pub fn name(&self) -> String {
        match self {
            Target::Local(p) => p.display().to_string(),
            Target::Remote(c) => c.remote().url().to_string(),
        }
    }

    pub fn working(&self) -> Option<&WorkingCopy> {
        match self {
            Target::Local(_) => None,
            Target::Remote(c) => Some(c),
        }
    }

    /// Writes back what the command changed (nothing to do for a local store).
    pub fn push(&self, push: Push<'_>) -> Result<Option<Pushed>, RemoteError> {
        self.working().map(|c| c.push(push)).transpose()
    }
}
