//! `seisocc attribute STORE.zarr envelope|phase|frequency|sweetness|coherence|semblance`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use seisocc::attributes::{
    compute_kind, Attribute, AttributeError, Claim, CoherenceSpec, Kind, Measure, Window,
    DEFAULT_WINDOW,
};

use super::progress::bytes_bar;
use seisocc::store::names;

#[derive(Clone, Copy, ValueEnum)]
pub enum AttributeArg {
    /// |z|, the reflection strength.
    Envelope,
    /// arg z, radians.
    Phase,
    /// dφ/dt / 2π, Hz.
    Frequency,
    /// envelope / √frequency (Hart's sweetness: bright, low-frequency sands).
    Sweetness,
    /// Eigenstructure coherence λmax / trace(C) over a window of traces (Gersztenkorn & Marfurt's C3).
    Coherence,
    /// Semblance over a window of traces (Marfurt et al.'s C2).
    Semblance,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc attribute survey.zarr sweetness
  seisocc attribute survey.zarr envelope --name env --json
  seisocc occlusion survey.zarr --input sweetness --radius 6 --name occ_sweetness
  seisocc attribute survey.zarr coherence --window 1,1,5 --dip-steered
  seisocc attribute survey.zarr semblance --window 2,2,8 --name c2
  seisocc occlusion survey.zarr --input coherence --radius 4 --name occ_coherence

Envelope, phase, frequency and sweetness come from the analytic signal of every trace (an FFT
per trace, as scipy.signal.hilbert). Coherence (C3) and semblance (C2) compare the traces of a
window around each sample: --window IL,XL,T half-widths (default 1,1,5: 3×3 traces, 11
samples); --dip-steered scans dips of −1..1 samples per trace in steps of 0.5 along inlines and
crosslines and keeps the largest. Missing traces are left out of the window; a window without
energy (a mute) gives 1. Each is stored as a volume beside the amplitude with statistics, a
histogram and LODs.")]
pub struct AttributeArgs {
    /// The store.
    pub store: PathBuf,
    /// Which attribute.
    #[arg(value_enum)]
    pub attribute: AttributeArg,
    /// The output volume (default: the attribute's name).
    #[arg(long)]
    pub name: Option<String>,
    /// The input volume.
    #[arg(long, default_value = names::AMPLITUDE)]
    pub input: String,
    /// Coherence and semblance: the window's half-widths in traces along inlines and crosslines
    /// and in samples [default: 1,1,5].
    #[arg(long, value_name = "IL,XL,T")]
    pub window: Option<Window>,
    /// Coherence and semblance: scan dips (±1 sample per trace, steps of 0.5) and keep the largest.
    #[arg(long)]
    pub dip_steered: bool,
    /// Replace an existing output volume (once the new one is complete).
    #[arg(long)]
    pub overwrite: bool,
    /// Take over the output's lock when a writer that was killed left it (never one whose
    /// process still runs).
    #[arg(long)]
    pub break_lock: bool,
    /// Continue the output a killed run with the same parameters left: its finished columns
    /// are kept, the rest computed (the bytes of an uninterrupted run).
    #[arg(long)]
    pub resume: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The attribute the options ask for, its output's name and how it may take it.
pub fn request(args: &AttributeArgs) -> Result<(Kind, String, Claim)> {
    let kind = match args.attribute {
        AttributeArg::Envelope => Kind::Trace(Attribute::Envelope),
        AttributeArg::Phase => Kind::Trace(Attribute::Phase),
        AttributeArg::Frequency => Kind::Trace(Attribute::Frequency),
        AttributeArg::Sweetness => Kind::Trace(Attribute::Sweetness),
        AttributeArg::Coherence | AttributeArg::Semblance => Kind::Window(CoherenceSpec {
            measure: match args.attribute {
                AttributeArg::Coherence => Measure::Coherence,
                _ => Measure::Semblance,
            },
            window: args.window.unwrap_or(DEFAULT_WINDOW),
            dip_steered: args.dip_steered,
        }),
    };
    if matches!(kind, Kind::Trace(_)) && (args.window.is_some() || args.dip_steered) {
        return Err(AttributeError::Refused {
            path: args.store.display().to_string(),
            problem: format!(
                "--window and --dip-steered are for coherence and semblance, not {}",
                kind.name()
            ),
        }
        .into());
    }
    let name = args.name.clone().unwrap_or_else(|| kind.name().into());
    let claim = Claim {
        overwrite: args.overwrite,
        break_lock: args.break_lock,
        resume: args.resume,
    };
    Ok((kind, name, claim))
}

pub fn run(args: AttributeArgs) -> Result<()> {
    super::args::local_only(
        &args.store,
        "on object storage, write through a plan (`seisocc plan …`, `seisocc task run`)",
    )?;
    let (kind, name, claim) = request(&args)?;
    let label = kind.name();
    let store = bricks::Store::open_any(&args.store)?;
    let shape = store.volume(&args.input)?.levels()[0].shape;
    // Progress in bytes of f32 traces (a trace is all its samples).
    let trace_bytes = 4 * shape[2] as u64;
    let bar = bytes_bar(shape[0] as u64 * shape[1] as u64 * trace_bytes, label);
    let progress = |n| bar.inc(n * trace_bytes);
    let summary = compute_kind(&args.store, kind, &args.input, &name, claim, &progress)?;
    bar.finish_and_clear();
    if let Some(c) = summary.resumed_at_column {
        eprintln!("resumed after column {c}");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "{} of {} into '{}' ({}): {} traces in {:.2} s",
            summary.attribute,
            summary.input,
            summary.name,
            summary.unit,
            summary.traces,
            summary.seconds
        );
    }
    Ok(())
}
