//! The store an ingest writes: the sample range of a quantised store, created with its
//! attributes (geometry, source, SEG-Y headers), trace headers and mask, or reopened to resume
//! with the statistics, histogram and pending coarse columns rebuilt from what is stored.

use std::path::Path;

use rayon::prelude::*;
use serde_json::{json, Map, Value};

use bricks::{
    halve, BrickError, BrickGrid, BrickStats, Encoding, PlainSpec, Store, Volume, VolumeSpec,
    WriteLock,
};

use super::journal::Journal;
use super::options::{IngestError, IngestOptions};
use super::pyramid::Progress;
use crate::segy::{Geometry, SegyFile};
use crate::store::levels::{column_stats, write_trace_mask, Histograms, Pyramid};
use crate::store::names;

/// Finite min and max of every sample (the quantisation range).
pub(super) fn sample_range(file: &SegyFile) -> Result<(f64, f64), IngestError> {
    let parts = file.scan(
        0..file.traces(),
        || (f32::INFINITY, f32::NEG_INFINITY),
        |(lo, hi), _, _, s| {
            for &v in s {
                if v.is_finite() {
                    *lo = lo.min(v);
                    *hi = hi.max(v);
                }
            }
        },
        &|_| {},
    )?;
    let (lo, hi) = parts
        .into_iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        });
    if lo > hi {
        return Err(IngestError::Refused {
            path: file.path().to_path_buf(),
            problem: "no finite sample to set a quantisation range from".into(),
        });
    }
    Ok((lo as f64, hi as f64))
}

pub(super) fn source_record(segy: &Path, file: &SegyFile, options: &IngestOptions) -> Value {
    json!({
        "path": segy.display().to_string(),
        "bytes": file.len(),
        "format": file.layout.format.code(),
        "byte_order": file.layout.endian.name(),
        "brick": options.brick,
        "quantize": options.quantize,
        "zstd_level": options.codec.zstd_level,
        "shuffle": options.codec.shuffle,
        "iline_byte": options.geometry.iline_byte,
        "xline_byte": options.geometry.xline_byte,
    })
}

pub(super) fn create_store(
    out: &Path,
    file: &SegyFile,
    geometry: &Geometry,
    grid: BrickGrid,
    encoding: Encoding,
    options: &IngestOptions,
    source: &Value,
) -> Result<(Store, Volume, Journal, WriteLock), IngestError> {
    let mut attrs = Map::new();
    attrs.insert(
        "seisocc".into(),
        json!({"version": env!("CARGO_PKG_VERSION"), "source": source}),
    );
    attrs.insert(names::GEOMETRY.into(), geometry_json(geometry, file));
    attrs.insert("textual_header".into(), json!(file.text[0].lines()));
    // The source's own headers, for `seisocc export --format segy`.
    let text_encoding = match file.text[0].encoding {
        crate::segy::TextEncoding::Ebcdic => "ebcdic",
        crate::segy::TextEncoding::Ascii => "ascii",
    };
    attrs.insert(
        names::SEGY_HEADERS.into(),
        json!({
            "text_encoding": text_encoding,
            "binary_hex": crate::segy::hex(file.binary.raw()),
            "byte_order": file.layout.endian.name(),
            "format": file.layout.format.code(),
        }),
    );
    let store = Store::create(out, attrs)?;
    let lock = store.lock_volume(names::AMPLITUDE, false)?;
    let mut produced = Map::new();
    produced.insert(
        "produced_by".into(),
        json!({"command": "ingest", "source": source}),
    );
    let volume = store.create_volume(&VolumeSpec {
        name: names::AMPLITUDE.into(),
        grid,
        encoding,
        codec: options.codec,
        attributes: produced,
    })?;
    write_trace_mask(&store, &grid, geometry.trace_mask().map(u8::from).collect())?;
    let journal = Journal {
        columns_done: 0,
        quantisation: None,
        source: source.clone(),
    };
    journal.save(out)?;
    Ok((store, volume, journal, lock))
}

