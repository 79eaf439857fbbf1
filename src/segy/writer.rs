//! Writing SEG-Y files, trace by trace, in bounded memory.
//!
//! Writes IBM or IEEE floats, big- or little-endian, with a textual header (EBCDIC by default),
//! a binary header and a standard trace header per trace, laid out so that segyio reads the file
//! back with the same geometry. Big-endian files are written as rev 1; little-endian ones as
//! rev 2 with the byte-order constant 16909060, the only way the standard allows that order;
//! traces of more than 65535 samples use the rev 2 32-bit count.
//!
//! The file is written under a temporary name beside the target and renamed into place by
//! [`SegyWriter::finish`], so an existing file is never left half-overwritten.

use std::path::{Path, PathBuf};

use bricks::durable::{Durability, StagedFile};

use super::binary::{byte, BINARY_HEADER_SIZE};
use super::error::{Result, SegyError};
use super::format::{Endian, SampleFormat};
use super::header::{self, TRACE_HEADER_SIZE};
use super::text::{encode_text_header, TextEncoding};

/// What the file will hold.
#[derive(Clone, Debug)]
pub struct WriterSpec {
    pub format: SampleFormat,
    pub endian: Endian,
    pub samples: usize,
    /// Sample interval in microseconds.
    pub interval_us: u16,
    /// Lines of the textual header (80 characters each at most, 40 lines).
    pub text: Vec<String>,
    pub text_encoding: TextEncoding,
}

/// A trace header under construction: 240 zero bytes and typed setters.
#[derive(Clone)]
pub struct TraceHeaderBuilder {
    bytes: [u8; TRACE_HEADER_SIZE],
    endian: Endian,
}

impl TraceHeaderBuilder {
    pub fn new(endian: Endian) -> TraceHeaderBuilder {
        TraceHeaderBuilder {
            bytes: [0; TRACE_HEADER_SIZE],
            endian,
        }
    }

    /// Sets the 2- or 4-byte field at 1-based `byte`.
    pub fn set(&mut self, byte: usize, size: usize, value: i32) -> &mut Self {
        let b = &mut self.bytes[byte - 1..];
        if size == 2 {
            self.endian.put_u16(b, value as i16 as u16);
        } else {
            self.endian.put_u32(b, value as u32);
        }
        self
    }

    /// The fields a post-stack 3D trace needs: sequence numbers, inline/crossline (at 189/193 and
    /// as field record/CDP), CDP X/Y with scalar, sample count and interval.
    pub fn post_stack(
        endian: Endian,
        sequence: u32,
        inline: i32,
        crossline: i32,
        cdp_xy: [f64; 2],
        samples: usize,
        interval_us: u16,
    ) -> Self {
        let mut h = TraceHeaderBuilder::new(endian);
        let scalar = -100; // centimetre precision
        h.set(1, 4, sequence as i32)
            .set(5, 4, sequence as i32)
            .set(9, 4, inline)
            .set(header::byte::CDP, 4, crossline)
            .set(29, 2, 1) // seismic data
            .set(header::byte::SOURCE_GROUP_SCALAR, 2, scalar)
            .set(header::byte::CDP_X, 4, (cdp_xy[0] * 100.0).round() as i32)
            .set(header::byte::CDP_Y, 4, (cdp_xy[1] * 100.0).round() as i32)
            .set(
                header::byte::SAMPLE_COUNT,
                2,
                samples.min(u16::MAX as usize) as i32,
            )
            .set(header::byte::SAMPLE_INTERVAL, 2, interval_us as i32)
            .set(header::byte::INLINE_3D, 4, inline)
            .set(header::byte::CROSSLINE_3D, 4, crossline);
        h
    }

    pub fn bytes(&self) -> &[u8; TRACE_HEADER_SIZE] {
        &self.bytes
    }
}

/// Writes a SEG-Y file trace by trace.
pub struct SegyWriter {
    out: StagedFile,
    path: PathBuf,
    spec: WriterSpec,
    encoded: Vec<u8>,
    traces: u64,
}

impl SegyWriter {
    pub fn create(path: impl AsRef<Path>, spec: WriterSpec) -> Result<SegyWriter> {
        Self::create_with(path, spec, None)
    }

