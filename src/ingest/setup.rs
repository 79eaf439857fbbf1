//! The store an ingest writes: the sample range of a quantised store, created with its
//! attributes (geometry, source, SEG-Y headers), trace headers and mask, or reopened to resume
//! with the statistics, histogram and pending coarse columns rebuilt from what is stored.

use std::path::Path;

use serde_json::{json, Map, Value};

use bricks::{BrickGrid, Encoding, PlainSpec, Store, Volume, VolumeSpec, WriteLock};

use super::journal::Journal;
use super::options::{IngestError, IngestOptions, Quantize};
use crate::segy::{Geometry, SegyFile};
use crate::store::levels::write_trace_mask;
use crate::store::names;

/// Finite min and max of every sample (the quantisation range).
fn sample_range(file: &SegyFile) -> Result<(f64, f64), IngestError> {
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

/// The survey opened as `options` say, its geometry and the store's grid (`out`: the store
/// named in a refusal of the brick size).
pub(super) fn open_survey(
    segy: &Path,
    out: &Path,
    options: &IngestOptions,
) -> Result<(SegyFile, crate::segy::Geometry, BrickGrid), IngestError> {
    if !bricks::grid::valid_brick_size(options.brick) {
        return Err(IngestError::Refused {
            path: out.to_path_buf(),
            problem: format!(
                "--brick {} is not a power of two from 16 to 256",
                options.brick
            ),
        });
    }
    let file = SegyFile::open(segy, &options.read)?;
    let geometry = crate::segy::infer_geometry(&file, &options.geometry)?;
    let grid = BrickGrid::new(
        [
            geometry.inlines.count,
            geometry.crosslines.count,
            geometry.samples.count,
        ],
        options.brick,
    );
    Ok((file, geometry, grid))
}

/// How samples are stored: f32, or quantised over the survey's range (a pass over the file).
pub(super) fn encoding_for(file: &SegyFile, quantize: Quantize) -> Result<Encoding, IngestError> {
    Ok(match quantize {
        Quantize::None => Encoding::F32,
        q => {
            let (min, max) = sample_range(file)?;
            Encoding::quantised(if q == Quantize::I16 { 16 } else { 8 }, min, max)
        }
    })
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

/// The store at `out`, its amplitude volume, journal and writer's lock: created, or with
/// `options.resume` reopened where an ingest of `source` was stopped (a stale lock taken over,
/// the start made again where the kill came before the volume or its journal existed; nothing
/// there at all: a fresh start). `encoding` is asked for only when the volume is created.
pub(super) fn open_or_create(
    out: &Path,
    file: &SegyFile,
    geometry: &Geometry,
    grid: BrickGrid,
    options: &IngestOptions,
    source: &Value,
    encoding: impl FnOnce() -> Result<Encoding, IngestError>,
) -> Result<(Store, Volume, Journal, WriteLock), IngestError> {
    let refused = |problem: String| IngestError::Refused {
        path: out.to_path_buf(),
        problem,
    };
    let (store, lock) = if options.resume && out.exists() {
        let store = Store::open_any(out)?;
        // Resuming is what a killed ingest's stale lock asks for: taken over; a running one is not.
        let lock = store.lock_volume(names::AMPLITUDE, true)?;
        if store.state()? == "complete" {
            return Err(refused("the store is complete: nothing to resume".into()));
        }
        let started = store.root_attributes()?["seisocc"]["source"].clone();
        if &started != source {
            return Err(refused(format!(
                "was started from {started} with other options; resume with the same file and options"
            )));
        }
        // The killed ingest's half-written files (never renamed into place).
        bricks::durable::remove_stale_partials(out, None)?;
        (store, lock)
    } else {
        if out.exists() {
            return Err(refused("already exists: remove it, choose another name, or continue an unfinished ingest with --resume".into()));
        }
        let store = Store::create(out, store_attributes(file, geometry, source))?;
        let lock = store.lock_volume(names::AMPLITUDE, false)?;
        (store, lock)
    };
    if Journal::path(out).exists() {
        let journal = Journal::load(out)?;
        let volume = store.volume(names::AMPLITUDE)?;
        return Ok((store, volume, journal, lock));
    }
    // No journal yet: no column was written. The volume and trace mask are (re)made, then the
    // journal, which resume relies on from then on.
    let volume = make_volume(&store, geometry, grid, options, source, encoding()?)?;
    let journal = Journal {
        columns_done: 0,
        quantisation: None,
        source: source.clone(),
    };
    journal.save(out)?;
    Ok((store, volume, journal, lock))
}

/// The amplitude volume (no column written yet) and the trace mask.
pub(super) fn make_volume(
    store: &Store,
    geometry: &Geometry,
    grid: BrickGrid,
    options: &IngestOptions,
    source: &Value,
    encoding: Encoding,
) -> Result<Volume, IngestError> {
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
    write_trace_mask(store, &grid, geometry.trace_mask().map(u8::from).collect())?;
    Ok(volume)
}

/// The store's root attributes: the tool and source, the geometry, the source's headers.
pub(super) fn store_attributes(
    file: &SegyFile,
    geometry: &Geometry,
    source: &Value,
) -> Map<String, Value> {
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
    attrs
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
