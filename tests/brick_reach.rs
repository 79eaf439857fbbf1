//! `VOLUME/brick_reach/k`, the range of every voxel a trilinear sample inside a brick reads,
//! against a brute force over the stored voxels: equal at the level a volume is computed from
//! voxels (ingest's level 0, occlusion's, an attribute's), a superset at coarser levels; and
//! every brick with its apron from the stored faces (`VOLUME/brick_faces/k`) equal, bit for bit,
//! to those voxels at every level; for a survey whose edges cut bricks, whose dead traces leave
//! invalid voxels, and quantised.

mod common;

use std::path::Path;

use common::{os, seisocc_ok};

/// The range over `[b·n, b·n + n]` (clipped to the level) of every brick, NaN where no voxel
/// there is valid: from the whole level read at once.
fn brute(store: &bricks::Store, name: &str, level: usize) -> Vec<[f32; 2]> {
    let v = store.volume(name).unwrap();
    let grid = v.levels()[level];
    let all = v.read_region(level, [0; 3], grid.shape).unwrap();
    let n = grid.brick;
    let [a, b, c] = grid.bricks();
    let mut out = Vec::new();
    for i in 0..a {
        for j in 0..b {
            for k in 0..c {
                let lo = [i * n, j * n, k * n];
                let hi = [
                    (lo[0] + n + 1).min(grid.shape[0]),
                    (lo[1] + n + 1).min(grid.shape[1]),
                    (lo[2] + n + 1).min(grid.shape[2]),
                ];
                let mut r = [f32::INFINITY, f32::NEG_INFINITY];
                for x in lo[0]..hi[0] {
                    for y in lo[1]..hi[1] {
                        for z in lo[2]..hi[2] {
                            let v = all[[x, y, z]];
                            if !v.is_nan() {
                                r = [r[0].min(v), r[1].max(v)];
                            }
                        }
                    }
                }
                out.push(if r[0] <= r[1] { r } else { [f32::NAN; 2] });
            }
        }
    }
    out
}

fn stored(store: &bricks::Store, name: &str, level: usize) -> Vec<[f32; 2]> {
    let (shape, values, _) = store
        .read_plain::<f32>(&format!("/{name}/brick_reach/{level}"))
        .unwrap();
    let grid = store.volume(name).unwrap().levels()[level];
    let b = grid.bricks();
    assert_eq!(shape, vec![b[0], b[1], b[2], 2]);
    values.chunks(2).map(|r| [r[0], r[1]]).collect()
}

/// Every brick of every level with its apron from the stored faces, against the level's
/// voxels over the brick and one voxel more (bit for bit: NaN where invalid).
fn check_aprons(store: &bricks::Store, name: &str) {
    let v = store.volume(name).unwrap();
    for (k, grid) in v.levels().iter().enumerate() {
        assert!(v.has_faces(k), "{name} level {k} has no faces");
        let all = v.read_region(k, [0; 3], grid.shape).unwrap();
        let n = grid.brick;
        let [a, b, c] = grid.bricks();
        for idx in (0..a * b * c).map(|m| [m / (b * c), m / c % b, m % c]) {
            let Some(own) = v.read_brick(k, idx).unwrap() else {
                continue;
            };
            let apron = bricks::faces::with_apron(grid, idx, &own, |nb| {
                Ok(v.read_faces(k, nb)?.map(std::sync::Arc::new))
            })
            .unwrap();
            let lo = idx.map(|i| i * n);
            let hi = [0, 1, 2].map(|d| (lo[d] + n + 1).min(grid.shape[d]));
            assert_eq!(apron.shape(), [0, 1, 2].map(|d| hi[d] - lo[d]));
            for ((x, y, z), &got) in apron.indexed_iter() {
                let want = all[[lo[0] + x, lo[1] + y, lo[2] + z]];
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "{name} level {k} brick {idx:?} at {:?}: {got} for {want}",
                    [lo[0] + x, lo[1] + y, lo[2] + z]
                );
            }
        }
    }
}

fn check(store_path: &Path, name: &str, exact_level: usize) {
    let store = bricks::Store::open_any(store_path).unwrap();
    check_aprons(&store, name);
    let levels = store.volume(name).unwrap().levels().len();
    for k in exact_level..levels {
        let (want, got) = (brute(&store, name, k), stored(&store, name, k));
        assert_eq!(want.len(), got.len());
        for (i, (w, g)) in want.iter().zip(&got).enumerate() {
            if w[0].is_nan() {
                // Nothing valid for the samples: the stored range may only be empty too at the
                // exact level; coarser ones may be wider.
                assert!(
                    k > exact_level || g[0].is_nan(),
                    "{name} {k} brick {i}: {g:?}"
                );
                continue;
            }
            if k == exact_level {
                assert_eq!(w, g, "{name} level {k} brick {i}");
            } else {
                assert!(
                    g[0] <= w[0] && g[1] >= w[1],
                    "{name} level {k} brick {i}: {g:?} ⊉ {w:?}"
                );
            }
        }
    }
}

#[test]
fn reach_ranges_are_exact_where_computed_and_conservative_above() {
    let dir = tempfile::tempdir().unwrap();
    // 45 × 38 × 70 in bricks of 16: partial bricks on every axis.
    let zarr = common::synth_store(
        "channel",
        "45,38,70",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "16",
    );
    check(&zarr, "amplitude", 0);
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    check(&zarr, "occlusion", 0);
    // A volume computed at level 1.
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("2"),
        os("--level"),
        os("1"),
        os("--name"),
        os("occ1"),
    ]);
    check(&zarr, "occ1", 1);
    seisocc_ok(&[os("attribute"), zarr.as_os_str(), os("envelope")]);
    check(&zarr, "envelope", 0);
}

#[test]
fn dead_traces_leave_their_bricks_out_of_the_reach() {
    let dir = tempfile::tempdir().unwrap();
    // A RAW volume with a block of NaN traces (dead traces) cutting across bricks.
    let raw = dir.path().join("v.raw");
    let (nx, ny, nz) = (40usize, 36usize, 50usize);
    let mut values = vec![0f32; nx * ny * nz];
    for (n, v) in values.iter_mut().enumerate() {
        let (x, y, z) = (n / (ny * nz), n / nz % ny, n % nz);
        *v = if (10..20).contains(&x) && y >= 18 {
            f32::NAN
        } else {
            ((x * 7 + y * 3) as f32 * 0.1).sin() * (z as f32 * 0.2).cos() + (x as f32) * 0.01
        };
    }
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&raw, bytes).unwrap();
    let zarr = dir.path().join("v.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os("40,36,50"),
        os("--dtype"),
        os("f32"),
        os("--brick"),
        os("16"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    check(&zarr, "amplitude", 0);
}

#[test]
fn a_quantised_volume_s_aprons_hold_its_stored_values() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("c.sgy");
    seisocc_ok(&[
        os("synth"),
        os("channel"),
        os("--dims"),
        os("33,40,50"),
        os("-o"),
        sgy.as_os_str(),
    ]);
    let zarr = dir.path().join("q.zarr");
    seisocc_ok(&[
        os("ingest"),
        sgy.as_os_str(),
        os("-o"),
        zarr.as_os_str(),
        os("--brick"),
        os("16"),
        os("--quantize"),
        os("i16"),
    ]);
    check(&zarr, "amplitude", 0);
}
