//! Storing an attribute: the checks every attribute makes before it starts (a complete store,
//! an input, a free output name), then its values column by column (brick columns, whole
//! traces) into a volume with LODs, per-brick statistics and a histogram, as every derived
//! volume is stored (`store::levels`). The volume is written under a staging name, with the
//! output's lock held, and takes the place of an older volume of its name only once complete:
//! an interrupted run leaves the store as it was.

use std::path::Path;

use ndarray::Array3;
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{
    BrickCodec, BrickGrid, BrickStats, Encoding, ShardWrite, Store, Volume, VolumeSpec, WriteLock,
};

use super::error::AttributeError;
use crate::store::levels::{
    cascade, column_stats, columns_in_order, write_statistics, Histograms, Pyramid,
};
use crate::store::names;

/// How an attribute may take its output's name.
#[derive(Clone, Copy, Debug, Default)]
pub struct Claim {
    /// Replace an existing volume of that name.
    pub overwrite: bool,
    /// Take over the name's lock when a writer that was killed left it.
    pub break_lock: bool,
}

/// An attribute's input, opened and checked, and its output name free (or to be replaced)
/// and locked.
pub struct Prepared {
    pub lock: WriteLock,
    pub store: Store,
    pub source: Volume,
    /// The sample interval in ms (4 when the geometry does not say).
    pub dt_ms: f64,
}

/// A refusal naming the store.
pub fn refused(path: &Path, problem: impl Into<String>) -> AttributeError {
    AttributeError::Refused {
        path: path.display().to_string(),
        problem: problem.into(),
    }
}

/// Opens the store at `path`, checks it is complete, that `input` exists and that `name` differs
/// from it and is free (or, with `overwrite`, may be replaced), and takes `name`'s lock.
pub fn prepare(
    path: &Path,
    input: &str,
    name: &str,
    claim: Claim,
) -> Result<Prepared, AttributeError> {
    let store = Store::open_any(path)?;
    if store.state()? != "complete" {
        return Err(refused(
            path,
            "the store is not complete: run `seisocc ingest --resume` first",
        ));
    }
    if name == input {
        return Err(refused(path, "--name must differ from the input"));
    }
    let source = store.volume(input)?;
    if store.exists(name) && !claim.overwrite {
        return Err(refused(
            path,
            format!("a volume '{name}' exists: choose another --name, or --overwrite"),
        ));
    }
    let lock = store.lock_volume(name, claim.break_lock)?;
    let geometry = store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null);
    let dt_ms = geometry["samples"]["interval_us"]
        .as_f64()
        .map_or(4.0, |us| us / 1000.0);
    Ok(Prepared {
        lock,
        store,
        source,
        dt_ms,
    })
}

/// Stores volume `name` on the input's level-0 grid: `column(c, grid)` gives brick column `c`'s
/// values (its extent's inlines × crosslines × every sample), columns in Morton order, a batch
/// of them in parallel, under `name`'s staging name. `attrs` (what made it) are written with the
/// state `computing`, then `complete` once every file is synced, and the staging volume takes
/// `name`'s place. `progress` receives the traces of each column.
pub fn store_columns<F>(
    prepared: &Prepared,
    name: &str,
    attrs: Map<String, Value>,
    column: F,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), AttributeError>
where
    F: Fn([usize; 2], &BrickGrid) -> Result<Array3<f32>, AttributeError> + Sync,
{
    let store = &prepared.store;
    let staging = names::staging(name);
    if store.exists(&staging) {
        // A run that was killed left it (the lock is ours now): it is nobody's.
        store.remove_volume(&staging)?;
    }
    let written = write_columns(prepared, &staging, attrs, column, progress)
        .and_then(|()| Ok(store.replace_volume(&staging, name)?));
    if written.is_err() {
        // Best effort: the error is what the caller needs to hear.
        let _ = store.remove_volume(&staging);
    }
    written
}

/// [`store_columns`] into volume `name`, complete when it returns.
fn write_columns<F>(
    prepared: &Prepared,
    name: &str,
    mut attrs: Map<String, Value>,
    column: F,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), AttributeError>
where
    F: Fn([usize; 2], &BrickGrid) -> Result<Array3<f32>, AttributeError> + Sync,
{
    let store = &prepared.store;
    let levels = prepared.source.levels().to_vec();
    let grid = levels[0];
    attrs.insert(names::STATE.into(), json!(names::COMPUTING));
    let out = store.create_volume(&VolumeSpec {
        name: name.into(),
        grid,
        encoding: Encoding::F32,
        codec: BrickCodec::default(),
        attributes: attrs.clone(),
    })?;
    let columns = columns_in_order(&grid);
    let histograms = Histograms::new();
    let pyramid = std::sync::Mutex::new(Pyramid::for_columns(levels.clone(), 0, &columns));
    let mut base = Array3::from_elem(grid.bricks(), BrickStats::EMPTY);
    let batch = rayon::current_num_threads().max(1) * 2;
    for chunk in columns.chunks(batch) {
        let done: Vec<_> = chunk
            .par_iter()
            .map(|&c| -> Result<_, AttributeError> {
                let data = column(c, &grid)?;
                out.write_column(0, c, data.view())?;
                histograms.add(data.view());
                progress((data.shape()[0] * data.shape()[1]) as u64);
                Ok((
                    c,
                    column_stats(&grid, data.view()),
                    bricks::halve(data.view()),
                ))
            })
            .collect::<Result<_, _>>()?;
        let mut children = Vec::new();
        for (c, stats, halved) in done {
            for (k, s) in stats.into_iter().enumerate() {
                base[[c[0], c[1], k]] = s;
            }
            children.push((c, halved));
        }
        cascade(&out, &pyramid, children, (1, ShardWrite::Buffered))?;
    }
    write_statistics(store, &out, 0, base, &histograms.total())?;
    store.sync_volume(name)?;
    attrs.insert(names::STATE.into(), json!(names::COMPLETE));
    store.set_volume_attributes(name, attrs)?;
    store.sync_volume(name)?;
    Ok(())
}
