//! The ingest journal: how far an unfinished ingest got, written atomically whenever the done
//! prefix grows (temporary file, rename), and removed when the store is complete.
//!
//! It is not fsynced: a rename is atomic for a killed process, which is the failure resume is
//! for, and an fsync per save would flush every dirty shard with it (ext4's ordered mode). After
//! a power loss the journal may count columns whose shards did not reach the disk; resume reads
//! every counted column back (checksums verified) to rebuild statistics, so such a column is an
//! error naming its brick, not a silent hole.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;

use bricks::durable::{write_whole, Durability};
use bricks::{BrickError, FileError, QuantisationError};

/// How far an ingest got.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Journal {
    /// Level-0 columns done, in Morton order.
    pub columns_done: usize,
    pub quantisation: Option<QuantisationError>,
    /// The source file and options the ingest was started with.
    pub source: Value,
}

impl Journal {
    pub fn path(store: &Path) -> PathBuf {
        store.join("seisocc_ingest.json")
    }

    pub fn save(&self, store: &Path) -> Result<(), BrickError> {
        let text = serde_json::to_string_pretty(self).expect("serialisable");
        write_whole(&Journal::path(store), Durability::Unsynced, |f| {
            f.write_all(text.as_bytes())
        })?;
        Ok(())
    }

    pub fn load(store: &Path) -> Result<Journal, BrickError> {
        let path = Journal::path(store);
        let text = bricks::durable::read_small_text(&path)
            .map_err(FileError::at(&path, "cannot read the ingest journal"))?;
        serde_json::from_str(&text).map_err(|e| BrickError::Format {
            path: path.clone(),
            problem: format!("unreadable ingest journal: {e}"),
        })
    }
}
