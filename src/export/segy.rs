//! `--format segy`: one stored array as a SEG-Y file with the source's headers.
//!
//! The textual header is the source's, with one line saying what the file holds; the binary
//! header is the source's (kept by ingest), with the format, sample count and interval of this
//! file; each trace header is the source's own (kept in `/trace_headers`), its sample count and
//! delay set for the exported samples. Traces go out in the source's order (inline- or
//! crossline-sorted), missing traces stay missing, and samples are IEEE floats (format 5) or IBM
//! (format 1, `--ibm`), so that amplitude exported from an unquantised store is the source's
//! traces bit for bit, and IBM exported as IBM byte for byte. Coarse levels, and stores without
//! source headers, get standard post-stack headers built from the geometry.
//!
//! Traces are read in slabs of lines along the slow axis, as thick as a brick where memory
//! allows (256 MiB), so memory holds one slab whatever the survey's size.

use std::path::Path;

use serde_json::Value;

use bricks::Store;

use super::error::{refused, ExportError};
use super::layer::Layer;
use super::placement::Placement;
use crate::segy::{trace_header_byte as byte, TRACE_HEADER_SIZE};
use crate::segy::{
    unhex, Endian, SampleFormat, SegyWriter, TextEncoding, TraceHeaderBuilder, WriterSpec,
};
use crate::store::names;
use crate::store::region::VoxelRegion;

const SLAB_BYTES: usize = 256 << 20;

/// What a SEG-Y export wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SegyReport {
    pub traces: u64,
    pub samples: usize,
    pub format: u16,
    /// "source" (the source's headers) or "built" (from the geometry).
    pub headers: &'static str,
    pub sorting: String,
}

struct Headers {
    endian: Endian,
    text: Vec<String>,
    encoding: TextEncoding,
    binary: Option<[u8; 400]>,
    /// Per-trace source headers are stored and apply (level 0).
    traces: bool,
    header_bytes: usize,
}

fn source_headers(store: &Store, attrs: &serde_json::Map<String, Value>, level: usize) -> Headers {
    let sh = &attrs
        .get(names::SEGY_HEADERS)
        .cloned()
        .unwrap_or(Value::Null);
    let endian = match sh["byte_order"].as_str() {
        Some("little") => Endian::Little,
        _ => Endian::Big,
    };
    let encoding = match sh["text_encoding"].as_str() {
        Some("ascii") => TextEncoding::Ascii,
        _ => TextEncoding::Ebcdic,
    };
    let binary = sh["binary_hex"]
        .as_str()
        .and_then(unhex)
        .and_then(|b| <[u8; 400]>::try_from(b).ok());
    let text: Vec<String> = attrs
        .get("textual_header")
        .and_then(|t| serde_json::from_value(t.clone()).ok())
        .unwrap_or_default();
    let header_bytes = attrs
        .get(names::GEOMETRY)
        .and_then(|g| g["header_bytes"].as_u64())
        .unwrap_or(240) as usize;
    Headers {
        endian,
        text,
        encoding,
        binary,
        traces: level == 0 && store.exists(names::TRACE_HEADERS),
        header_bytes,
    }
}

/// The textual header with `line` put on the first blank card (or the 39th).
fn text_with(mut lines: Vec<String>, line: &str) -> Vec<String> {
    lines.resize(40, String::new());
    let blank = |l: &String| {
        let t = l.trim();
        t.is_empty() || (t.len() <= 3 && t.starts_with('C'))
    };
    let n = lines.iter().position(blank).unwrap_or(38);
    let mut card = format!("C{:>2} {line}", n + 1);
    card.truncate(80);
    lines[n] = card;
    lines
}

