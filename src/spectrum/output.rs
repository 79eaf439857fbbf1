//! The spectrum's files: the CSV table, and the atomic write (`PATH.partial`, then a rename)
//! that it and the PNG go through.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::{Spectrum, SpectrumError};

/// Writes the counts as CSV, one row per bin (zeros included), occlusion bins outer: the
/// amplitude, intensity and occlusion intervals of the bin, then its count. Atomic (written to
/// `PATH.partial`, then renamed).
pub fn write_csv(spectrum: &Spectrum, path: &Path) -> Result<(), SpectrumError> {
    write_atomic(path, |w| {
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
}

/// Writes a file through `PATH.partial` and a rename, so that `path` is either the old file or
/// the whole new one.
pub(crate) fn write_atomic(
    path: &Path,
    body: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), SpectrumError> {
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let fail = |action: &'static str| {
        let path = path.to_path_buf();
        move |source| SpectrumError::Write {
            path,
            action,
            source,
        }
    };
    let file = std::fs::File::create(&partial).map_err(fail("cannot create"))?;
    let mut w = std::io::BufWriter::new(file);
    let written = body(&mut w)
        .and_then(|_| w.flush())
        .and_then(|_| w.get_ref().sync_all());
    if let Err(e) = written {
        let _ = std::fs::remove_file(&partial);
        return Err(fail("cannot write")(e));
    }
    drop(w);
    std::fs::rename(&partial, path).map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        fail("cannot rename into place")(e)
    })
}
