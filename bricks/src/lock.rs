//! One writer per volume: the lock a writing command holds on `STORE/.NAME.lock` while it
//! writes volume NAME (or its staging copy), so that a second writer is refused instead of
//! deleting or overwriting the first one's files.
//!
//! The lock is the file's `flock(2)`, which the kernel releases when its process exits however
//! it exits, and the file holds a record of its owner (PID, host, command, start) for the
//! messages. A finished writer deletes the file; a file found unlocked with a record in it was
//! left by a writer that was killed, so its output may be unfinished: a *stale* lock, refused
//! unless the caller breaks it (`--break-lock`), which takes it over. A lock whose owner still
//! runs is never broken. Where the file system has no `flock` (some network file systems), the
//! record alone decides: it holds the lock while its PID still runs on this host (same boot,
//! same start time), or when it is another host's (which this one cannot look at).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::error::{BrickError, FileError, Result};

/// Who holds a lock.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Owner {
    pub pid: u32,
    pub host: String,
    /// The kernel's boot id (`/proc/sys/kernel/random/boot_id`): a PID is only meaningful
    /// within one boot.
    pub boot: String,
    /// The process's start time in clock ticks since boot (`/proc/PID/stat`), so that a reused
    /// PID is not taken for the owner.
    pub start: u64,
    pub command: String,
    /// Seconds since the Unix epoch when the lock was taken.
    pub since: u64,
}

impl Owner {
    /// This process.
    pub fn me() -> Owner {
        let pid = std::process::id();
        let command: String = std::env::args().collect::<Vec<_>>().join(" ");
        Owner {
            pid,
            host: host(),
            boot: boot_id(),
            start: start_ticks(pid).map_or(0, |(_, t)| t),
            command: command.chars().take(300).collect(),
            since: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        }
    }

    /// Whether the owner still runs, as far as this host can tell (`None`: another host, or
    /// no `/proc`).
    pub fn running(&self) -> Option<bool> {
        if self.host != host() || !Path::new("/proc/self/stat").exists() {
            return None;
        }
        if self.boot != boot_id() {
            return Some(false);
        }
        Some(match start_ticks(self.pid) {
            Some((state, start)) => start == self.start && !matches!(state, 'Z' | 'X'),
            None => false,
        })
    }

    /// "PID 123 on host h (seisocc occlusion …), since 2026-12-24 05:30:00 UTC".
    pub fn describe(&self) -> String {
        format!(
            "PID {} on host {} ({}), since {}",
            self.pid,
            self.host,
            self.command,
            utc(self.since)
        )
    }
}

/// A held lock: released (its file deleted) when dropped.
#[derive(Debug)]
pub struct WriteLock {
    path: PathBuf,
    /// Holds the flock; closed after `drop` deletes the file.
    _file: File,
    /// The owner this lock took over (a stale lock broken by the caller).
    pub broke: Option<Owner>,
}

impl Drop for WriteLock {
    fn drop(&mut self) {
        // Deleted while still held, so that nobody takes an unlinked file for the lock (a
        // writer that opened it before checks, once it holds it, that the path is still it).
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A lock file found in a store: its volume, its owner (`None`: unreadable) and whether that
/// owner still runs ([`Owner::running`]).
#[derive(Clone, Debug)]
pub struct Found {
    pub volume: String,
    pub owner: Option<Owner>,
    pub running: Option<bool>,
}

/// The lock files of the store at `store`, by volume name: the writers at work, and the stale
/// locks killed writers left. Looks at the records only (it takes no lock, so it never gets in a
/// writer's way).
pub fn list(store: &Path) -> Vec<Found> {
    let mut found: Vec<Found> = std::fs::read_dir(store)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let volume = volume_of(&name)?.to_string();
            let owner = std::fs::read(e.path())
                .ok()
                .and_then(|b| serde_json::from_slice::<Owner>(&b).ok());
            let running = match &owner {
                Some(o) => o.running(),
                // No record: a writer killed between creating the file and writing it, or
                // one in that instant now; only its flock tells them apart.
                None => unrecorded_held(&e.path()),
            };
            Some(Found {
                volume,
                owner,
                running,
            })
        })
        .collect();
    found.sort_by(|a, b| a.volume.cmp(&b.volume));
    found
}

/// The volume whose lock file is named `file` (`None`: not a lock file).
pub fn volume_of(file: &str) -> Option<&str> {
    file.strip_prefix('.')?.strip_suffix(".lock")
}

/// The lock file of volume `name` in the store at `store`.
pub fn lock_path(store: &Path, name: &str) -> PathBuf {
    store.join(format!(".{name}.lock"))
}

