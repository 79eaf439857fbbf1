//! The output file of an export, written under a temporary name and renamed into place when
//! complete.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::{refused, ExportError};

/// The output, written under a temporary name beside it and renamed into place only by
/// [`Staged::commit`]: an error or a panic on the way leaves the old file (if any) untouched
/// and no partial file behind.
pub struct Staged {
    out: BufWriter<File>,
    temp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl Staged {
    /// Creates the temporary file for `path`; refuses an existing `path` unless `overwrite`.
    pub fn create(path: &Path, overwrite: bool) -> Result<Staged, ExportError> {
        if path.exists() && !overwrite {
            return Err(refused(
                path,
                "exists: choose another output, or --overwrite",
            ));
        }
        if path.is_dir() {
            return Err(refused(path, "is a directory"));
        }
        let mut temp = path.as_os_str().to_os_string();
        temp.push(format!(".partial-{}", std::process::id()));
        let temp = PathBuf::from(temp);
        let file = File::create(&temp)
            .map_err(|e| ExportError::io(path, "cannot create the output", e))?;
        Ok(Staged {
            out: BufWriter::with_capacity(8 << 20, file),
            temp,
            path: path.to_path_buf(),
            committed: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write(&mut self, bytes: &[u8]) -> Result<(), ExportError> {
        self.out
            .write_all(bytes)
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))
    }

    /// The position the next byte goes to.
    pub fn position(&mut self) -> Result<u64, ExportError> {
        self.out
            .stream_position()
            .map_err(|e| ExportError::io(&self.temp, "cannot seek", e))
    }

    /// Overwrites bytes at `at` (before the current position), then returns to the end.
    pub fn patch(&mut self, at: u64, bytes: &[u8]) -> Result<(), ExportError> {
        let end = self.position()?;
        let seek = |s: &mut Self, p| {
            s.out
                .seek(SeekFrom::Start(p))
                .map(|_| ())
                .map_err(|e| ExportError::io(&s.temp, "cannot seek", e))
        };
        seek(self, at)?;
        self.write(bytes)?;
        seek(self, end)
    }

    /// Writes `bytes` at `at` (anywhere: RAW output is written out of order), without moving
    /// the sequential position.
    pub fn write_at(&mut self, at: u64, bytes: &[u8]) -> Result<(), ExportError> {
        use std::os::unix::fs::FileExt;
        self.out
            .flush()
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))?;
        self.out
            .get_ref()
            .write_all_at(bytes, at)
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))
    }

    /// Flushes, syncs and renames into place; returns the file's size.
    pub fn commit(mut self) -> Result<u64, ExportError> {
        self.out
            .flush()
            .map_err(|e| ExportError::io(&self.temp, "cannot write", e))?;
        let file = self.out.get_ref();
        file.sync_all()
            .map_err(|e| ExportError::io(&self.temp, "cannot sync", e))?;
        let size = file.metadata().map(|m| m.len()).unwrap_or(0);
        std::fs::rename(&self.temp, &self.path)
            .map_err(|e| ExportError::io(&self.path, "cannot rename into place", e))?;
        self.committed = true;
        Ok(size)
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}
