//! The output file of an export: a [`StagedFile`] (a temporary name beside it, renamed into
//! place when complete), refused where a file is there already unless asked to overwrite it.

use std::path::Path;

use bricks::durable::StagedFile;

use super::error::{refused, ExportError};

/// The output being written; [`StagedFile::commit`] puts it in place.
pub type Staged = StagedFile;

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
    Ok(StagedFile::create(path, 8 << 20)?)
}