    /// Like [`SegyWriter::create`], with a source's binary header kept (its fields as they
    /// are, the original recording's count and interval among them) but for what this file
    /// changes: format, sample count and interval, and no extended textual headers, additional
    /// trace headers or trailers.
    pub fn create_with(
        path: impl AsRef<Path>,
        spec: WriterSpec,
        binary: Option<[u8; BINARY_HEADER_SIZE]>,
    ) -> Result<SegyWriter> {
        let path = path.as_ref().to_path_buf();
        if !spec.format.writable() {
            return Err(SegyError::Option {
                path,
                problem: format!(
                    "cannot write sample format {}: only 1 (IBM) and 5 (IEEE) are written",
                    spec.format
                ),
            });
        }
        if spec.samples == 0 || spec.samples > i32::MAX as usize {
            return Err(SegyError::Option {
                path,
                problem: format!("{} samples per trace cannot be written", spec.samples),
            });
        }
        let out = StagedFile::create(&path, 4 << 20)?;
        let mut writer = SegyWriter {
            out,
            path,
            encoded: vec![0; spec.samples * 4],
            spec,
            traces: 0,
        };
        let text = encode_text_header(&writer.spec.text, writer.spec.text_encoding);
        let binary = match binary {
            Some(raw) => patched_binary_header(&writer.spec, raw),
            None => binary_header(&writer.spec),
        };
        writer.write(&text)?;
        writer.write(&binary)?;
        Ok(writer)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        Ok(self.out.write(bytes)?)
    }

    /// Appends one trace: its 240-byte header and `samples` (exactly `spec.samples` of them).
    pub fn write_trace(&mut self, header: &[u8; TRACE_HEADER_SIZE], samples: &[f32]) -> Result<()> {
        if samples.len() != self.spec.samples {
            return Err(SegyError::Option {
                path: self.path.clone(),
                problem: format!(
                    "trace {} has {} samples, the file {}",
                    self.traces,
                    samples.len(),
                    self.spec.samples
                ),
            });
        }
        self.spec
            .format
            .encode(self.spec.endian, samples, &mut self.encoded);
        self.write(header)?;
        let encoded = std::mem::take(&mut self.encoded);
        let result = self.write(&encoded);
        self.encoded = encoded;
        self.traces += 1;
        result
    }

    /// Flushes, syncs and renames the file into place; returns the number of traces. A writer
    /// dropped unfinished (an error or a panic on the way) leaves no partial file behind.
    pub fn finish(self) -> Result<u64> {
        self.out.commit(Durability::Synced)?;
        Ok(self.traces)
    }
}

fn binary_header(spec: &WriterSpec) -> [u8; BINARY_HEADER_SIZE] {
    let e = spec.endian;
    let mut raw = [0u8; BINARY_HEADER_SIZE];
    let at = |b: usize| b - 3201;
    e.put_u16(&mut raw[at(byte::INTERVAL)..], spec.interval_us);
    e.put_u16(&mut raw[at(byte::INTERVAL + 2)..], spec.interval_us);
    let short = if spec.samples <= u16::MAX as usize {
        spec.samples as u16
    } else {
        0
    };
    e.put_u16(&mut raw[at(byte::SAMPLES)..], short);
    e.put_u16(&mut raw[at(byte::SAMPLES + 2)..], short);
    e.put_u16(&mut raw[at(byte::FORMAT)..], spec.format.code());
    e.put_u16(&mut raw[at(byte::SORTING_CODE)..], 4); // horizontally stacked
    e.put_u16(&mut raw[at(byte::MEASUREMENT_SYSTEM)..], 1); // metres
    let rev2 = spec.endian == Endian::Little || short == 0;
    if rev2 {
        e.put_u32(&mut raw[at(byte::EXT_SAMPLES)..], spec.samples as u32);
        e.put_u32(&mut raw[at(byte::BYTE_ORDER_CONSTANT)..], 0x0102_0304);
        raw[at(byte::REVISION)] = 2;
    } else {
        raw[at(byte::REVISION)] = 1;
    }
    e.put_u16(&mut raw[at(byte::FIXED_LENGTH)..], 1);
    raw
}

fn patched_binary_header(
    spec: &WriterSpec,
    mut raw: [u8; BINARY_HEADER_SIZE],
) -> [u8; BINARY_HEADER_SIZE] {
    let e = spec.endian;
    let at = |b: usize| b - 3201;
    let short = if spec.samples <= u16::MAX as usize {
        spec.samples as u16
    } else {
        0
    };
    e.put_u16(&mut raw[at(byte::INTERVAL)..], spec.interval_us);
    e.put_u16(&mut raw[at(byte::SAMPLES)..], short);
    e.put_u16(&mut raw[at(byte::FORMAT)..], spec.format.code());
    if raw[at(byte::REVISION)] >= 2 || short == 0 {
        e.put_u32(&mut raw[at(byte::EXT_SAMPLES)..], spec.samples as u32);
    }
    e.put_u16(&mut raw[at(byte::EXT_TEXT_HEADERS)..], 0);
    e.put_u16(&mut raw[at(byte::ADDITIONAL_TRACE_HEADERS)..], 0);
    e.put_u32(&mut raw[at(byte::TRAILER_STANZAS)..], 0);
    raw
}
