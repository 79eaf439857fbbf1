//! Gathering one column of bricks' traces from the SEG-Y file (the column order, Morton, is
//! [`crate::store::levels::columns_in_order`]).

use bricks::BrickGrid;

use crate::segy::{Geometry, SegyError, SegyFile};

pub use crate::store::levels::{columns_in_order, morton};

/// One column's voxels and trace headers, read from the file.
pub struct ColumnData {
    pub column: [usize; 2],
    /// Brick after brick down the samples (each brick³ in C order), so that every brick is
    /// written, summarised and halved from where it lies; the canonical NaN outside the column's
    /// extent, where a trace is missing, and for NaN or infinite samples (invalid).
    pub voxels: Vec<f32>,
    /// (inlines, crosslines, samples) of the column inside the volume.
    pub extent: [usize; 3],
    /// The raw headers (all of each trace's header bytes), zeros where a trace is missing,
    /// padded to brick × brick traces.
    pub headers: Vec<u8>,
    /// Traces read.
    pub traces: u64,
}

thread_local! {
    /// A worker's buffer for a run of traces' bytes (reused: a fresh one costs page faults).
    static RUN: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Reads column `column` of `grid` (level 0) from `file`. `reuse` is an earlier column's voxels,
/// whose buffer is refilled when its length fits (a fresh column-sized allocation costs page
/// faults and zeroing every time); a fresh one is on huge pages ([`crate::util::huge_pages`]: each
/// trace is written into every brick of the column, a megabyte apart, so with 4 KiB pages
/// nearly every segment would miss the TLB).
///
/// Each inline's traces are read a run of consecutive traces at a time
/// ([`SegyFile::read_traces`]: one positioned read into a buffer that stays in cache, nothing
/// mapped), and each trace is decoded straight into its rows of the column's bricks: the column
/// is then written brick by brick without gathering its bricks, which would be a strided read of
/// a column far larger than the cache.
pub fn read_column(
    file: &SegyFile,
    geometry: &Geometry,
    grid: &BrickGrid,
    column: [usize; 2],
    reuse: Option<Vec<f32>>,
) -> Result<ColumnData, SegyError> {
    let e = grid.extent([column[0], column[1], 0]);
    let (ni, nj, ns) = (e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]);
    let hb = file.layout.header_bytes;
    let tb = file.layout.trace_bytes;
    let b = grid.brick;
    let (chunks, n3) = (ns.div_ceil(b), b * b * b);
    // Every value is written below (a trace's samples, NaN after them and for absent traces),
    // so a reused buffer needs no clearing.
    let mut voxels = match reuse {
        Some(v) if v.len() == n3 * chunks => v,
        _ => crate::util::huge_pages::filled(n3 * chunks, f32::NAN),
    };
    let mut headers = vec![0u8; b * b * hb];
    let mut traces = 0;
    RUN.with_borrow_mut(|buf| {
        for i in 0..b {
            let at = |j: usize| {
                (i < ni && j < nj)
                    .then(|| geometry.trace_at(e[0].0 + i, e[1].0 + j))
                    .flatten()
            };
            let mut j = 0;
            while j < b {
                let Some(t) = at(j) else {
                    for z in 0..chunks {
                        voxels[z * n3 + (i * b + j) * b..][..b].fill(f32::NAN);
                    }
                    j += 1;
                    continue;
                };
                let mut run = 1;
                while j + run < b && at(j + run) == Some(t + run as u64) {
                    run += 1;
                }
                let raw = file.read_traces(t..t + run as u64, buf)?;
                for (k, raw) in raw.chunks_exact(tb).enumerate() {
                    let row = i * b + j + k;
                    headers[row * hb..][..hb].copy_from_slice(&raw[..hb]);
                    // Segment z of the trace into its row of brick z; NaN and infinities
                    // become the NaN.
                    file.layout.format.decode_valid_segments(
                        file.layout.endian,
                        &raw[hb..],
                        ns,
                        (&mut voxels[row * b..], b, n3),
                    );
                }
                traces += run as u64;
                j += run;
            }
        }
        Ok::<(), SegyError>(())
    })?;
    Ok(ColumnData {
        column,
        voxels,
        extent: [ni, nj, ns],
        headers,
        traces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_codes_group_parents() {
        assert_eq!(
            [
                morton(0, 0),
                morton(0, 1),
                morton(1, 0),
                morton(1, 1),
                morton(2, 0)
            ],
            [0, 1, 2, 3, 8]
        );
        for (i, j) in [(5, 9), (1000, 3), (77, 77)] {
            assert_eq!(morton(i, j) >> 2, morton(i / 2, j / 2));
        }
        let cols = columns_in_order(&BrickGrid::new([100, 50, 10], 16));
        assert_eq!(cols.len(), 7 * 4);
        assert_eq!(cols[..4], [[0, 0], [0, 1], [1, 0], [1, 1]]);
    }
}
