//! Durability on the file system: syncing a file or a tree (and its size), and files written
//! whole or not at all ([`StagedFile`]: a temporary name, then a rename), which every writer of
//! the project's output files goes through.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{BrickError, FileError, Result};

pub fn sync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| BrickError::Io(FileError::at(path, "cannot sync")(e)))
}

pub fn sync_tree(path: &Path) -> Result<()> {
    for entry in std::fs::read_dir(path)
        .map_err(|e| BrickError::Io(FileError::at(path, "cannot list")(e)))?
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

pub fn tree_bytes(path: &Path) -> u64 {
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

/// The temporary name a file is written under before it is renamed to `path`:
/// `PATH.partial-PID`, beside it (so that the rename stays on one file system), the process id
/// keeping two writers of one path apart.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut temp = path.as_os_str().to_os_string();
    temp.push(format!(".partial-{}", std::process::id()));
    PathBuf::from(temp)
}

/// The most a small file (a transfer function, LUT, sidecar, journal) may hold: 16 MiB.
pub const SMALL_FILE_LIMIT: u64 = 16 << 20;

/// Reads a small text file whole: refused (`InvalidData`) if it is not a regular file (a
/// device, a FIFO) or holds more than [`SMALL_FILE_LIMIT`] bytes, so that no path makes a
/// reader allocate without bound or wait forever; `InvalidData` too if it is not UTF-8.
pub fn read_small_text(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let invalid = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidData, why);
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(invalid("not a regular file".into()));
    }
    let mut bytes = Vec::new();
    File::open(path)?
        .take(SMALL_FILE_LIMIT + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > SMALL_FILE_LIMIT {
        return Err(invalid(format!(
            "larger than {} MiB: not a file of this kind",
            SMALL_FILE_LIMIT >> 20
        )));
    }
    String::from_utf8(bytes).map_err(|e| invalid(format!("not UTF-8 text: {e}")))
}

/// The process that wrote temporary file `name` ([`temp_path`]), if it is one.
fn partial_pid(name: &std::ffi::OsStr) -> Option<u32> {
    let (_, pid) = name.to_str()?.rsplit_once(".partial-")?;
    pid.parse().ok()
}

/// Whether process `pid` runs on this machine.
fn running(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: signal 0 sends nothing; it only checks that the process exists.
    let alive = unsafe { libc::kill(pid, 0) } == 0;
    alive || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Deletes the temporary files ([`temp_path`]) that writers which no longer run left under
/// `dir` (every level below it; `only`: just those of that one file), what a killed writer
/// leaves behind; returns how many. A writer's own, and a running one's, are kept.
pub fn remove_stale_partials(dir: &Path, only: Option<&std::ffi::OsStr>) -> Result<usize> {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let is_dir = path.is_dir();
        let stale = partial_pid(&name).filter(|&pid| {
            let of = |file: &std::ffi::OsStr| {
                let mut want = file.to_os_string();
                want.push(format!(".partial-{pid}"));
                want == name
            };
            pid != std::process::id() && !running(pid) && only.is_none_or(of)
        });
        if stale.is_some() {
            let gone = match is_dir {
                true => std::fs::remove_dir_all(&path),
                false => std::fs::remove_file(&path),
            };
            match gone {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(BrickError::Io(FileError::at(&path, "cannot remove")(e))),
            }
        } else if is_dir && only.is_none() {
            removed += remove_stale_partials(&path, None)?;
        }
    }
    Ok(removed)
}

/// Whether a committed file is synced to disk before its rename.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// Synced, then renamed: after a power loss the path holds the old file or the whole new one.
    Synced,
    /// Renamed without a sync: atomic for a killed process, not for a power loss.
    Unsynced,
}

/// A file written whole or not at all: under [`temp_path`] beside `path`, renamed into place by
/// [`StagedFile::commit`]. An error or a panic on the way (the value dropped uncommitted) removes
/// the temporary file and leaves an existing `path` as it was.
pub struct StagedFile {
    out: BufWriter<File>,
    temp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl StagedFile {
    /// Creates the temporary file for `path`, buffered by `capacity` bytes (first deleting
    /// the temporary files of `path` that killed writers left).
    pub fn create(path: &Path, capacity: usize) -> Result<StagedFile, FileError> {
        if let (Some(dir), Some(name)) = (path.parent(), path.file_name()) {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            // Best effort: leftovers cost space, not correctness.
            let _ = remove_stale_partials(dir, Some(name));
        }
        let temp = temp_path(path);
        let file = File::create(&temp).map_err(FileError::at(&temp, "cannot create"))?;
        Ok(StagedFile {
            out: BufWriter::with_capacity(capacity, file),
            temp,
            path: path.to_path_buf(),
            committed: false,
        })
    }

    /// Where the file goes when committed.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The buffered writer of the temporary file (for encoders that take a `Write`).
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        &mut self.out
    }

