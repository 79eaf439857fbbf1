//! Fuzzes the transfer function files `render --tf` and the server read: parsed, checked, and
//! when accepted baked into the renderer's tables (colour, opacity, the 2D classification and its
//! summed-area table), which must hold finite values. Errors are fine; panics and allocations
//! beyond 64 × the input + 8 MiB (the baked tables) are bugs.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use seisocc::render::tf::TransferFunction;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    common::bounded(data.len(), 64, 8 << 20, || {
        if let Ok(tf) = TransferFunction::parse(text, "fuzz.json") {
            let _ = tf.bake();
        }
    });
});
