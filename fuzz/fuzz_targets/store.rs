//! Fuzzes a store's metadata as every reader meets it: one JSON file of a real store (the root's
//! `zarr.json`, a volume's group, a level's array, the statistics and histogram arrays, the trace
//! mask's) replaced by the input, then the store opened and read the way `info`, the readers and
//! the stages do (report, ranges, every brick of every level). The first byte picks the file;
//! its top bit clear, the input is given its checksum first (`bricks::seal`), so that what
//! lies behind the checksum is fuzzed too, as it would be read from a document that rotted in
//! memory before it was written.
//! Errors are fine; panics and allocations beyond 64 × the input + 64 MiB (the store's own
//! volumes, read whole) are bugs: a shape or level count in the metadata must not make a reader
//! allocate what the store does not hold.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let store = common::template();
    static FILES: std::sync::OnceLock<Vec<std::path::PathBuf>> = std::sync::OnceLock::new();
    let files = FILES.get_or_init(|| common::template_files("", "zarr.json"));
    let file = &files[(which & 0x7f) as usize % files.len()];
    let sealed = (which & 0x80 == 0)
        .then(|| bricks::seal::seal(rest).ok())
        .flatten();
    let document = sealed.as_deref().unwrap_or(rest);
    common::bounded(data.len(), 64, 64 << 20, || {
        common::with_file(file, document, || common::read_everything(store));
    });
});
