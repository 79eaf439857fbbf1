//! Gathering one column of bricks' traces from the SEG-Y file (the column order, Morton, is
//! [`crate::levels::columns_in_order`]).

use bricks::BrickGrid;

use crate::segy::{Geometry, SegyError, SegyFile};

pub use crate::levels::{columns_in_order, morton};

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

/// Reads column `column` of `grid` (level 0) from `file`, then hands the traces' mapped pages
/// back. `reuse` is an earlier column's voxels, whose buffer is refilled when its length fits
/// (a fresh column-sized allocation costs page faults and zeroing every time).
///
/// Each trace is decoded straight into its rows of the column's bricks: the column is then
/// written brick by brick without gathering its bricks (measured: the gather was 8% of an
/// ingest's time, a strided read of a column far larger than the cache).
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
    let size = file.layout.format.size();
    let b = grid.brick;
    let (chunks, n3) = (ns.div_ceil(b), b * b * b);
    // Every value is written below (a trace's samples, NaN after them and for absent traces),
    // so a reused buffer needs no clearing.
    let mut voxels = match reuse {
        Some(v) if v.len() == n3 * chunks => v,
        _ => vec![f32::NAN; n3 * chunks],
    };
    let mut headers = vec![0u8; b * b * hb];
    let mut traces = 0;
    let mut run: Option<std::ops::Range<u64>> = None;
    for i in 0..b {
        for j in 0..b {
            let row = (i * b + j) * b;
            let present = (i < ni && j < nj)
                .then(|| geometry.trace_at(e[0].0 + i, e[1].0 + j))
                .flatten();
            let Some(t) = present else {
                for z in 0..chunks {
                    voxels[z * n3 + row..][..b].fill(f32::NAN);
                }
                continue;
            };
            let raw = file.trace_bytes(t)?;
            headers[(i * b + j) * hb..][..hb].copy_from_slice(&raw[..hb]);
            let samples = &raw[hb..];
            for z in 0..chunks {
                let out = &mut voxels[z * n3 + row..][..b];
                let len = (ns - z * b).min(b);
                let (out, after) = out.split_at_mut(len);
                // NaN and infinities become the NaN.
                file.layout
                    .format
                    .decode_valid(file.layout.endian, &samples[z * b * size..], out);
                after.fill(f32::NAN);
            }
            traces += 1;
            // A run of consecutive traces is handed back as soon as the next trace is elsewhere:
            // the kernel may map a whole large page-cache folio (2 MiB) per fault, so holding a
            // column's 64-odd runs until its end kept up to 4 columns' worth of file pages
            // mapped (measured: 109 MB of a 256 MiB budget, with one column in flight).
            match &mut run {
                Some(r) if r.end == t => r.end = t + 1,
                _ => {
                    if let Some(r) = run.replace(t..t + 1) {
                        file.release_traces(r);
                    }
                }
            }
        }
    }
    if let Some(r) = run {
        file.release_traces(r);
    }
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
