//! The store on disk: columns written and read back as bricks and regions, sparse bricks,
//! quantisation bounds, checksums naming the corrupt brick, the completion marker, and halo
//! reads through the store equal to halo reads of the same volume in memory.

use ndarray::{s, Array3};
use serde_json::Map;

use bricks::halo::InMemoryVolume;
use bricks::{
    brick_with_halo, Boundary, BrickCache, BrickCodec, BrickError, BrickGrid, CachedSource,
    Encoding, Store, VolumeSpec,
};

fn volume(shape: [usize; 3]) -> Array3<f32> {
    Array3::from_shape_fn(shape, |(x, y, z)| {
        if (x >= 20 && y < 16) || (16..32).contains(&z) {
            f32::NAN // an empty corner and an empty slab: bricks there are not stored
        } else {
            ((x * 7 + y * 3) as f32 * 0.1).sin() * 100.0 + z as f32 * 0.01
        }
    })
}

fn write(store: &Store, name: &str, v: &Array3<f32>, encoding: Encoding) -> bricks::Volume {
    let shape = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let spec = VolumeSpec {
        name: name.into(),
        grid: BrickGrid::new(shape, 16),
        encoding,
        codec: BrickCodec {
            shuffle: true,
            zstd_level: 1,
        },
        attributes: Map::new(),
    };
    let vol = store.create_volume(&spec).unwrap();
    let grid = vol.levels()[0];
    let [nci, ncj, _] = grid.bricks();
    for ci in 0..nci {
        for cj in 0..ncj {
            let e = grid.extent([ci, cj, 0]);
            vol.write_column(0, [ci, cj], v.slice(s![e[0].0..e[0].1, e[1].0..e[1].1, ..]))
                .unwrap();
        }
    }
    vol
}

fn same(a: &Array3<f32>, b: &Array3<f32>) -> bool {
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

#[test]
fn columns_read_back_as_bricks_and_regions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    let store = Store::create(&path, Map::new()).unwrap();
    let v = volume([37, 29, 41]);
    let vol = write(&store, "amplitude", &v, Encoding::F32);
    let grid = vol.levels()[0];
    for b in grid.all_bricks() {
        let e = grid.extent(b);
        let want = v
            .slice(s![e[0].0..e[0].1, e[1].0..e[1].1, e[2].0..e[2].1])
            .to_owned();
        let empty = want.iter().all(|x| x.is_nan());
        assert_eq!(vol.is_stored(0, b).unwrap(), !empty, "{b:?}");
        match vol.read_brick(0, b).unwrap() {
            Some(got) => assert!(same(&got, &want), "{b:?}"),
            None => assert!(empty),
        }
    }
    let region = vol.read_region(0, [3, 5, 7], [30, 20, 33]).unwrap();
    assert!(same(&region, &v.slice(s![3..33, 5..25, 7..40]).to_owned()));
    // Reopened from disk (after marking complete) it reads the same.
    store.mark_complete().unwrap();
    let again = Store::open(&path, "resume it")
        .unwrap()
        .volume("amplitude")
        .unwrap();
    assert!(same(
        &again.read_region(0, [0, 0, 0], [37, 29, 41]).unwrap(),
        &v
    ));
}

#[test]
fn a_column_rewritten_empty_leaves_no_shard_and_levels_survive_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    let store = Store::create(&path, Map::new()).unwrap();
    let v = volume([37, 29, 41]);
    let spec = VolumeSpec {
        name: "a".into(),
        grid: BrickGrid::new([37, 29, 41], 16),
        encoding: Encoding::F32,
        // Unshuffled, as stores written before the shuffle are.
        codec: BrickCodec {
            shuffle: false,
            zstd_level: 19,
        },
        attributes: Map::new(),
    };
    let vol = store.create_volume(&spec).unwrap();
    let col = v.slice(s![..16, ..16, ..]);
    vol.write_column(0, [0, 0], col).unwrap();
    let shard = path.join("a/0/c.0.0.0");
    let level19 = std::fs::metadata(&shard).unwrap().len();
    // Reopened, the volume writes with the level its metadata names (19 compresses smaller than
    // 1 would), and a column rewritten without a valid voxel removes its shard.
    let again = store.volume("a").unwrap();
    assert_eq!(again.codec(), spec.codec);
    again.write_column(0, [0, 0], col).unwrap();
    assert_eq!(std::fs::metadata(&shard).unwrap().len(), level19);
    let one = store
        .create_volume(&VolumeSpec {
            name: "b".into(),
            codec: BrickCodec {
                shuffle: false,
                zstd_level: 1,
            },
            ..spec.clone()
        })
        .unwrap();
    one.write_column(0, [0, 0], col).unwrap();
    let level1 = std::fs::metadata(path.join("b/0/c.0.0.0")).unwrap().len();
    assert!(level19 < level1, "{level19} vs {level1}");
    again
        .write_column(0, [0, 0], Array3::from_elem([16, 16, 41], f32::NAN).view())
        .unwrap();
    assert!(!shard.exists());
    assert!(!again.is_stored(0, [0, 0, 0]).unwrap());
    assert!(one.is_stored(0, [0, 0, 0]).unwrap());
}

