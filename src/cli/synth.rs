//! `seisocc synth channel|spheres|layers --dims IL,XL,NS -o OUT.sgy`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};

use seisocc::segy::{Endian, SampleFormat};
use seisocc::synth::{write_survey, SynthKind, SynthSpec};

use super::progress::bytes_bar;

#[derive(Clone, Copy, ValueEnum)]
pub enum KindArg {
    Channel,
    Spheres,
    Layers,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum FormatArg {
    Ibm,
    Ieee,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum EndianOut {
    Big,
    Little,
}

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc synth channel --dims 128,128,256 -o channel.sgy
  seisocc synth layers --dims 400,400,1500 --format ieee -o layers.sgy    (about 1 GB)
  seisocc synth spheres --dims 96,96,96 --endian little --seed 7 -o spheres.sgy")]
pub struct SynthArgs {
    /// Which scene.
    #[arg(value_enum)]
    pub kind: KindArg,
    /// Inlines, crosslines and samples per trace.
    #[arg(long, default_value = "128,128,256", value_name = "IL,XL,NS", value_parser = parse_dims)]
    pub dims: [usize; 3],
    /// Sample format.
    #[arg(long, value_enum, default_value_t = FormatArg::Ibm)]
    pub format: FormatArg,
    /// Byte order.
    #[arg(long, value_enum, default_value_t = EndianOut::Big)]
    pub endian: EndianOut,
    /// Seed of the noise and layers.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Parses `IL,XL,NS`: three positive integers.
pub fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    let parsed: Vec<usize> = s
        .split(',')
        .filter_map(|p| p.trim().parse().ok())
        .filter(|&v| v > 0)
        .collect();
    match parsed[..] {
        [a, b, c] if s.split(',').count() == 3 => Ok([a, b, c]),
        _ => Err(format!("'{s}' is not three positive integers IL,XL,NS")),
    }
}

pub fn spec(args: &SynthArgs) -> Result<SynthSpec> {
    Ok(SynthSpec {
        kind: match args.kind {
            KindArg::Channel => SynthKind::Channel,
            KindArg::Spheres => SynthKind::Spheres,
            KindArg::Layers => SynthKind::Layers,
        },
        dims: args.dims,
        seed: args.seed,
        format: match args.format {
            FormatArg::Ibm => SampleFormat::Ibm32,
            FormatArg::Ieee => SampleFormat::Ieee32,
        },
        endian: match args.endian {
            EndianOut::Big => Endian::Big,
            EndianOut::Little => Endian::Little,
        },
    })
}

pub fn run(args: SynthArgs) -> Result<()> {
    let spec = spec(&args)?;
    let [ni, nx, ns] = spec.dims;
    let bytes = ni as u64 * nx as u64 * (240 + 4 * ns as u64) + 3600;
    let bar = bytes_bar(bytes, "writing");
    let traces = write_survey(&args.output, &spec, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} ({traces} traces, {ni} × {nx} × {ns}, {} bytes)",
        args.output.display(),
        bytes
    );
    Ok(())
}