pub(super) fn resume_store(
    out: &Path,
    source: &Value,
) -> Result<(Store, Volume, Journal, WriteLock), IngestError> {
    let store = Store::open_any(out)?;
    // Resuming is what a killed ingest's stale lock asks for: taken over; a running one is not.
    let lock = store.lock_volume(names::AMPLITUDE, true)?;
    if store.state()? == "complete" {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: "the store is complete: nothing to resume".into(),
        });
    }
    let journal = Journal::load(out)?;
    if &journal.source != source {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: format!(
                "was started from {} with other options; resume with the same file and options",
                journal.source
            ),
        });
    }
    let volume = store.volume(names::AMPLITUDE)?;
    Ok((store, volume, journal, lock))
}

/// The raw trace headers, one chunk per column (re-creating the metadata on resume keeps the
/// chunks already written).
pub(super) fn create_headers(
    store: &Store,
    grid: &BrickGrid,
    file: &SegyFile,
) -> Result<bricks::PlainArray, IngestError> {
    let hb = file.layout.header_bytes;
    let attrs = json!({"note": "raw trace header bytes (standard and additional), zeros where a trace is missing", "byte_order": file.layout.endian.name()});
    let spec = PlainSpec {
        path: names::TRACE_HEADERS,
        shape: &[grid.shape[0], grid.shape[1], hb],
        chunks: &[grid.brick, grid.brick, hb],
        dims: &["inline", "crossline", "header_byte"],
        attrs: attrs.as_object().cloned().unwrap_or_default(),
    };
    Ok(store.create_plain::<u8>(&spec, 0)?)
}

/// Statistics and histogram of the columns already stored (resume).
pub(super) fn rebuild(
    volume: &Volume,
    done: &[[usize; 2]],
    brick_stats: &mut [Option<Vec<BrickStats>>],
    accumulators: &Histograms,
) -> Result<(), IngestError> {
    let grid = volume.levels()[0];
    let rebuilt: Vec<Vec<BrickStats>> = done
        .par_iter()
        .map(|&c| {
            let e = grid.extent([c[0], c[1], 0]);
            let voxels = volume.read_region(
                0,
                [e[0].0, e[1].0, 0],
                [e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]],
            )?;
            accumulators.add(voxels.view());
            Ok(column_stats(&grid, voxels.view()))
        })
        .collect::<Result<_, BrickError>>()?;
    for (n, s) in rebuilt.into_iter().enumerate() {
        brick_stats[n] = Some(s);
    }
    Ok(())
}

/// Pending coarse columns of a partly done ingest, from the stored complete children.
pub(super) fn rebuild_pyramid(
    volume: &Volume,
    order: &[[usize; 2]],
    done: usize,
    pyramid: &mut Pyramid,
) -> Result<(), IngestError> {
    let levels = volume.levels();
    let progress = Progress::new(levels.len(), order, done);
    for k in 1..levels.len() {
        for parent in progress.partial(k) {
            for child in pyramid.children(k, parent) {
                if progress.is_complete(k - 1, child) {
                    let g = levels[k - 1];
                    let e = g.extent([child[0], child[1], 0]);
                    let data = volume.read_region(
                        k - 1,
                        [e[0].0, e[1].0, 0],
                        [e[0].1 - e[0].0, e[1].1 - e[1].0, g.shape[2]],
                    )?;
                    let completed = pyramid.feed(k, child, halve(data.view()));
                    debug_assert!(
                        completed.is_none(),
                        "a partial parent cannot complete from stored children"
                    );
                }
            }
        }
    }
    Ok(())
}

/// Geometry under the same keys as `info` on a SEG-Y file.
pub fn geometry_json(g: &Geometry, file: &SegyFile) -> Value {
    json!({
        "kind": g.kind,
        "sorting": g.sorting,
        "inlines": g.inlines,
        "crosslines": g.crosslines,
        "samples": g.samples,
        "traces": g.traces,
        "missing_traces": g.missing,
        "offsets": g.offsets,
        "selected_offset": g.selected_offset,
        "affine": g.affine,
        "corners": g.corners().map(|cs| cs.iter().map(|&(il, xl, x, y)| json!({"inline": il, "crossline": xl, "x": x, "y": y})).collect::<Vec<_>>()),
        "header_bytes": file.layout.header_bytes,
    })
}