    pub fn write(&mut self, bytes: &[u8]) -> Result<(), FileError> {
        self.out
            .write_all(bytes)
            .map_err(FileError::at(&self.temp, "cannot write"))
    }

    /// The position the next byte goes to.
    pub fn position(&mut self) -> Result<u64, FileError> {
        self.out
            .stream_position()
            .map_err(FileError::at(&self.temp, "cannot seek"))
    }

    /// Overwrites bytes at `at` (before the current position), then returns to the end.
    pub fn patch(&mut self, at: u64, bytes: &[u8]) -> Result<(), FileError> {
        let end = self.position()?;
        self.seek(at)?;
        self.write(bytes)?;
        self.seek(end)
    }

    fn seek(&mut self, to: u64) -> Result<(), FileError> {
        self.out
            .seek(SeekFrom::Start(to))
            .map(|_| ())
            .map_err(FileError::at(&self.temp, "cannot seek"))
    }

    /// Writes `bytes` at `at` (anywhere), without moving the sequential position.
    pub fn write_at(&mut self, at: u64, bytes: &[u8]) -> Result<(), FileError> {
        use std::os::unix::fs::FileExt;
        self.out
            .flush()
            .map_err(FileError::at(&self.temp, "cannot write"))?;
        self.out
            .get_ref()
            .write_all_at(bytes, at)
            .map_err(FileError::at(&self.temp, "cannot write"))
    }

    /// Reads back what is written so far, in order, to `f`: in chunks of 1 MiB (the last one
    /// shorter), the same however the system splits the reads.
    pub fn read_back(&mut self, mut f: impl FnMut(&[u8])) -> Result<(), FileError> {
        use std::io::Read;
        self.out
            .flush()
            .map_err(FileError::at(&self.temp, "cannot write"))?;
        let mut file = File::open(&self.temp).map_err(FileError::at(&self.temp, "cannot open"))?;
        let mut buf = vec![0u8; 1 << 20];
        loop {
            let mut n = 0;
            while n < buf.len() {
                match file.read(&mut buf[n..]) {
                    Ok(0) => break,
                    Ok(k) => n += k,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(FileError::at(&self.temp, "cannot read")(e)),
                }
            }
            if n > 0 {
                f(&buf[..n]);
            }
            if n < buf.len() {
                return Ok(());
            }
        }
    }

    /// Flushes, syncs (as `durability` says) and renames into place; returns the file's size.
    pub fn commit(mut self, durability: Durability) -> Result<u64, FileError> {
        self.out
            .flush()
            .map_err(FileError::at(&self.temp, "cannot write"))?;
        let file = self.out.get_ref();
        if durability == Durability::Synced {
            file.sync_all()
                .map_err(FileError::at(&self.temp, "cannot sync"))?;
        }
        let size = file.metadata().map(|m| m.len()).unwrap_or(0);
        std::fs::rename(&self.temp, &self.path)
            .map_err(FileError::at(&self.path, "cannot rename into place"))?;
        self.committed = true;
        Ok(size)
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `path` whole through a [`StagedFile`]: `body` writes its bytes; returns the size.
pub fn write_whole(
    path: &Path,
    durability: Durability,
    body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<u64, FileError> {
    let mut file = StagedFile::create(path, 1 << 16)?;
    let temp = file.temp.clone();
    body(file.writer()).map_err(FileError::at(&temp, "cannot write"))?;
    file.commit(durability)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_staged_file_replaces_the_old_one_only_when_committed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        std::fs::write(&path, b"old").unwrap();
        let mut f = StagedFile::create(&path, 4).unwrap();
        f.write(b"new bytes").unwrap();
        f.patch(0, b"N").unwrap();
        f.write_at(20, b"!").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        drop(f);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"old",
            "dropped: the old file stays"
        );
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary file left"
        );
        let size = write_whole(&path, Durability::Synced, |w| w.write_all(b"whole")).unwrap();
        assert_eq!(
            (size, std::fs::read(&path).unwrap()),
            (5, b"whole".to_vec())
        );
        let failed = write_whole(&path, Durability::Unsynced, |_| {
            Err(std::io::Error::other("x"))
        });
        assert_eq!(failed.unwrap_err().action, "cannot write");
        assert_eq!(std::fs::read(&path).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
