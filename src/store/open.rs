//! Opening a store to read or derive from it: a store whose ingest or import did not finish is
//! refused, with the command that continues it (or, while its writer still runs, its PID).

use std::path::Path;

use bricks::{BrickError, Store};

use super::names;

/// The store at `path`, complete; else [`BrickError::Incomplete`] saying how to finish it.
pub fn open_complete(path: &Path) -> Result<Store, BrickError> {
    let store = Store::open_any(path)?;
    if store.state()? == "complete" {
        return Ok(store);
    }
    let writer = bricks::lock::list(path)
        .into_iter()
        .find(|f| f.volume == names::AMPLITUDE && f.running != Some(false));
    let attrs = store.root_attributes().unwrap_or_default();
    let source = &attrs.get("seisocc").unwrap_or(&serde_json::Value::Null)["source"];
    let out = path.display();
    let hint = match (writer, source["raw"].as_str(), source["path"].as_str()) {
        (Some(f), _, _) => format!(
            "it is being written by {}: wait for it to finish",
            f.owner.map_or("another process".into(), |o| o.describe())
        ),
        (None, Some(raw), _) => format!(
            "its import was stopped: continue it with `seisocc import-raw {raw} -o {out} --resume` (same options)"
        ),
        (None, None, segy) => format!(
            "its ingest was stopped: continue it with `seisocc ingest {} -o {out} --resume` (same file and options)",
            segy.unwrap_or("SURVEY.sgy")
        ),
    };
    Err(BrickError::Incomplete {
        path: path.to_path_buf(),
        hint,
    })
}