#[test]
fn unfinished_stores_are_refused_with_the_hint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    Store::create(&path, Map::new()).unwrap();
    match Store::open(&path, "run the ingest again with --resume") {
        Err(e @ BrickError::Incomplete { .. }) => assert!(
            e.to_string().contains("incomplete") && e.to_string().contains("--resume"),
            "{e}"
        ),
        other => panic!("{:?}", other.map(|_| ())),
    }
    assert!(Store::open_any(&path).is_ok());
}

#[test]
fn quantised_volumes_stay_within_half_a_step() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::create(&dir.path().join("q.zarr"), Map::new()).unwrap();
    let v = volume([33, 18, 20]);
    for bits in [16, 8] {
        let enc = Encoding::quantised(bits, -100.0, 100.3);
        let vol = write(&store, &format!("q{bits}"), &v, enc);
        let back = vol.read_region(0, [0, 0, 0], [33, 18, 20]).unwrap();
        for (a, b) in v.iter().zip(back.iter()) {
            assert_eq!(a.is_nan(), b.is_nan());
            if !a.is_nan() {
                assert!(
                    ((a - b) as f64).abs() <= enc.max_error() * (1.0 + 1e-6),
                    "{bits} bits: {a} vs {b}, bound {}",
                    enc.max_error()
                );
                assert_eq!(enc.round_trip(*a), *b);
            }
        }
    }
}

#[test]
fn a_corrupt_brick_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.zarr");
    let store = Store::create(&path, Map::new()).unwrap();
    let vol = write(&store, "amplitude", &volume([20, 20, 40]), Encoding::F32);
    // Flip a byte in the middle of column (0, 0)'s shard file: one of its bricks fails its crc32c.
    let shard = path.join("amplitude/0/c.0.0.0");
    let mut bytes = std::fs::read(&shard).unwrap();
    let mid = bytes.len() / 3;
    bytes[mid] ^= 0xFF;
    std::fs::write(&shard, bytes).unwrap();
    let vol = {
        drop(vol);
        store.volume("amplitude").unwrap()
    };
    let errors: Vec<String> = (0..3)
        .filter_map(|k| vol.read_brick(0, [0, 0, k]).err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errors.len(), 1, "exactly one brick fails: {errors:?}");
    assert!(
        errors[0].contains("array amplitude, level 0, brick [0, 0,"),
        "{}",
        errors[0]
    );
}

#[test]
fn a_shard_index_with_a_valid_checksum_but_a_range_past_the_file_is_corruption() {
    // Found by the `shard` fuzz target: an index entry claiming ~2^56 bytes, its crc32c
    // recomputed, made the read allocate what it claimed (an abort). Now: an error naming it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.zarr");
    let store = Store::create(&path, Map::new()).unwrap();
    drop(write(
        &store,
        "amplitude",
        &volume([20, 20, 40]),
        Encoding::F32,
    ));
    let shard = path.join("amplitude/0/c.0.0.0");
    let mut bytes = std::fs::read(&shard).unwrap();
    // The index: one (offset, length) pair of little-endian u64 per brick (3 here; the middle
    // one empty: u64::MAX twice), then a crc32c.
    let at = bytes.len() - 3 * 16 - 4;
    for (i, huge) in [(0usize, 0x00ff_0000_0000_358fu64), (2, u64::MAX - 7)] {
        bytes[at + 16 * i + 8..at + 16 * i + 16].copy_from_slice(&huge.to_le_bytes());
    }
    let end = bytes.len() - 4;
    let crc = crc32c::crc32c(&bytes[at..end]).to_le_bytes();
    bytes[end..].copy_from_slice(&crc);
    std::fs::write(&shard, bytes).unwrap();
    let vol = store.volume("amplitude").unwrap();
    for k in [0, 2] {
        let e = vol.read_brick(0, [0, 0, k]).unwrap_err().to_string();
        assert!(
            e.contains(&format!("array amplitude, level 0, brick [0, 0, {k}]"))
                && e.contains("past the file"),
            "{e}"
        );
    }
    assert!(
        vol.read_brick(0, [0, 0, 1]).unwrap().is_none(),
        "the empty brick stays empty"
    );
}