/// Takes the lock of volume `name` of the store at `store` for this process. Refused
/// ([`BrickError::Locked`]) while another process holds it, and when a killed writer left it
/// (stale) unless `break_stale`.
pub fn acquire(store: &Path, name: &str, break_stale: bool) -> Result<WriteLock> {
    let path = lock_path(store, name);
    let at = |action| FileError::at(&path, action);
    // A writer that releases the lock between our open and our flock leaves us a deleted
    // file: try again on the new one.
    for attempt in 0..8 {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(at("cannot open the lock file"))?;
        let locked = try_flock(&file);
        if !same_file(&file, &path) {
            continue;
        }
        let mut text = Vec::new();
        file.read_to_end(&mut text)
            .map_err(at("cannot read the lock file"))?;
        let blank = text.iter().all(u8::is_ascii_whitespace);
        let previous = (!blank).then(|| serde_json::from_slice::<Owner>(&text));
        if matches!(locked, Ok(false)) && blank && attempt + 1 < 8 {
            // Flocked with no record: a writer in the instant before it writes one, or a
            // reader's probe of a record-less file (`list`); both let go at once.
            std::thread::sleep(std::time::Duration::from_millis(20));
            continue;
        }
        let held = match (&locked, &previous) {
            (Ok(true), _) => false,
            (Ok(false), _) => true,
            // No flock here: the record alone decides.
            (Err(_), Some(Ok(owner))) => {
                owner.running().unwrap_or(true) && owner.pid != std::process::id()
            }
            (Err(_), _) => false,
        };
        if held {
            let who = match &previous {
                Some(Ok(owner)) => owner.describe(),
                _ => "another process".into(),
            };
            return Err(locked_error(
                &path,
                format!(
                    "volume '{name}' is being written by {who}: wait for it to finish or stop it"
                ),
            ));
        }
        let broke = match previous {
            None => None,
            Some(record) => {
                let who = match &record {
                    Ok(owner) => {
                        format!("by {}, which stopped without finishing", owner.describe())
                    }
                    Err(e) => format!("with an unreadable owner ({e})"),
                };
                if !break_stale {
                    return Err(locked_error(
                        &path,
                        format!("volume '{name}' has a stale lock, left {who}; its output may be unfinished: pass --break-lock to take it over"),
                    ));
                }
                record.ok()
            }
        };
        let record = serde_json::to_string(&Owner::me()).expect("serialisable");
        file.set_len(0).map_err(at("cannot write the lock file"))?;
        file.rewind().map_err(at("cannot write the lock file"))?;
        file.write_all(record.as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(at("cannot write the lock file"))?;
        return Ok(WriteLock {
            path,
            _file: file,
            broke,
        });
    }
    Err(locked_error(
        &path,
        format!("volume '{name}': its lock changed hands too often to be taken; try again"),
    ))
}

fn locked_error(path: &Path, problem: String) -> BrickError {
    BrickError::Locked {
        path: path.to_path_buf(),
        problem,
    }
}

/// Whether the lock file at `path`, which holds no owner's record, is flocked by a writer
/// (`None`: no flock here). Probed with a shared flock, released at once; a writer that meets
/// the probe in the instant between creating the file and locking it tries again
/// ([`acquire`]).
fn unrecorded_held(path: &Path) -> Option<bool> {
    let file = File::open(path).ok()?;
    #[cfg(unix)]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: a valid open descriptor; flock has no memory effects.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) };
        if rc == 0 {
            return Some(false);
        }
        match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::EWOULDBLOCK) => Some(true),
            _ => None,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        None
    }
}

/// `flock(LOCK_EX | LOCK_NB)`: Ok(true) taken, Ok(false) held by another open file, Err where
/// the file system has no flock.
#[cfg(unix)]
fn try_flock(file: &File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid open descriptor; flock has no memory effects.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EWOULDBLOCK) => Ok(false),
        _ => Err(e),
    }
}

#[cfg(not(unix))]
fn try_flock(_: &File) -> std::io::Result<bool> {
    Err(std::io::Error::other("no flock"))
}

/// Whether `path` still names the open `file` (it was not deleted and replaced meanwhile).
#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::env::var("HOSTNAME"))
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|b| b.trim().to_string())
        .unwrap_or_default()
}

/// A process's state letter and start time (ticks since boot), from `/proc/PID/stat`.
fn start_ticks(pid: u32) -> Option<(char, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command (which may hold spaces and parentheses): state is field 3,
    // the start time field 22.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let state = fields.first()?.chars().next()?;
    Some((state, fields.get(19)?.parse().ok()?))
}

