//! `bench/run read`: the brick read path alone, on one core, against zarrs' own decoder.
//!
//! ```text
//! cargo bench --bench read_path -- --store A.zarr [--store B.zarr …] --block FILE.md [--reps N]
//! ```
//!
//! For every level-0 brick of each store's amplitude, one thread, the page cache warm (a first
//! pass reads every shard): `Volume::read_brick` (shard index, the brick's bytes, crc32c, zstd,
//! the AVX2 unshuffle, f32 or dequantised, the extent's copy); the same bytes read and checked
//! (`read_encoded_brick`) then decoded by zarrs' codec chain (`numcodecs.shuffle` → zstd, as
//! the metadata declares); and the floor, the bytes read and
//! checked and zstd decompressed alone into one reused buffer. Rates are f32 output bytes a second (4 a voxel, the
//! bricks' whole extent). Times are best of `--reps` passes; nothing here asserts on a time.

use std::borrow::Cow;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use zarrs::array::codec::{ShuffleCodec, ZstdCodec};
use zarrs::array::{BytesRepresentation, BytesToBytesCodecTraits, CodecOptions};

use bricks::{Encoding, Store, Volume};

struct Args {
    stores: Vec<PathBuf>,
    block: PathBuf,
    reps: usize,
}

fn args() -> Args {
    let mut a = Args {
        stores: Vec::new(),
        block: PathBuf::from("read_path.md"),
        reps: 3,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        match k.as_str() {
            "--store" => a.stores.push(it.next().expect("--store PATH").into()),
            "--block" => a.block = it.next().expect("--block FILE").into(),
            "--reps" => a.reps = it.next().expect("--reps N").parse().expect("a count"),
            // cargo bench passes --bench.
            _ => {}
        }
    }
    a
}

/// Best wall time of `reps` passes of `f` over every stored level-0 brick, and the f32 bytes
/// one pass puts out.
fn timed(volume: &Volume, reps: usize, mut f: impl FnMut([usize; 3]) -> usize) -> (f64, usize) {
    let [a, b, c] = volume.levels()[0].bricks();
    let (mut best, mut bytes) = (f64::INFINITY, 0);
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        bytes = (0..a * b * c)
            .map(|n| f([n / (b * c), n / c % b, n % c]))
            .sum();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, bytes)
}

/// The first `model name` of /proc/cpuinfo, and the 1/5/15-minute load average.
fn machine() -> (String, String) {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let cpu = read("/proc/cpuinfo")
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")
                .map(|m| m.trim_start_matches([' ', '\t', ':']).to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let load = read("/proc/loadavg")
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" / ");
    (cpu, load)
}

fn main() {
    let a = args();
    let (cpu, load_start) = machine();
    let date = std::process::Command::new("date")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    let mut rows = Vec::new();
    let mut worst_ratio = f64::INFINITY;
    let mut worst_rate = f64::INFINITY;
    for path in &a.stores {
        let store = Store::open_any(path).expect("the store opens");
        let volume = store.volume("amplitude").expect("an amplitude volume");
        let grid = volume.levels()[0];
        let n3 = grid.brick.pow(3);
        let element = volume.encoding().element_size();
        let codec = volume.codec();
        // zarrs' chain for the bytes under the crc32c.
        let mut chain: Vec<Arc<dyn BytesToBytesCodecTraits>> = Vec::new();
        if codec.shuffle && element > 1 {
            chain.push(Arc::new(ShuffleCodec::new(element)));
        }
        chain.push(Arc::new(ZstdCodec::new(codec.zstd_level, false)));
        let warm = timed(&volume, 1, |b| {
            volume
                .read_encoded_brick(0, b)
                .unwrap()
                .map_or(0, |e| e.0.len())
        });
        let (ours, out) = timed(&volume, a.reps, |b| {
            volume.read_brick(0, b).unwrap().map_or(0, |v| 4 * v.len())
        });
        let (peer, _) = timed(&volume, a.reps, |b| {
            let Some((bytes, _)) = volume.read_encoded_brick(0, b).unwrap() else {
                return 0;
            };
            let mut data: Cow<[u8]> = Cow::Owned(bytes);
            for c in chain.iter().rev() {
                let size = BytesRepresentation::FixedSize((n3 * element) as u64);
                data = c
                    .decode(data, &size, &CodecOptions::default())
                    .unwrap()
                    .into_owned()
                    .into();
            }
            let values = data.len() / element;
            let f: Vec<f32> = match volume.encoding() {
                Encoding::F32 => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                Encoding::I16 { scale, offset } => data
                    .chunks_exact(2)
                    .map(|c| (i16::from_le_bytes([c[0], c[1]]) as f64 * scale + offset) as f32)
                    .collect(),
                Encoding::I8 { scale, offset } => data
                    .iter()
                    .map(|&c| (c as i8 as f64 * scale + offset) as f32)
                    .collect(),
            };
            std::hint::black_box(&f);
            4 * values
        });
        let mut raw = vec![0u8; n3 * element];
        let (floor, _) = timed(&volume, a.reps, |b| {
            let Some((bytes, _)) = volume.read_encoded_brick(0, b).unwrap() else {
                return 0;
            };
            4 * zstd::bulk::decompress_to_buffer(&bytes, &mut raw[..]).unwrap() / element
        });
        let rate = |s: f64| out as f64 / s / 1e9;
        worst_ratio = worst_ratio.min(peer / ours);
        worst_rate = worst_rate.min(rate(ours));
        rows.push(format!(
            "| {} | {:?} | {} | {}³ | {:.0} MB | {:.0} MB | {:.2} | {:.2} | {:.2} | {:.2}× |",
            path.file_name().unwrap().to_string_lossy(),
            grid.shape,
            match volume.encoding() {
                Encoding::F32 => "f32",
                Encoding::I16 { .. } => "i16",
                Encoding::I8 { .. } => "i8",
            },
            grid.brick,
            warm.1 as f64 / 1e6,
            out as f64 / 1e6,
            rate(ours),
            rate(peer),
            rate(floor),
            peer / ours
        ));
    }
    let mut md = vec![
        "## read: the brick read path on one core\n".to_string(),
        format!("- date: `{date}`"),
        format!(
            "- machine: CPU `{cpu}`, {} cores (one used)",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        format!("- load average (1/5/15 min): {load_start} at start, {} at end\n", machine().1),
        "Level-0 bricks of each store's amplitude (`bench/run read`: `seisocc synth layers` \
         256×256×512 IEEE ingested as f32 and with `--quantize i16`), one thread, page cache \
         warm; GB/s of f32 output (the bricks' whole extent, 4 bytes a voxel), best of the passes."
            .to_string(),
        String::new(),
        "| store | shape | encoding | brick | stored | f32 out | seisocc `read_brick` GB/s | zarrs' codec chain GB/s | floor: read, crc32c, zstd GB/s | seisocc / zarrs |".into(),
        "|---|---|---|---|---|---|---|---|---|---|".into(),
    ];
    md.extend(rows);
    md.push(String::new());
    md.push(format!(
        "- goal: the read path at ≥ 1.5 GB/s of f32 output per core: slowest store {worst_rate:.2} GB/s → {}",
        if worst_rate >= 1.5 { "**met**" } else { "**NOT met**" }
    ));
    md.push(format!(
        "- against zarrs' codec chain: at least {worst_ratio:.2}× as fast"
    ));
    std::fs::write(&a.block, md.join("\n") + "\n").expect("the block is written");
    println!("{}", md.join("\n"));
}
