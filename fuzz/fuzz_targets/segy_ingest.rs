//! Fuzzes a whole ingest of a small SEG-Y file: open, geometry, the scan of every trace, the
//! store written (16³ bricks, into a fresh store removed after each input), then the store read
//! back by every reader. The first byte picks the byte order as in `parse_headers` (its two low
//! bits: 0 or 1 detect, 2 big, 3 little) and stays part of the file. Errors are fine; panics and
//! allocations beyond 64 × the input + 64 MiB are bugs.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use seisocc::ingest::{ingest, IngestOptions};
use seisocc::segy::{Endian, ReadOptions};

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| common::scratch("ingest"));
    let segy = dir.join("in.sgy");
    std::fs::write(&segy, data).unwrap();
    let out = dir.join("out.zarr");
    let endian = match data.first().map(|b| b & 3) {
        Some(2) => Some(Endian::Big),
        Some(3) => Some(Endian::Little),
        _ => None,
    };
    let options = IngestOptions {
        read: ReadOptions {
            endian,
            format: None,
            mmap: false,
        },
        brick: 16,
        memory: 16 << 20,
        ..Default::default()
    };
    common::bounded(data.len(), 64, 64 << 20, || {
        if ingest(&segy, &out, &options, &|_| {}).is_ok() {
            common::read_everything(&out);
        }
    });
    let _ = std::fs::remove_dir_all(&out);
});
