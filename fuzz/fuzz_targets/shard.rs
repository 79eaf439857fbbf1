//! Fuzzes a shard (a column of bricks: their frames, then the index of offsets and lengths with
//! its crc32c) as the verified read path meets it. The first byte picks a shard of the template
//! store, the second how the input changes it:
//! - 0: the input is the whole shard;
//! - 1: the input is (offset, xor) pairs applied to the real shard (the checksums then fail);
//! - 2: as 1 on the index, whose crc32c is then recomputed (bogus offsets and lengths get read);
//! - 3: as 1 on one brick's frame, whose crc32c is then recomputed (bogus zstd and shuffles get
//!   decoded).
//! Then every brick of the store is read. Errors are fine; panics and allocations beyond
//! 64 × the input + 64 MiB are bugs.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

fuzz_target!(|data: &[u8]| {
    let [which, mode, rest @ ..] = data else {
        return;
    };
    let store = common::template();
    static FILES: std::sync::OnceLock<Vec<std::path::PathBuf>> = std::sync::OnceLock::new();
    let files = FILES.get_or_init(|| {
        let mut f = common::template_files("amplitude", "");
        f.extend(common::template_files("occlusion", ""));
        f.retain(|p| {
            !p.to_string_lossy().ends_with("zarr.json")
                && !p.to_string_lossy().contains("brick_stats")
                && !p.to_string_lossy().contains("histogram")
        });
        f
    });
    let file = &files[*which as usize % files.len()];
    let original = std::fs::read(file).expect("a shard");
    let shard = mutate(&original, *mode, rest);
    common::bounded(data.len(), 64, 64 << 20, || {
        common::with_file(file, &shard, || common::read_everything(store));
    });
});

/// The index: one (offset, length) pair of u64 per brick, then a crc32c.
fn index_start(shard: &[u8], bricks: usize) -> Option<usize> {
    shard.len().checked_sub(bricks * 16 + 4)
}

fn mutate(original: &[u8], mode: u8, input: &[u8]) -> Vec<u8> {
    if mode % 4 == 0 {
        return input.to_vec();
    }
    let mut s = original.to_vec();
    // The template's columns are 16³ bricks over 40 samples (3 bricks), or fewer at coarse levels.
    let bricks = (1..=3)
        .rev()
        .find(|&n| {
            index_start(&s, n).is_some_and(|at| {
                crc32c::crc32c(&s[at..s.len() - 4]).to_le_bytes() == s[s.len() - 4..]
            })
        })
        .unwrap_or(3);
    let Some(at) = index_start(&s, bricks) else {
        return input.to_vec();
    };
    let (lo, hi) = match mode % 4 {
        1 => (0, s.len()),
        2 => (at, s.len() - 4),
        _ => {
            // The first stored brick's frame.
            let entry = |i: usize| {
                let e = &s[at + 16 * i..at + 16 * i + 16];
                (
                    u64::from_le_bytes(e[..8].try_into().unwrap()),
                    u64::from_le_bytes(e[8..].try_into().unwrap()),
                )
            };
            match (0..bricks)
                .map(entry)
                .find(|&(o, n)| o != u64::MAX && n >= 4)
            {
                Some((o, n)) if (o + n) as usize <= at => (o as usize, (o + n) as usize - 4),
                _ => return input.to_vec(),
            }
        }
    };
    if hi <= lo {
        return s;
    }
    for pair in input.chunks_exact(3) {
        let off = u16::from_le_bytes([pair[0], pair[1]]) as usize % (hi - lo);
        s[lo + off] ^= pair[2];
    }
    let fix = |s: &mut Vec<u8>, from: usize, to: usize| {
        let c = crc32c::crc32c(&s[from..to]).to_le_bytes();
        s[to..to + 4].copy_from_slice(&c);
    };
    match mode % 4 {
        2 => {
            let end = s.len() - 4;
            fix(&mut s, at, end)
        }
        3 => fix(&mut s, lo, hi),
        _ => {}
    }
    s
}
