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
pub mod tasks;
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

/// Which attribute, with its parameters: what a plan of tasks records.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Trace by trace, from the analytic signal.
    Trace(Attribute),
    /// Over a window of traces.
    Window(CoherenceSpec),
}

impl Kind {
    pub fn name(&self) -> &'static str {
        match self {
            Kind::Trace(a) => a.name(),
            Kind::Window(s) => s.measure.name(),
        }
    }

    fn unit(&self) -> &'static str {
        match self {
            Kind::Trace(a) => a.unit(),
            Kind::Window(_) => "dimensionless, 0..1",
        }
    }

    fn coherence(&self) -> Option<CoherenceSpec> {
        match self {
            Kind::Trace(_) => None,
            Kind::Window(s) => Some(*s),
        }
    }

    /// Refuses what cannot run on a level-0 grid of `shape`.
    fn check(&self, path: &Path, shape: [usize; 3]) -> Result<(), AttributeError> {
        match self {
            Kind::Trace(_) => Ok(()),
            Kind::Window(s) => s
                .window
                .check(shape)
                .map_err(|p| refused(path, format!("--window: {p}"))),
        }
    }

    /// What the output volume records of what made it.
    fn attributes(&self, input: &str, dt_ms: f64) -> Map<String, serde_json::Value> {
        let record = match self {
            Kind::Trace(attribute) => {
                json!({"kind": attribute, "input": input, "unit": attribute.unit(), "sample_interval_ms": dt_ms,
               "method": "analytic signal by an N-point FFT per trace (scipy.signal.hilbert's weights); frequency from arg(z[n+1]·conj z[n−1]); sweetness a/√max(|f|, 1% of Nyquist)"})
            }
            Kind::Window(spec) => json!({"kind": spec.measure, "input": input, "unit": self.unit(),
            "window": [spec.window.inline, spec.window.crossline, spec.window.samples],
            "dip_steered": spec.dip_steered,
            "dips": spec.dip_steered.then(|| json!({"max": DIP_MAX, "step": DIP_STEP, "unit": "samples per trace"})),
            "zero_energy": 1.0,
            "method": match spec.measure {
                Measure::Semblance => "Marfurt et al. 1998 C2: Σk(Σj u)² / (J ΣkΣj u²); invalid traces left out of J, window clipped at the survey's edges, 1 where the window has no energy",
                Measure::Coherence => "Gersztenkorn & Marfurt 1999 C3: λmax(C) / trace(C), C the J×J uncentred covariance (Householder + bisection, f64); invalid traces left out of J, window clipped at the survey's edges, 1 where the window has no energy",
            }}),
        };
        let mut attrs = Map::new();
        attrs.insert("attribute".into(), record);
        attrs
    }

    /// Brick column `c` of the attribute of `source` (level 0, grid `grid`): its extent's
    /// inlines × crosslines × every sample; a window reads a lateral halo of its half-widths.
    fn column(
        &self,
        source: &bricks::Volume,
        dt_ms: f64,
        c: [usize; 2],
        grid: &bricks::BrickGrid,
    ) -> Result<ndarray::Array3<f32>, AttributeError> {
        let e = grid.extent([c[0], c[1], 0]);
        match self {
            Kind::Trace(attribute) => {
                let ns = grid.shape[2];
                let shape = [e[0].1 - e[0].0, e[1].1 - e[1].0, ns];
                let mut data = source.read_region(0, [e[0].0, e[1].0, 0], shape)?;
                let mut a = Analytic::new(ns);
                let (mut trace, mut out) = (vec![0f32; ns], vec![0f32; ns]);
                for mut row in data.rows_mut() {
                    row.iter().zip(trace.iter_mut()).for_each(|(v, t)| *t = *v);
                    a.attribute(*attribute, &trace, dt_ms / 1000.0, &mut out);
                    row.iter_mut().zip(&out).for_each(|(r, o)| *r = *o);
                }
                Ok(data)
            }
            Kind::Window(spec) => {
                let (a, b) = (spec.window.inline, spec.window.crossline);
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
            }
        }
    }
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
    compute_kind(path, Kind::Trace(attribute), input, name, claim, progress)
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
    compute_kind(path, Kind::Window(*spec), input, name, claim, progress)
}

/// Computes `kind` of `input` (level 0) into volume `name` of the store at `path`.
pub fn compute_kind(
    path: &Path,
    kind: Kind,
    input: &str,
    name: &str,
    claim: Claim,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<AttributeSummary, AttributeError> {
    let start = Instant::now();
    let prepared = prepare(path, input, name, claim)?;
    kind.check(path, prepared.source.levels()[0].shape)?;
    let attrs = kind.attributes(input, prepared.dt_ms);
    let (source, dt_ms) = (&prepared.source, prepared.dt_ms);
    let column = |c: [usize; 2], grid: &bricks::BrickGrid| kind.column(source, dt_ms, c, grid);
    let resumed = store_columns(&prepared, name, attrs, column, progress)?;
    Ok(summary(
        path,
        &prepared,
        resumed,
        kind.name(),
        kind.unit(),
        kind.coherence(),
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
