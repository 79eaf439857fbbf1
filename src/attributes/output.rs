//! Storing an attribute: the checks every attribute makes before it starts (a complete store,
//! an input, a free output name), then its values column by column (brick columns, whole
//! traces) into a volume with LODs, per-brick statistics and a histogram, as every derived
//! volume is stored (`store::levels`). The volume is `computing` until it is complete.

use std::path::Path;

use ndarray::Array3;
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{BrickCodec, BrickGrid, BrickStats, Encoding, ShardWrite, Store, Volume, VolumeSpec};

use super::error::AttributeError;
use crate::store::levels::{
    cascade, column_stats, columns_in_order, write_statistics, Histograms, Pyramid,
};
use crate::store::names;

/// An attribute's input, opened and checked, and its output name free.
pub struct Prepared {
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
/// from it and is free (or, with `overwrite`, removes it).
pub fn prepare(
    path: &Path,
    input: &str,
    name: &str,
    overwrite: bool,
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
    if store.exists(name) {
        if !overwrite {
            return Err(refused(
                path,
                format!("a volume '{name}' exists: choose another --name, or --overwrite"),
            ));
        }
        store.remove_volume(name)?;
    }
    let geometry = store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null);
    let dt_ms = geometry["samples"]["interval_us"]
        .as_f64()
        .map_or(4.0, |us| us / 1000.0);
    Ok(Prepared {
        store,
        source,
        dt_ms,
    })
}

/// Stores volume `name` on the input's level-0 grid: `column(c, grid)` gives brick column `c`'s
/// values (its extent's inlines × crosslines × every sample), columns in Morton order, a batch
/// of them in parallel. `attrs` (what made it) are written with the state `computing`, then
/// `complete` once every file is synced. `progress` receives the traces of each column.
pub fn store_columns<F>(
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
    Ok(())
}
