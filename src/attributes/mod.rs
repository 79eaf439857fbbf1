//! Seismic attributes of a stored volume (`seisocc attribute`): envelope, instantaneous phase
//! and frequency, and sweetness, trace by trace ([`trace`]); semblance and eigenstructure
//! coherence over a window of traces, optionally dip-steered ([`coherence`], its λ_max by
//! [`eigen`]). Each is computed brick column by brick column (whole traces; coherence reads a
//! lateral halo of the window's trace radius from the neighbouring columns) and stored by
//! [`output`] as a volume with statistics, a histogram and LODs — usable as the input of
//! occlusion (`seisocc occlusion --input sweetness`, thesis §8.1.2; `--input coherence`), as the
//! second axis of `seisocc render`'s TF (`--occlusion coherence`) and of every export.

pub mod coherence;
pub mod eigen;
pub mod error;
pub mod output;
pub mod trace;

use std::path::Path;
use std::time::Instant;

use serde_json::{json, Map};

pub use coherence::{CoherenceSpec, Measure, Window, DEFAULT_WINDOW, DIP_MAX, DIP_STEP};
pub use error::AttributeError;
pub use output::Claim;
use output::{prepare, refused, store_columns};
pub use trace::{Analytic, Attribute};

/// What `seisocc attribute` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AttributeSummary {
    pub store: String,
    pub attribute: &'static str,
    pub name: String,
    pub input: String,
    pub unit: &'static str,
    pub sample_interval_ms: f64,
    /// Coherence's window and dip steering.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coherence: Option<CoherenceSpec>,
    pub traces: u64,
    /// Brick columns a killed run had finished, kept (`--resume`).
    pub resumed_at_column: Option<usize>,
    pub seconds: f64,
}

/// Computes `attribute` of `input` (level 0) into volume `name` of the store at `path`.
/// `progress` receives traces as they finish.
pub fn compute(
    path: &Path,
    attribute: Attribute,
    input: &str,
    name: &str,
    claim: Claim,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<AttributeSummary, AttributeError> {
    let start = Instant::now();
    let prepared = prepare(path, input, name, claim)?;
    let dt_ms = prepared.dt_ms;
    let mut attrs = Map::new();
    attrs.insert(
        "attribute".into(),
        json!({"kind": attribute, "input": input, "unit": attribute.unit(), "sample_interval_ms": dt_ms,
               "method": "analytic signal by an N-point FFT per trace (scipy.signal.hilbert's weights); frequency from arg(z[n+1]·conj z[n−1]); sweetness a/√max(|f|, 1% of Nyquist)"}),
    );
    let source = &prepared.source;
    let column = |c: [usize; 2], grid: &bricks::BrickGrid| -> Result<_, AttributeError> {
        let ns = grid.shape[2];
        let e = grid.extent([c[0], c[1], 0]);
        let shape = [e[0].1 - e[0].0, e[1].1 - e[1].0, ns];
        let mut data = source.read_region(0, [e[0].0, e[1].0, 0], shape)?;
        let mut a = Analytic::new(ns);
        let (mut trace, mut out) = (vec![0f32; ns], vec![0f32; ns]);
        for mut row in data.rows_mut() {
            row.iter().zip(trace.iter_mut()).for_each(|(v, t)| *t = *v);
            a.attribute(attribute, &trace, dt_ms / 1000.0, &mut out);
            row.iter_mut().zip(&out).for_each(|(r, o)| *r = *o);
        }
        Ok(data)
    };
    let resumed = store_columns(&prepared, name, attrs, column, progress)?;
    Ok(summary(
        path,
        &prepared,
        resumed,
        attribute.name(),
        attribute.unit(),
        None,
        input,
        name,
        start,
    ))
}

/// Computes semblance or coherence (`spec`) of `input` (level 0) into volume `name`.
pub fn compute_coherence(
    path: &Path,
    spec: &CoherenceSpec,
    input: &str,
    name: &str,
    claim: Claim,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<AttributeSummary, AttributeError> {
    let start = Instant::now();
    let prepared = prepare(path, input, name, claim)?;
    let grid = prepared.source.levels()[0];
    spec.window
        .check(grid.shape)
        .map_err(|p| refused(path, format!("--window: {p}")))?;
    let unit = "dimensionless, 0..1";
    let mut attrs = Map::new();
    attrs.insert(
        "attribute".into(),
        json!({"kind": spec.measure, "input": input, "unit": unit,
               "window": [spec.window.inline, spec.window.crossline, spec.window.samples],
               "dip_steered": spec.dip_steered,
               "dips": spec.dip_steered.then(|| json!({"max": DIP_MAX, "step": DIP_STEP, "unit": "samples per trace"})),
               "zero_energy": 1.0,
               "method": match spec.measure {
                   Measure::Semblance => "Marfurt et al. 1998 C2: Σk(Σj u)² / (J ΣkΣj u²); invalid traces left out of J, window clipped at the survey's edges, 1 where the window has no energy",
                   Measure::Coherence => "Gersztenkorn & Marfurt 1999 C3: λmax(C) / trace(C), C the J×J uncentred covariance (Householder + bisection, f64); invalid traces left out of J, window clipped at the survey's edges, 1 where the window has no energy",
               }}),
    );
    let (a, b) = (spec.window.inline, spec.window.crossline);
    let source = &prepared.source;
    let column = |c: [usize; 2], grid: &bricks::BrickGrid| -> Result<_, AttributeError> {
        let e = grid.extent([c[0], c[1], 0]);
        let lo = [e[0].0.saturating_sub(a), e[1].0.saturating_sub(b)];
        let hi = [
            (e[0].1 + a).min(grid.shape[0]),
            (e[1].1 + b).min(grid.shape[1]),
        ];
        let data = source.read_region(
            0,
            [lo[0], lo[1], 0],
            [hi[0] - lo[0], hi[1] - lo[1], grid.shape[2]],
        )?;
        let inner = [
            e[0].0 - lo[0]..e[0].1 - lo[0],
            e[1].0 - lo[1]..e[1].1 - lo[1],
        ];
        Ok(coherence::column(spec, data.view(), inner))
    };
    let resumed = store_columns(&prepared, name, attrs, column, progress)?;
    Ok(summary(
        path,
        &prepared,
        resumed,
        spec.measure.name(),
        unit,
        Some(*spec),
        input,
        name,
        start,
    ))
}

#[allow(clippy::too_many_arguments)]
fn summary(
    path: &Path,
    prepared: &output::Prepared,
    resumed_at_column: Option<usize>,
    attribute: &'static str,
    unit: &'static str,
    coherence: Option<CoherenceSpec>,
    input: &str,
    name: &str,
    start: Instant,
) -> AttributeSummary {
    let shape = prepared.source.levels()[0].shape;
    AttributeSummary {
        store: path.display().to_string(),
        attribute,
        name: name.into(),
        input: input.into(),
        unit,
        sample_interval_ms: prepared.dt_ms,
        coherence,
        traces: (shape[0] * shape[1]) as u64,
        resumed_at_column,
        seconds: start.elapsed().as_secs_f64(),
    }
}
