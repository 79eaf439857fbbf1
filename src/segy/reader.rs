//! Opening a SEG-Y file: its headers, the layout of its traces, and parallel access to them.
//!
//! # Memory map
//! The file is memory-mapped read-only (memmap2) and traces are decoded straight from the map,
//! in parallel with rayon, one window of traces at a time. Pages of a finished window are handed
//! back to the kernel (`MADV_DONTNEED` on a read-only file mapping only drops our reference: the
//! page cache keeps the data and a later access reads it again), so the resident set stays at a
//! few windows however large the file is.
//!
//! As with ripgrep, mapping is a choice with a known risk: if another process truncates or
//! rewrites the file while it is mapped, reads may see the new bytes, and a truncation (or a
//! disk's read error on a mapped page) is SIGBUS, which `util::mapped` turns into a message
//! naming the file and exit code 1. A SEG-Y survey is not normally written while it is read; if
//! yours may be, or its disk is failing, set
//! `SEISOCC_NO_MMAP=1` (or [`ReadOptions::mmap`] = false) to use positioned reads instead, which
//! is also what happens when mapping fails (for example on some network file systems).

use std::borrow::Cow;
use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use memmap2::Mmap;
use rayon::prelude::*;

use super::binary::{self, BinaryHeader, BINARY_HEADER_SIZE};
use super::error::{Result, SegyError};
use super::format::{Endian, SampleFormat};
use super::header::{TraceHeader, TRACE_HEADER_SIZE};
use super::text::{TextHeader, TEXT_HEADER_SIZE};

/// Bytes before the first extended textual header.
const FILE_HEADERS_SIZE: u64 = TEXT_HEADER_SIZE as u64 + BINARY_HEADER_SIZE as u64;

/// How to open a file.
#[derive(Clone, Debug)]
pub struct ReadOptions {
    /// Force a byte order instead of detecting it.
    pub endian: Option<Endian>,
    /// Force a sample format instead of the binary header's.
    pub format: Option<SampleFormat>,
    /// Map the file (the default unless `SEISOCC_NO_MMAP` is set) or read it.
    pub mmap: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            endian: None,
            format: None,
            mmap: std::env::var_os("SEISOCC_NO_MMAP").is_none_or(|v| v.is_empty() || v == "0"),
        }
    }
}

/// Where trace bytes come from.
enum Source {
    /// The map, and the file for positioned reads of scattered headers (which, mapped, would
    /// fault in pages all over the file).
    Map(Mmap, File),
    Read(File),
    Bytes(Vec<u8>),
}

impl Source {
    /// `len` bytes at `offset`: borrowed from the map, or read into `buf`.
    fn read_at<'a>(
        &'a self,
        offset: u64,
        len: usize,
        buf: &'a mut Vec<u8>,
    ) -> std::io::Result<&'a [u8]> {
        match self {
            Source::Map(map, _) => Ok(&map[offset as usize..offset as usize + len]),
            _ => self.read_unmapped(offset, len, buf),
        }
    }

    /// `len` bytes at `offset` without touching the map: borrowed where the file is in memory,
    /// else read into `buf` ([`Source::copy_unmapped`]).
    fn read_unmapped<'a>(
        &'a self,
        offset: u64,
        len: usize,
        buf: &'a mut Vec<u8>,
    ) -> std::io::Result<&'a [u8]> {
        if let Source::Bytes(bytes) = self {
            return Ok(&bytes[offset as usize..offset as usize + len]);
        }
        buf.resize(len, 0);
        self.copy_unmapped(offset, buf)?;
        Ok(buf)
    }

    /// Fills `out` with the bytes at `offset` by a positioned read, also where the file is
    /// mapped (so no page of it is faulted in or left resident).
    fn copy_unmapped(&self, offset: u64, out: &mut [u8]) -> std::io::Result<()> {
        match self {
            Source::Map(_, file) | Source::Read(file) => {
                use std::os::unix::fs::FileExt;
                file.read_exact_at(out, offset)
            }
            Source::Bytes(bytes) => {
                out.copy_from_slice(&bytes[offset as usize..offset as usize + out.len()]);
                Ok(())
            }
        }
    }

    /// Drops our resident pages of a finished range (a no-op for reads).
    fn release(&self, offset: u64, len: usize) {
        if let Source::Map(map, _) = self {
            #[cfg(unix)]
            // SAFETY: the map is a read-only shared file mapping. DONTNEED on it only drops this
            // process's page-table entries: the data stays in the page cache and the mapping
            // stays valid, so any later access (even through a slice alive in another thread)
            // faults the same bytes back in. Nothing is discarded that was not on disk.
            unsafe {
                let _ = map.unchecked_advise_range(
                    memmap2::UncheckedAdvice::DontNeed,
                    offset as usize,
                    len,
                );
            }
        }
    }

    fn prefetch(&self, offset: u64, len: usize) {
        if let Source::Map(map, _) = self {
            let _ = map.advise_range(memmap2::Advice::WillNeed, offset as usize, len);
        }
    }
}