/// Unix seconds as `YYYY-MM-DD HH:MM:SS UTC`.
fn utc(secs: u64) -> String {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's days-to-civil.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dead_pid() -> u32 {
        let mut child = std::process::Command::new("true")
            .spawn()
            .expect("spawn true");
        let pid = child.id();
        child.wait().expect("wait");
        pid
    }

    #[test]
    fn a_second_holder_is_refused_and_a_released_lock_is_free() {
        let dir = tempfile::tempdir().unwrap();
        let a = acquire(dir.path(), "occlusion", false).expect("free");
        // Another open file of the same process: flock is per open file, so this is refused.
        let e = acquire(dir.path(), "occlusion", true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is being written by PID"), "{e}");
        assert!(e.contains(&std::process::id().to_string()), "{e}");
        // Another volume of the same store is not locked.
        let other = acquire(dir.path(), "sweetness", false).expect("another volume");
        drop(a);
        assert!(!lock_path(dir.path(), "occlusion").exists());
        let again = acquire(dir.path(), "occlusion", false).expect("released");
        assert!(again.broke.is_none());
        drop((again, other));
    }

    #[test]
    fn a_killed_writers_lock_is_stale_and_broken_only_on_request() {
        let dir = tempfile::tempdir().unwrap();
        let mut owner = Owner::me();
        owner.pid = dead_pid();
        assert_eq!(owner.running(), Some(false));
        let path = lock_path(dir.path(), "occlusion");
        std::fs::write(&path, serde_json::to_string(&owner).unwrap()).unwrap();
        let e = acquire(dir.path(), "occlusion", false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("stale lock") && e.contains("--break-lock"),
            "{e}"
        );
        assert!(e.contains(&format!("PID {}", owner.pid)), "{e}");
        assert!(path.exists(), "a refused break leaves the lock");
        let lock = acquire(dir.path(), "occlusion", true).expect("broken");
        assert_eq!(lock.broke.as_ref().map(|o| o.pid), Some(owner.pid));
        let now: Owner = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(now.pid, std::process::id());
    }

    #[test]
    fn a_store_lists_its_writers_and_stale_locks() {
        let dir = tempfile::tempdir().unwrap();
        let held = acquire(dir.path(), "occlusion", false).unwrap();
        let mut dead = Owner::me();
        dead.pid = dead_pid();
        std::fs::write(
            lock_path(dir.path(), "sweetness"),
            serde_json::to_string(&dead).unwrap(),
        )
        .unwrap();
        let found = list(dir.path());
        let summary: Vec<_> = found
            .iter()
            .map(|f| {
                (
                    f.volume.as_str(),
                    f.owner.as_ref().map(|o| o.pid),
                    f.running,
                )
            })
            .collect();
        assert_eq!(
            summary,
            [
                ("occlusion", Some(std::process::id()), Some(true)),
                ("sweetness", Some(dead.pid), Some(false)),
            ]
        );
        drop(held);
    }

    #[test]
    fn an_unreadable_lock_is_stale_and_named() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(lock_path(dir.path(), "x"), b"\xff{not json").unwrap();
        let e = acquire(dir.path(), "x", false).unwrap_err().to_string();
        assert!(
            e.contains("unreadable owner") && e.contains(".x.lock"),
            "{e}"
        );
        acquire(dir.path(), "x", true).expect("broken");
    }

    #[test]
    fn a_lock_file_without_a_record_is_held_only_while_flocked() {
        let dir = tempfile::tempdir().unwrap();
        // What a writer killed between creating its lock file and writing its record leaves.
        let path = lock_path(dir.path(), "amplitude");
        std::fs::write(&path, b"").unwrap();
        let found = list(dir.path());
        assert_eq!(
            (found[0].owner.is_none(), found[0].running),
            (true, Some(false))
        );
        // The same file flocked by a writer in that instant: held.
        let writer = File::open(&path).unwrap();
        assert_eq!(try_flock(&writer).unwrap(), true);
        assert_eq!(list(dir.path())[0].running, Some(true));
        drop(writer);
        // Taken without --break-lock: there is no owner to take it from.
        let lock = acquire(dir.path(), "amplitude", false).expect("free");
        assert!(lock.broke.is_none());
    }

    #[test]
    fn a_reused_pid_or_another_boot_is_not_the_owner() {
        let me = Owner::me();
        assert_eq!(me.running(), Some(true));
        let reused = Owner {
            start: me.start + 1,
            ..me.clone()
        };
        assert_eq!(reused.running(), Some(false));
        let rebooted = Owner {
            boot: "another boot".into(),
            ..me.clone()
        };
        assert_eq!(rebooted.running(), Some(false));
        let remote = Owner {
            host: format!("{}-elsewhere", me.host),
            ..me
        };
        assert_eq!(remote.running(), None);
    }

    #[test]
    fn times_print_as_utc() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(1_798_090_245), "2026-12-24 05:30:45 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00:00 UTC");
    }
}
