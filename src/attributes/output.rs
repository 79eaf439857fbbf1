//! Storing an attribute: the checks every attribute makes before it starts (a complete store,
//! an input, a free output name), then its values column by column (brick columns, whole
//! traces) into a volume with LODs, per-brick statistics and a histogram, as every derived
//! volume is stored (`store::staged`): under a staging name, with the output's lock held, in
//! the place of an older volume of its name only once complete, so that an interrupted run
//! leaves the store as it was, and a killed one can be resumed.

use std::path::Path;

use ndarray::Array3;
use rayon::prelude::*;
use serde_json::{Map, Value};

use bricks::{BrickCodec, BrickGrid, Encoding, Store, Volume, VolumeSpec, WriteLock};

use super::error::AttributeError;
use crate::store::levels::columns_in_order;
use crate::store::names;
use crate::store::staged::Staged;

/// How an attribute may take its output's name.
#[derive(Clone, Copy, Debug, Default)]
pub struct Claim {
    /// Replace an existing volume of that name.
    pub overwrite: bool,
    /// Take over the name's lock when a writer that was killed left it.
    pub break_lock: bool,
    /// Continue the volume a killed run with the same parameters left (taking over its lock).
    pub resume: bool,
}

/// An attribute's input, opened and checked, and its output name free (or to be replaced)
/// and locked.
pub struct Prepared {
    pub lock: WriteLock,
    pub store: Store,
    pub source: Volume,
    /// Continue a killed run's volume ([`Claim::resume`]).
    pub resume: bool,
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
    if name == input {
        return Err(refused(path, "--name must differ from the input"));
    }
    let (store, source, dt_ms) = open_input(path, input)?;
    if store.exists(name) && !claim.overwrite {
        return Err(refused(
            path,
            format!("a volume '{name}' exists: choose another --name, or --overwrite"),
        ));
    }
    let lock = store.lock_volume(name, claim.break_lock || claim.resume)?;
    Ok(Prepared {
        lock,
        store,
        source,
        resume: claim.resume,
        dt_ms,
    })
}

/// The complete store at `path`, its volume `input` and the sample interval in ms (4 when the
/// geometry does not say).
pub fn open_input(path: &Path, input: &str) -> Result<(Store, Volume, f64), AttributeError> {
    let store = crate::store::open::open_complete(path)?;
    let source = store.volume(input)?;
    let geometry = store
        .root_attributes()?
        .get(names::GEOMETRY)
        .cloned()
        .unwrap_or(Value::Null);
    let dt_ms = geometry["samples"]["interval_us"]
        .as_f64()
        .map_or(4.0, |us| us / 1000.0);
    Ok((store, source, dt_ms))
}

/// Stores volume `name` on the input's level-0 grid: `column(c, grid)` gives brick column `c`'s
/// values (its extent's inlines × crosslines × every sample), columns in Morton order, a batch
/// of them in parallel, under `name`'s staging name ([`Staged`]), which takes `name`'s place
/// once complete. `attrs` (what made it) are written with the state `computing`, then
/// `complete` once every file is synced. With `resume`, the columns a killed run with the same
/// `attrs` finished are kept. `progress` receives the traces of each column. Returns the
/// columns kept from a killed run, if any.
pub fn store_columns<F>(
    prepared: &Prepared,
    name: &str,
    attrs: Map<String, Value>,
    column: F,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Option<usize>, AttributeError>
where
    F: Fn([usize; 2], &BrickGrid) -> Result<Array3<f32>, AttributeError> + Sync,
{
    let store = &prepared.store;
    let levels = prepared.source.levels();
    let grid = levels[0];
    let spec = VolumeSpec {
        name: name.into(),
        grid,
        encoding: Encoding::F32,
        codec: BrickCodec::default(),
        attributes: attrs.clone(),
    };
    let mut staged = Staged::begin(store, &spec, 0, columns_in_order(&grid), prepared.resume)?;
    let resumed = staged.resumed_at();
    match write_columns(&mut staged, &grid, &column, progress) {
        Ok(()) => {
            staged.finish(attrs)?;
            Ok(resumed)
        }
        Err(e) => {
            // Best effort: the error is what the caller needs to hear.
            let _ = staged.abandon();
            Err(e)
        }
    }
}

/// Computes and writes the columns `staged` has still to do, `column(c, grid)` giving each
/// one's values, a batch of them in parallel.
pub fn write_columns<F>(
    staged: &mut Staged,
    grid: &BrickGrid,
    column: &F,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), AttributeError>
where
    F: Fn([usize; 2], &BrickGrid) -> Result<Array3<f32>, AttributeError> + Sync,
{
    let batch = rayon::current_num_threads().max(1) * 2;
    let remaining = staged.remaining().to_vec();
    for chunk in remaining.chunks(batch) {
        let staged_ref = &*staged;
        let done: Vec<_> = chunk
            .par_iter()
            .map(|&c| -> Result<_, AttributeError> {
                let data = column(c, grid)?;
                progress((data.shape()[0] * data.shape()[1]) as u64);
                Ok(staged_ref.write(c, data.view())?)
            })
            .collect::<Result<_, _>>()?;
        staged.batch_done(done)?;
    }
    Ok(())
}