/// Writes `layer` at `level` over `region` as SEG-Y at `output`.
#[allow(clippy::too_many_arguments)]
pub fn write(
    store: &Store,
    layer: &Layer,
    level: usize,
    region: VoxelRegion,
    placement: &Placement,
    geometry: &Value,
    ibm: bool,
    output: &Path,
    overwrite: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SegyReport, ExportError> {
    if output.exists() && !overwrite {
        return Err(refused(
            output,
            "exists: choose another output, or --overwrite",
        ));
    }
    let attrs = store.root_attributes()?;
    let h = source_headers(store, &attrs, level);
    let f = 1usize << level;
    let dims = region.shape();
    let interval = geometry["samples"]["interval_us"]
        .as_f64()
        .unwrap_or(4000.0)
        * f as f64;
    if interval.fract() != 0.0 || !(1.0..=65535.0).contains(&interval) {
        return Err(refused(output, format!("a sample interval of {interval} µs at level {level} does not fit SEG-Y's 16-bit field")));
    }
    let interval_us = interval as u16;
    let start_ms = geometry["samples"]["start"].as_f64().unwrap_or(0.0);
    // The first exported sample's time (a coarse sample sits at the centre of those it averages).
    let dt0_ms = interval / f as f64 / 1000.0;
    let t0 = start_ms + (region.lo[2] as f64 * f as f64 + (f as f64 - 1.0) / 2.0) * dt0_ms;
    let what = format!("SEISOCC EXPORT {} LEVEL {level}", layer.name.to_uppercase());
    let text = text_with(h.text.clone(), &what);
    let format = if ibm {
        SampleFormat::Ibm32
    } else {
        SampleFormat::Ieee32
    };
    let spec = WriterSpec {
        format,
        endian: h.endian,
        samples: dims[2],
        interval_us,
        text,
        text_encoding: h.encoding,
    };
    let mut writer = SegyWriter::create_with(output, spec, h.binary)?;

    let all_samples = geometry["samples"]["count"].as_u64() == Some(dims[2] as u64);
    let cut = (!all_samples).then_some((dims[2], t0));
    let crossline_sorted = geometry["sorting"].as_str() == Some("crossline");
    // (outer, inner) axes: traces go out with the inner axis fastest.
    let (outer, inner) = if crossline_sorted { (1, 0) } else { (0, 1) };
    let brick = layer.volume().levels()[level].brick;
    let per_line = dims[inner] * dims[2] * 4 + dims[inner] * h.header_bytes;
    let thick = (SLAB_BYTES / per_line.max(1)).clamp(1, brick);
    let il = |i: usize| line(geometry, "inlines", i * f);
    let xl = |j: usize| line(geometry, "crosslines", j * f);
    let mut traces = 0u64;
    let mut o = region.lo[outer];
    while o < region.hi[outer] {
        let end = (o + thick).min(region.hi[outer]);
        let mut lo = region.lo;
        let mut shape = dims;
        lo[outer] = o;
        shape[outer] = end - o;
        let data = layer.read(level, lo, shape)?;
        let data = data.as_standard_layout();
        let samples = data.as_slice().expect("standard layout");
        let stored = if h.traces {
            Some(store.read_plain_region::<u8>(
                names::TRACE_HEADERS,
                &[lo[0], lo[1], 0],
                &[shape[0], shape[1], h.header_bytes],
            )?)
        } else {
            None
        };
        let mask = if level == 0 && store.exists(names::TRACE_MASK) {
            Some(store.read_plain_region::<u8>(
                names::TRACE_MASK,
                &[lo[0], lo[1]],
                &[shape[0], shape[1]],
            )?)
        } else {
            None
        };
        for a in 0..shape[outer] {
            for b in 0..shape[inner] {
                let (ti, tj) = if crossline_sorted { (b, a) } else { (a, b) };
                let t = ti * shape[1] + tj;
                let trace = &samples[t * dims[2]..(t + 1) * dims[2]];
                let live = match &mask {
                    Some(m) => m[t] != 0,
                    None => trace.iter().any(|v| v.is_finite()),
                };
                if !live {
                    continue;
                }
                let (i, j) = (lo[0] + ti, lo[1] + tj);
                let header = match &stored {
                    Some(s) => {
                        let raw: [u8; TRACE_HEADER_SIZE] = s
                            [t * h.header_bytes..t * h.header_bytes + TRACE_HEADER_SIZE]
                            .try_into()
                            .expect("240 bytes");
                        retimed(raw, h.endian, cut)
                    }
                    None => {
                        let xy = placement.world([i as f64, j as f64, 0.0]);
                        let mut b = TraceHeaderBuilder::post_stack(
                            h.endian,
                            traces as u32 + 1,
                            il(i),
                            xl(j),
                            [xy[0], xy[1]],
                            dims[2],
                            interval_us,
                        );
                        b.set(
                            byte::DELAY_RECORDING_TIME,
                            2,
                            t0.round().clamp(i16::MIN as f64, i16::MAX as f64) as i32,
                        );
                        *b.bytes()
                    }
                };
                writer.write_trace(&header, trace)?;
                traces += 1;
            }
        }
        progress((shape[0] * shape[1] * shape[2]) as u64);
        o = end;
    }
    writer.finish()?;
    Ok(SegyReport {
        traces,
        samples: dims[2],
        format: format.code(),
        headers: if h.traces { "source" } else { "built" },
        sorting: if crossline_sorted {
            "crossline"
        } else {
            "inline"
        }
        .into(),
    })
}

/// The line number of level-0 index `i` on axis `name`.
fn line(geometry: &Value, name: &str, i: usize) -> i32 {
    let first = geometry[name]["first"].as_i64().unwrap_or(0);
    let step = geometry[name]["step"].as_i64().unwrap_or(1);
    (first + i as i64 * step) as i32
}

/// A source trace header, as it is where the export keeps every sample (a stored header serves
/// level 0 only, so the interval stays); where the region cuts the samples, with this file's
/// sample count and the delay of its first sample.
fn retimed(
    mut raw: [u8; TRACE_HEADER_SIZE],
    e: Endian,
    cut: Option<(usize, f64)>,
) -> [u8; TRACE_HEADER_SIZE] {
    let Some((samples, t0_ms)) = cut else {
        return raw;
    };
    let at = |b: usize| b - 1;
    e.put_u16(
        &mut raw[at(byte::SAMPLE_COUNT)..],
        samples.min(u16::MAX as usize) as u16,
    );
    let scalar = e.i16(&raw[at(byte::TIME_SCALAR)..]) as f64;
    let unit = if scalar > 0.0 {
        scalar
    } else if scalar < 0.0 {
        1.0 / -scalar
    } else {
        1.0
    };
    let delay = (t0_ms / unit)
        .round()
        .clamp(i16::MIN as f64, i16::MAX as f64) as i16;
    e.put_u16(&mut raw[at(byte::DELAY_RECORDING_TIME)..], delay as u16);
    raw
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_export_line_goes_on_the_first_blank_card() {
        let lines: Vec<String> = (1..=40)
            .map(|n| {
                if n < 5 {
                    format!("C{n:>2} SURVEY X")
                } else {
                    format!("C{n:>2}")
                }
            })
            .collect();
        let out = text_with(lines, "SEISOCC EXPORT AMPLITUDE LEVEL 0");
        assert_eq!(out[4], "C 5 SEISOCC EXPORT AMPLITUDE LEVEL 0");
        assert_eq!(out[3], "C 4 SURVEY X");
        let full: Vec<String> = (1..=40).map(|n| format!("C{n:>2} TEXT")).collect();
        assert!(text_with(full, "X").get(38).unwrap().starts_with("C39 X"));
    }
}
