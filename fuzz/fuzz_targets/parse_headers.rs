//! Fuzzes the SEG-Y header parser and the geometry inference on arbitrary bytes.
//!
//! Errors are expected; panics, aborts, out-of-memory and timeouts are bugs. The first input
//! byte also picks the byte-order override (the byte stays part of the file, so seed files are
//! read unchanged):
//!   low two bits 0 or 1: detect the byte order; 2: force big-endian; 3: force little-endian.
//!
//! Memory: besides libFuzzer's `-malloc_limit_mb` (one allocation) and `-rss_limit_mb`, a
//! counting allocator checks that the peak of live heap bytes while one input is processed stays
//! within `ALLOC_PER_INPUT_BYTE` × the input's length + `ALLOC_SLACK`: nothing may allocate more
//! than the file size implies.
//!
//! `SEISOCC_FUZZ_ALLOC_STATS=1` prints that peak for every input.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use seisocc::segy::{infer_geometry, Endian, GeometryOptions, ReadOptions, SegyError, SegyFile};

/// Heap bytes allowed per input byte, on top of [`ALLOC_SLACK`].
const ALLOC_PER_INPUT_BYTE: usize = 16;
/// Fixed allowance: the geometry index may always hold 65536 cells (512 KiB), plus small buffers.
const ALLOC_SLACK: usize = 1 << 20;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    common::bounded(data.len(), ALLOC_PER_INPUT_BYTE, ALLOC_SLACK, || run(data));
});

fn run(data: &[u8]) {
    let endian = match data.first().map(|b| b & 3) {
        Some(2) => Some(Endian::Big),
        Some(3) => Some(Endian::Little),
        _ => None,
    };
    let options = ReadOptions {
        endian,
        format: None,
        mmap: false,
    };
    let Ok(file) = SegyFile::from_bytes("fuzz.sgy", data.to_vec(), &options) else {
        return;
    };
    // Whatever the layout says must lie inside the input.
    let traces = file.traces();
    let samples = file.samples();
    assert!(traces >= 1, "an open file has at least one trace");
    assert!(
        file.layout.trace_offset(traces) <= data.len() as u64,
        "the traces run past the end of the input"
    );
    assert!(samples <= data.len(), "more samples than bytes");

    let mut out = vec![0f32; samples];
    for t in [0, traces - 1] {
        file.read_trace(t, &mut out)
            .expect("an existing trace reads");
    }
    assert!(
        file.read_trace(traces, &mut out).is_err(),
        "trace past the end reads"
    );

    let default = GeometryOptions::default();
    match infer_geometry(&file, &default) {
        Ok(g) => touch(&g, traces),
        Err(SegyError::Geometry { problem, .. }) if problem.starts_with("pre-stack") => {
            let first_offset = file
                .trace_bytes(0)
                .map(|b| {
                    let h = seisocc::segy::header::TraceHeader::new(&b, file.layout.endian);
                    h.word(default.offset_byte)
                })
                .expect("trace 0 reads");
            let opts = GeometryOptions {
                offset: Some(first_offset),
                ..Default::default()
            };
            if let Ok(g) = infer_geometry(&file, &opts) {
                touch(&g, traces);
            }
        }
        Err(_) => {}
    }

    let opts = GeometryOptions {
        unstructured: true,
        ..Default::default()
    };
    let g = infer_geometry(&file, &opts).expect("unstructured geometry always exists");
    assert_eq!(g.inlines.count * g.crosslines.count, traces as usize);
    touch(&g, traces);
}

fn touch(g: &seisocc::segy::Geometry, traces: u64) {
    let (ni, nj) = (g.inlines.count, g.crosslines.count);
    assert!(ni >= 1 && nj >= 1, "an axis is empty");
    for (i, j) in [(0, 0), (0, nj - 1), (ni - 1, 0), (ni - 1, nj - 1)] {
        if let Some(t) = g.trace_at(i, j) {
            assert!(t < traces, "cell ({i}, {j}) holds trace {t} of {traces}");
        }
    }
    assert_eq!(g.trace_at(ni, 0), None);
    let _ = g.corners();
    let _ = g.inlines.value(ni - 1);
    let _ = g.crosslines.value(nj - 1);
}