/// Where the traces are and how they are encoded.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TraceLayout {
    pub endian: Endian,
    #[serde(serialize_with = "serialize_format")]
    pub format: SampleFormat,
    /// Samples per trace.
    pub samples: usize,
    /// File offset of the first trace header.
    pub first_trace: u64,
    /// Bytes of headers per trace: 240 × (1 + additional rev 2 headers).
    pub header_bytes: usize,
    /// Bytes per trace, headers and samples.
    pub trace_bytes: usize,
    /// Number of traces.
    pub traces: u64,
}

fn serialize_format<S: serde::Serializer>(f: &SampleFormat, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_u16(f.code())
}

impl TraceLayout {
    pub fn trace_offset(&self, trace: u64) -> u64 {
        self.first_trace + trace * self.trace_bytes as u64
    }
}

/// An open SEG-Y file.
pub struct SegyFile {
    path: PathBuf,
    source: Source,
    len: u64,
    /// The textual header followed by the extended ones.
    pub text: Vec<TextHeader>,
    pub binary: BinaryHeader,
    pub layout: TraceLayout,
}

impl SegyFile {
    pub fn open(path: impl AsRef<Path>, options: &ReadOptions) -> Result<SegyFile> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| SegyError::io(&path, "cannot open", e))?;
        let len = file
            .metadata()
            .map_err(|e| SegyError::io(&path, "cannot stat", e))?
            .len();
        let source = if options.mmap {
            // SAFETY: see the module documentation: read-only map, the file is not expected to
            // change while it is read.
            match unsafe { Mmap::map(&file) } {
                Ok(map) => {
                    crate::util::mapped::watch(&path);
                    Source::Map(map, file)
                }
                Err(_) => Source::Read(file),
            }
        } else {
            Source::Read(file)
        };
        Self::from_source(path, source, len, options)
    }

    /// Reads a SEG-Y file held in memory (`name` is used in messages).
    pub fn from_bytes(
        name: impl Into<PathBuf>,
        bytes: Vec<u8>,
        options: &ReadOptions,
    ) -> Result<SegyFile> {
        let len = bytes.len() as u64;
        Self::from_source(name.into(), Source::Bytes(bytes), len, options)
    }

    fn from_source(
        path: PathBuf,
        source: Source,
        len: u64,
        options: &ReadOptions,
    ) -> Result<SegyFile> {
        if len < FILE_HEADERS_SIZE {
            let problem = format!("the file is {len} bytes, shorter than the 3600 bytes of textual and binary header: not a SEG-Y file");
            let mut buf = Vec::new();
            let head = source
                .read_at(0, (len as usize).min(TRACE_HEADER_SIZE), &mut buf)
                .map_err(|e| SegyError::io(&path, "cannot read", e))?;
            let problem = with_seismic_unix_hint(head, len, problem);
            return Err(SegyError::malformed(&path, len, "file headers", problem));
        }
        let mut buf = Vec::new();
        let head = source
            .read_at(0, FILE_HEADERS_SIZE as usize, &mut buf)
            .map_err(|e| SegyError::io(&path, "cannot read", e))?
            .to_vec();
        let mut raw = [0u8; BINARY_HEADER_SIZE];
        raw.copy_from_slice(&head[TEXT_HEADER_SIZE..]);
        let endian = match options.endian.or_else(|| binary::detect_endian(&raw)) {
            Some(e) => e,
            None => {
                let be = BinaryHeader::new(raw, Endian::Big).format_code();
                let le = BinaryHeader::new(raw, Endian::Little).format_code();
                let problem = format!("{be} read big-endian, {le} little-endian: neither is a known SEG-Y format (1-12, 15, 16); not a SEG-Y file?");
                return Err(SegyError::malformed(
                    &path,
                    (binary::byte::FORMAT - 1) as u64,
                    "sample format code",
                    with_seismic_unix_hint(&head, len, problem),
                ));
            }
        };
        let binary = BinaryHeader::new(raw, endian);
        if let Some(f) = options
            .format
            .or_else(|| binary.format())
            .filter(|f| !f.readable())
        {
            return Err(SegyError::malformed(
                &path,
                (binary::byte::FORMAT - 1) as u64,
                "sample format code",
                format!("{f} is obsolete since SEG-Y rev 1 and not supported; converters that write this code often store floats under it: if so, read with --sample-format 5 (IEEE) or --sample-format 1 (IBM)"),
            ));
        }
        let format = match options.format.or_else(|| binary.format()) {
            Some(f) => f,
            None => {
                return Err(SegyError::malformed(
                    &path,
                    (binary::byte::FORMAT - 1) as u64,
                    "sample format code",
                    format!(
                        "{} is not a known SEG-Y format (1-12, 15, 16)",
                        binary.format_code()
                    ),
                ))
            }
        };
        let mut me = SegyFile {
            path,
            source,
            len,
            text: vec![TextHeader::decode(&head[..TEXT_HEADER_SIZE])],
            binary,
            layout: TraceLayout {
                endian,
                format,
                samples: 0,
                first_trace: FILE_HEADERS_SIZE,
                header_bytes: TRACE_HEADER_SIZE,
                trace_bytes: TRACE_HEADER_SIZE,
                traces: 0,
            },
        };
        me.read_extended_text()?;
        me.resolve_trace_layout()?;
        Ok(me)
    }

    fn read_extended_text(&mut self) -> Result<()> {
        let count = self.binary.extended_text_headers();
        let field_offset = (binary::byte::EXT_TEXT_HEADERS - 1) as u64;
        let records_in_file = (self.len - FILE_HEADERS_SIZE) / TEXT_HEADER_SIZE as u64;
        let mut buf = Vec::new();
        let record_at = |i: u64, buf: &mut Vec<u8>| -> Result<TextHeader> {
            let offset = FILE_HEADERS_SIZE + i * TEXT_HEADER_SIZE as u64;
            let bytes = self
                .source
                .read_at(offset, TEXT_HEADER_SIZE, buf)
                .map_err(|e| SegyError::io(&self.path, "cannot read", e))?;
            Ok(TextHeader::decode(bytes))
        };
        let mut records = Vec::new();
        match count {
            0 => {}
            n if n > 0 => {
                if n as u64 > records_in_file {
                    return Err(SegyError::malformed(
                        &self.path,
                        field_offset,
                        "number of extended textual headers",
                        format!("{n} headers of 3200 bytes do not fit in the {} bytes after the binary header", self.len - FILE_HEADERS_SIZE),
                    ));
                }
                for i in 0..n as u64 {
                    records.push(record_at(i, &mut buf)?);
                }
            }
            -1 => {
                for i in 0..records_in_file {
                    let record = record_at(i, &mut buf)?;
                    let end = record.is_end_text();
                    records.push(record);
                    if end {
                        break;
                    }
                }
                if !records.last().is_some_and(TextHeader::is_end_text) {
                    return Err(SegyError::malformed(
                        &self.path,
                        field_offset,
                        "number of extended textual headers",
                        "-1 (variable) but no ((SEG: EndText)) stanza follows the binary header",
                    ));
                }
            }
            n => {
                return Err(SegyError::malformed(
                    &self.path,
                    field_offset,
                    "number of extended textual headers",
                    format!("{n} is negative (only -1, variable, is allowed)"),
                ))
            }
        }
        self.layout.first_trace =
            FILE_HEADERS_SIZE + records.len() as u64 * TEXT_HEADER_SIZE as u64;
        self.text.extend(records);
        Ok(())
    }

    fn resolve_trace_layout(&mut self) -> Result<()> {
        let first = self.layout.first_trace;
        let header_bytes =
            TRACE_HEADER_SIZE * (1 + self.binary.additional_trace_headers() as usize);
        let trailer = match self.binary.trailer_stanzas() {
            n if n > 0 => n as u64 * TEXT_HEADER_SIZE as u64,
            _ => 0,
        };
        let data = self.len.saturating_sub(first).saturating_sub(trailer);
        let samples_offset = (binary::byte::SAMPLES - 1) as u64;
        if data < header_bytes as u64 {
            return Err(SegyError::malformed(
                &self.path,
                first,
                "first trace header",
                format!("the file ends {data} bytes after the headers: no trace (a trace needs at least {header_bytes} bytes)"),
            ));
        }
        // Candidates for the sample count, in order of authority: segyio's rule on the binary
        // header, the 16-bit binary field alone, the first trace header's count.
        let mut buf = Vec::new();
        let first_header = self
            .source
            .read_at(first, TRACE_HEADER_SIZE, &mut buf)
            .map_err(|e| SegyError::io(&self.path, "cannot read", e))?;
        let from_trace = TraceHeader::new(first_header, self.layout.endian).sample_count() as i64;
        let declared = self.binary.samples();
        let mut candidates = vec![declared, self.binary.samples_short(), from_trace];
        candidates.dedup();
        let size = self.layout.format.size() as u64;
        let fits = |ns: i64| {
            ns > 0 && {
                let trace = header_bytes as u64 + ns as u64 * size;
                data % trace == 0
            }
        };
        let Some(samples) = candidates.iter().copied().find(|&ns| fits(ns)) else {
            let ns = if declared > 0 { declared } else { from_trace };
            if ns <= 0 {
                return Err(SegyError::malformed(
                    &self.path,
                    samples_offset,
                    "samples per trace",
                    "0 in the binary header and in the first trace header (bytes 115-116)",
                ));
            }
            let trace = header_bytes as u64 + ns as u64 * size;
            if trace > data {
                return Err(SegyError::malformed(
                    &self.path,
                    samples_offset,
                    "samples per trace",
                    format!("{ns} samples of {size} bytes make a {trace}-byte trace, but only {data} bytes follow the headers"),
                ));
            }
            let whole = data / trace;
            return Err(SegyError::malformed(
                &self.path,
                first + whole * trace,
                "trace data",
                format!(
                    "{data} bytes of traces are not a whole number of {trace}-byte traces ({header_bytes}-byte header + {ns} samples × {size} bytes): {whole} whole traces, then {} bytes; the file is truncated or its traces vary in length",
                    data - whole * trace
                ),
            ));
        };
        let trace_bytes = header_bytes + samples as usize * size as usize;
        self.layout.samples = samples as usize;
        self.layout.header_bytes = header_bytes;
        self.layout.trace_bytes = trace_bytes;
        self.layout.traces = data / trace_bytes as u64;
        Ok(())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.layout.traces == 0
    }

    pub fn is_mapped(&self) -> bool {
        matches!(self.source, Source::Map(..))
    }

    pub fn traces(&self) -> u64 {
        self.layout.traces
    }

    pub fn samples(&self) -> usize {
        self.layout.samples
    }

    fn io_error(&self, e: std::io::Error) -> SegyError {
        SegyError::io(&self.path, "cannot read", e)
    }

    /// The raw bytes of one whole trace (headers and samples).
    pub fn trace_bytes(&self, trace: u64) -> Result<Cow<'_, [u8]>> {
        self.check_trace(trace)?;
        let offset = self.layout.trace_offset(trace);
        let len = self.layout.trace_bytes;
        Ok(match &self.source {
            Source::Map(map, _) => Cow::Borrowed(&map[offset as usize..offset as usize + len]),
            Source::Bytes(bytes) => Cow::Borrowed(&bytes[offset as usize..offset as usize + len]),
            Source::Read(_) => {
                let mut buf = Vec::new();
                self.source
                    .read_at(offset, len, &mut buf)
                    .map_err(|e| self.io_error(e))?;
                Cow::Owned(buf)
            }
        })
    }

    /// The raw bytes of the consecutive traces `traces` (headers and samples, whole), copied into
    /// `buf` by a positioned read where the file is on disk (nothing is mapped, so nothing stays
    /// resident or needs handing back), borrowed where it is in memory.
    ///
    /// Ingest reads a column's traces this way, a run of consecutive traces at a time: faulting
    /// mapped pages in and handing them back costs more than the copy, into a buffer that stays
    /// in cache for the decode.
    pub fn read_traces<'a>(&'a self, traces: Range<u64>, buf: &'a mut Vec<u8>) -> Result<&'a [u8]> {
        if traces.end > self.layout.traces {
            self.check_trace(traces.end - 1)?;
        }
        let offset = self.layout.trace_offset(traces.start);
        let len = traces.end.saturating_sub(traces.start) as usize * self.layout.trace_bytes;
        self.source
            .read_unmapped(offset, len, buf)
            .map_err(|e| self.io_error(e))
    }

    fn check_trace(&self, trace: u64) -> Result<()> {
        if trace >= self.layout.traces {
            return Err(SegyError::Option {
                path: self.path.clone(),
                problem: format!(
                    "trace {trace} does not exist: the file has {} traces",
                    self.layout.traces
                ),
            });
        }
        Ok(())
    }

    /// A copy of trace `trace`'s standard 240-byte header, read without touching the map (for
    /// scattered reads, which mapped would leave pages resident all over the file).
    pub fn header_copy(&self, trace: u64) -> Result<[u8; TRACE_HEADER_SIZE]> {
        self.check_trace(trace)?;
        let offset = self.layout.trace_offset(trace);
        let mut out = [0u8; TRACE_HEADER_SIZE];
        self.source
            .copy_unmapped(offset, &mut out)
            .map_err(|e| self.io_error(e))?;
        Ok(out)
    }

    /// Decodes one trace's samples into `out` (`samples()` long).
    pub fn read_trace(&self, trace: u64, out: &mut [f32]) -> Result<()> {
        let bytes = self.trace_bytes(trace)?;
        self.layout
            .format
            .decode(self.layout.endian, &bytes[self.layout.header_bytes..], out);
        Ok(())
    }

    /// Visits every trace in `traces` in parallel, one window of about `WINDOW_BYTES` at a time,
    /// with its header and decoded samples. Each worker thread folds into its own accumulator
    /// (made by `init`, kept across windows); the accumulators are returned for merging.
    /// `progress` is called with the bytes of each finished window.
    pub fn scan<A, I, F>(
        &self,
        traces: Range<u64>,
        init: I,
        fold: F,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Vec<A>>
    where
        A: Send,
        I: Fn() -> A + Sync,
        F: Fn(&mut A, u64, TraceHeader<'_>, &[f32]) + Sync,
    {
        let layout = &self.layout;
        let tb = layout.trace_bytes as u64;
        let per_window = (WINDOW_BYTES / tb).max(1);
        let per_task = (TASK_BYTES / tb).max(1);
        let accumulators = crate::util::per_thread::PerThread::new();
        let failure: Mutex<Option<std::io::Error>> = Mutex::new(None);
        let mut start = traces.start;
        while start < traces.end {
            let end = (start + per_window).min(traces.end);
            if end < traces.end {
                let next_end = (end + per_window).min(traces.end);
                self.source
                    .prefetch(layout.trace_offset(end), ((next_end - end) * tb) as usize);
            }
            let tasks: Vec<Range<u64>> = (start..end)
                .step_by(per_task as usize)
                .map(|s| s..(s + per_task).min(end))
                .collect();
            tasks.into_par_iter().for_each(|task| {
                let mut buf = Vec::new();
                let mut samples = vec![0f32; layout.samples];
                let bytes = match self.source.read_at(
                    layout.trace_offset(task.start),
                    ((task.end - task.start) * tb) as usize,
                    &mut buf,
                ) {
                    Ok(b) => b,
                    Err(e) => {
                        failure
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .get_or_insert(e);
                        return;
                    }
                };
                accumulators.with(&init, |acc| {
                    for (k, trace) in bytes.chunks_exact(tb as usize).enumerate() {
                        layout.format.decode(
                            layout.endian,
                            &trace[layout.header_bytes..],
                            &mut samples,
                        );
                        fold(
                            acc,
                            task.start + k as u64,
                            TraceHeader::new(trace, layout.endian),
                            &samples,
                        );
                    }
                });
            });
            if let Some(e) = failure.lock().unwrap_or_else(|p| p.into_inner()).take() {
                return Err(self.io_error(e));
            }
            self.source
                .release(layout.trace_offset(start), ((end - start) * tb) as usize);
            progress((end - start) * tb);
            start = end;
        }
        Ok(accumulators.into_values())
    }

    /// Reads `f(trace, header)` for every trace header in `traces`, in parallel and in order,
    /// without decoding samples.
    ///
    /// Where the file is mapped, each task maps a window of its own of about
    /// `HEADER_WINDOW_BYTES`, reads its headers from there and unmaps it: the pages it faulted
    /// in go with it, so what stays resident is a window per thread. Otherwise (or where a
    /// window cannot be mapped) each header is a positioned read of its 240 bytes
    /// ([`SegyFile::header_copy`]). A window's faults cost less than a system call per header,
    /// and windows of this size keep the threads' mapping calls from contending. A window is not
    /// populated up front (`MAP_POPULATE`), which would fault in every page rather than just the
    /// headers', nor are headers read through the file's one long-lived map, whose pages would
    /// then be handed back with `MADV_DONTNEED` on a map all workers share, stalling them.
    pub fn map_headers<T, F>(&self, traces: Range<u64>, f: F) -> Result<Vec<T>>
    where
        T: Send,
        F: Fn(u64, TraceHeader<'_>) -> T + Sync,
    {
        if traces.is_empty() {
            return Ok(Vec::new());
        }
        self.check_trace(traces.end - 1)?;
        let per = (HEADER_WINDOW_BYTES / self.layout.trace_bytes as u64).max(1);
        let tasks: Vec<Range<u64>> = traces
            .clone()
            .step_by(per as usize)
            .map(|t| t..(t + per).min(traces.end))
            .collect();
        let parts = tasks
            .into_par_iter()
            .map(|task| self.window_headers(task, &f))
            .collect::<Result<Vec<Vec<T>>>>()?;
        Ok(parts.into_iter().flatten().collect())
    }

    /// `f` over the headers of `traces` (all in the file), read through a window mapped for
    /// them alone where the file is mapped, else by positioned reads.
    fn window_headers<T, F>(&self, traces: Range<u64>, f: &F) -> Result<Vec<T>>
    where
        F: Fn(u64, TraceHeader<'_>) -> T,
    {
        let endian = self.layout.endian;
        let first = self.layout.trace_offset(traces.start);
        let end = self.layout.trace_offset(traces.end - 1) + TRACE_HEADER_SIZE as u64;
        let window = match &self.source {
            // SAFETY: as for the file's own map (module documentation): read-only, and the
            // file is not expected to change while it is read. The window is dropped (unmapped)
            // before this returns.
            Source::Map(_, file) => unsafe {
                memmap2::MmapOptions::new()
                    .offset(first)
                    .len((end - first) as usize)
                    .map(file)
            }
            .ok(),
            _ => None,
        };
        let Some(window) = window else {
            return traces
                .map(|t| Ok(f(t, TraceHeader::new(&self.header_copy(t)?, endian))))
                .collect();
        };
        Ok(traces
            .map(|t| {
                let at = (self.layout.trace_offset(t) - first) as usize;
                f(
                    t,
                    TraceHeader::new(&window[at..at + TRACE_HEADER_SIZE], endian),
                )
            })
            .collect())
    }
}

/// Adds to `problem` what the file looks like when it is a Seismic Unix file (SEG-Y traces with
/// no 3600-byte file headers): its first trace header's sample count, in either byte order,
/// divides the file into whole traces.
fn with_seismic_unix_hint(head: &[u8], len: u64, problem: String) -> String {
    if head.len() < TRACE_HEADER_SIZE {
        return problem;
    }
    for endian in [Endian::Little, Endian::Big] {
        let ns = TraceHeader::new(head, endian).sample_count() as u64;
        let trace = TRACE_HEADER_SIZE as u64 + 4 * ns;
        if ns > 0 && len % trace == 0 {
            return format!(
                "{problem}. It looks like a Seismic Unix (SU) file ({} traces of {ns} samples, {endian}-endian, no file headers): seisocc reads SEG-Y; convert it with SU's segyhdrs and segywrite, or with ObsPy",
                len / trace
            );
        }
    }
    problem
}

/// Bytes of traces visited per window (then released).
const WINDOW_BYTES: u64 = 32 << 20;
/// Bytes of the file a header scan maps at a time, per task.
const HEADER_WINDOW_BYTES: u64 = 16 << 20;
/// Bytes of traces per parallel task.
const TASK_BYTES: u64 = 1 << 20;
