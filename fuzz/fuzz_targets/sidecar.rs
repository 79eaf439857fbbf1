//! Fuzzes the RAW sidecar (`FILE.raw.json`: dims, sample type, byte order, geometry) as
//! `import-raw` reads it: the input is the sidecar of a real 16 × 16 × 16 f32 file, imported into
//! a fresh store (removed after each input). A sidecar whose dims do not match the file must be
//! refused before anything is allocated or written. Errors are fine; panics and allocations
//! beyond 64 × the input + 32 MiB are bugs.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use seisocc::ingest::raw::{import_raw, RawImport};

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let dir = common::scratch("sidecar");
        let raw: Vec<u8> = (0..16 * 16 * 16)
            .flat_map(|i| ((i as f32 * 0.37).sin()).to_le_bytes())
            .collect();
        std::fs::write(dir.join("v.raw"), raw).unwrap();
        dir
    });
    std::fs::write(dir.join("v.raw.json"), data).unwrap();
    let out = dir.join("out.zarr");
    let job = RawImport {
        raw: dir.join("v.raw"),
        out: out.clone(),
        dims: None,
        dtype: None,
        big_endian: false,
        subvolume: [None; 3],
        spacing: [1.0; 3],
        brick: 16,
        codec: Default::default(),
        resume: false,
    };
    common::bounded(data.len(), 64, 32 << 20, || {
        if import_raw(&job, &|_| {}).is_ok() {
            common::read_everything(&out);
        }
    });
    let _ = std::fs::remove_dir_all(&out);
});
