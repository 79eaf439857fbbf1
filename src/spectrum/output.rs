//! The spectrum's CSV table.

use std::io::Write as _;
use std::path::Path;

use bricks::durable::{write_whole, Durability};

use super::bins::Spectrum;
use super::error::SpectrumError;

/// Writes the counts as CSV, one row per bin (zeros included), occlusion bins outer: the
/// amplitude, intensity and occlusion intervals of the bin, then its count. Written whole or not
/// at all.
pub fn write_csv(spectrum: &Spectrum, path: &Path) -> Result<(), SpectrumError> {
    write_whole(path, Durability::Synced, |w| {
        let n = spectrum.bins;
        let (lo, hi) = spectrum.range;
        let edge = |i: usize| i as f64 / n as f64;
        writeln!(
            w,
            "amplitude_lo,amplitude_hi,intensity_lo,intensity_hi,occlusion_lo,occlusion_hi,count"
        )?;
        for j in 0..n {
            for i in 0..n {
                let (s0, s1) = (edge(i), edge(i + 1));
                writeln!(
                    w,
                    "{},{},{s0},{s1},{},{},{}",
                    lo + (hi - lo) * s0,
                    lo + (hi - lo) * s1,
                    edge(j),
                    edge(j + 1),
                    spectrum.counts[j * n + i]
                )?;
            }
        }
        Ok(())
    })
    .map(|_| ())
    .map_err(SpectrumError::from)
}
