//! Seismic attributes of a stored volume (`seisocc attribute`): envelope, instantaneous phase
//! and frequency, and sweetness, trace by trace ([`trace`]), computed brick column by brick
//! column (whole traces) and stored as volumes with statistics, a histogram and LODs — usable as
//! the input of occlusion (`seisocc occlusion --input sweetness`, thesis §8.1.2) and of every
//! export.

pub mod trace;

use std::path::Path;
use std::time::Instant;

use ndarray::Array3;
use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{BrickCodec, BrickError, BrickStats, Encoding, ShardWrite, Store, VolumeSpec};

use crate::store::levels::{
    cascade, column_stats, columns_in_order, write_statistics, Histograms, Pyramid,
};
use crate::store::names;
pub use trace::{Analytic, Attribute};

#[derive(Debug, thiserror::Error)]
pub enum AttributeError {
    #[error("{path}: {problem}")]
    Refused { path: String, problem: String },
    #[error(transparent)]
    Store(#[from] BrickError),
}

impl AttributeError {
    /// Whether the request is at fault (exit code 2), not the machine.
    pub fn is_bad_input(&self) -> bool {
        match self {
            AttributeError::Refused { .. } => true,
            AttributeError::Store(e) => !matches!(e, BrickError::Io(_)),
        }
    }
}

/// What `seisocc attribute` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AttributeSummary {
    pub store: String,
    pub attribute: Attribute,
    pub name: String,
    pub input: String,
    pub unit: &'static str,
    pub sample_interval_ms: f64,
    pub traces: u64,
    pub seconds: f64,
}

/// Computes `attribute` of `input` (level 0) into volume `name` of the store at `path`.
/// `progress` receives traces as they finish.
pub fn compute(
    path: &Path,
    attribute: Attribute,
    input: &str,
    name: &str,
    overwrite: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<AttributeSummary, AttributeError> {
    let start = Instant::now();
    let refused = |problem: String| AttributeError::Refused {
        path: path.display().to_string(),
        problem,
    };
    let store = Store::open_any(path)?;
    if store.state()? != "complete" {
        return Err(refused(
            "the store is not complete: run `seisocc ingest --resume` first".into(),
        ));
    }
    if name == input {
        return Err(refused("--name must differ from the input".into()));
    }
    let source = store.volume(input)?;
    if store.exists(name) {
        if !overwrite {
            return Err(refused(format!(
                "a volume '{name}' exists: choose another --name, or --overwrite"
            )));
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
    let levels = source.levels().to_vec();
    let grid = levels[0];
    let mut attrs = Map::new();
    attrs.insert(
        "attribute".into(),
        json!({"kind": attribute, "input": input, "unit": attribute.unit(), "sample_interval_ms": dt_ms,
               "method": "analytic signal by an N-point FFT per trace (scipy.signal.hilbert's weights); frequency from arg(z[n+1]·conj z[n−1]); sweetness a/√max(|f|, 1% of Nyquist)"}),
    );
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
    let ns = grid.shape[2];
    // Batches of columns in parallel, each column's traces one after the other.
    let batch = rayon::current_num_threads().max(1) * 2;
    for chunk in columns.chunks(batch) {
        let done: Vec<_> = chunk
            .par_iter()
            .map(|&c| -> Result<_, AttributeError> {
                let e = grid.extent([c[0], c[1], 0]);
                let shape = [e[0].1 - e[0].0, e[1].1 - e[1].0, ns];
                let mut data = source.read_region(0, [e[0].0, e[1].0, 0], shape)?;
                let mut a = Analytic::new(ns);
                let mut trace = vec![0f32; ns];
                for mut row in data.rows_mut() {
                    trace.copy_from_slice(
                        row.as_slice()
                            .expect("rows along the samples are contiguous"),
                    );
                    a.attribute(
                        attribute,
                        &trace,
                        dt_ms / 1000.0,
                        row.as_slice_mut().expect("contiguous"),
                    );
                }
                out.write_column(0, c, data.view())?;
                histograms.add(data.view());
                progress((shape[0] * shape[1]) as u64);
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
    write_statistics(&store, &out, 0, base, &histograms.total())?;
    store.sync_volume(name)?;
    attrs.insert(names::STATE.into(), json!(names::COMPLETE));
    store.set_volume_attributes(name, attrs)?;
    Ok(AttributeSummary {
        store: path.display().to_string(),
        attribute,
        name: name.into(),
        input: input.into(),
        unit: attribute.unit(),
        sample_interval_ms: dt_ms,
        traces: (grid.shape[0] * grid.shape[1]) as u64,
        seconds: start.elapsed().as_secs_f64(),
    })
}