#[test]
fn halo_reads_through_the_store_equal_the_in_memory_volume() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::create(&dir.path().join("h.zarr"), Map::new()).unwrap();
    let v = volume([37, 29, 41]);
    let vol = write(&store, "amplitude", &v, Encoding::F32);
    let grid = vol.levels()[0];
    let memory = InMemoryVolume { volume: v };
    let cache = BrickCache::new(8 << 20);
    let level = vol.level(0);
    let cached = CachedSource {
        source: &level,
        cache: &cache,
        array: "amplitude".into(),
        level: 0,
    };
    for boundary in [
        Boundary::Zero,
        Boundary::Clamp,
        Boundary::Mirror,
        Boundary::Invalid,
    ] {
        for r in [0, 3, 16, 32] {
            for b in grid.all_bricks() {
                let a = brick_with_halo(&cached, &grid, b, r, boundary).unwrap();
                let m = brick_with_halo(&memory, &grid, b, r, boundary).unwrap();
                assert!(same(&a.data, &m.data), "{boundary:?} {r} {b:?}");
            }
        }
    }
    let s = cache.stats();
    assert!(
        s.misses as usize <= grid.brick_count(),
        "each brick decoded at most once: {s:?}"
    );
}

/// Version `w` of brick `k`'s voxels: voxel 0 is w·100 + k; the rest equal it in even versions
/// (a tiny frame) and are noise in odd ones (a large one), so versions' offsets differ.
fn version_voxel(w: usize, k: usize, v: usize) -> f32 {
    let first = (w * 100 + k) as f32;
    if v == 0 || w % 2 == 0 {
        return first;
    }
    let h = ((w * 7919 + k) * 1_000_003 + v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    first + (h >> 40) as f32 / (1u64 << 24) as f32
}

#[test]
fn a_reader_never_sees_a_half_written_brick() {
    use std::sync::atomic::{AtomicBool, Ordering::SeqCst};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.zarr");
    let writer = Store::create(&path, Map::new()).unwrap();
    let column = |w: usize| {
        Array3::from_shape_fn([16, 16, 64], |(x, y, z)| {
            version_voxel(w, z / 16, (x * 16 + y) * 16 + z % 16)
        })
    };
    let vol = write(&writer, "v", &column(0), Encoding::F32);
    writer.flush().unwrap();
    let versions = 300;
    let (reading, done) = (AtomicBool::new(false), AtomicBool::new(false));
    std::thread::scope(|scope| {
        scope.spawn(|| {
            // Once the reader has read version 0.
            while !reading.load(SeqCst) {
                std::thread::yield_now();
            }
            for w in 1..versions {
                vol.write_column(0, [0, 0], column(w).view()).unwrap();
                writer.flush().unwrap();
            }
            done.store(true, SeqCst);
        });
        // Another process's view: its own store, its volume (and shard index cache) kept open.
        let reader = Store::open_any(&path).unwrap().volume("v").unwrap();
        let (mut reads, mut seen) = (0u64, std::collections::BTreeSet::new());
        loop {
            // A pass that starts once the writer is done reads its last version.
            let finished = done.load(SeqCst);
            for k in 0..4 {
                let b = reader.read_brick(0, [0, 0, k]).unwrap().expect("stored");
                let flat: Vec<f32> = b.iter().copied().collect();
                let w = ((flat[0] - k as f32) / 100.0).round() as usize;
                assert!(w < versions, "voxel 0 is {}", flat[0]);
                // Voxels in C order of the 16³ brick: (x·16 + y)·16 + z.
                for (v, &got) in flat.iter().enumerate() {
                    assert_eq!(
                        got.to_bits(),
                        version_voxel(w, k, v).to_bits(),
                        "brick {k}, version {w}, voxel {v}"
                    );
                }
                seen.insert(w);
                reads += 1;
            }
            reading.store(true, SeqCst);
            if finished && reads >= 50 {
                break;
            }
        }
        // Version 0, the last one, and whatever the reads met on the way.
        assert!(
            seen.contains(&0) && seen.contains(&(versions - 1)),
            "{seen:?}"
        );
    });
}
