//! The GPU occlusion kernels (`shaders/occlusion_box.wgsl`, `shaders/occlusion_cached.wgsl`)
//! against their CPU twins, bit for bit, on the hard cases; on lavapipe where there is no GPU
//! (CI). Every shader validated by naga, as the device compiles it (shared code prepended).

mod common;
#[path = "common/occlusion.rs"]
mod occ;

use ndarray::{s, Array3};
use occ::*;
use seisocc::gpu::shaders::{validate_wgsl, KERNELS};
use seisocc::gpu::{AdapterChoice, GpuContext, GpuError, VramBudget};
use seisocc::occlusion::gpu::{occlusion_into_gpu, GpuOcclusion};
use seisocc::occlusion::{Accumulator, Algorithm, Params, Tile};

/// A GPU, software adapters included; `None` (skipped) without one, a panic under
/// SEISOCC_REQUIRE_ORACLES (lavapipe, from Debian's mesa-vulkan-drivers, is the oracle in CI).
fn gpu(test: &str, vram: Option<u64>) -> Option<GpuOcclusion> {
    match GpuContext::open(AdapterChoice::AnyIncludingSoftware) {
        Ok(ctx) => Some(GpuOcclusion::new(ctx, vram.map(VramBudget))),
        Err(e) => {
            if std::env::var("SEISOCC_REQUIRE_ORACLES").is_ok_and(|v| v == "1") {
                panic!("{test}: {e} (install mesa-vulkan-drivers for lavapipe; scripts/test does)");
            }
            eprintln!("SKIPPED {test}: {e}");
            None
        }
    }
}

/// O of the whole volume on the GPU.
fn gpu_occ(g: &GpuOcclusion, v: &Array3<f32>, p: &Params) -> Array3<f32> {
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let mut out = Array3::from_elem(n, -1.0f32);
    let tile = Tile {
        data: v.view(),
        origin: [0; 3],
        volume: n,
    };
    occlusion_into_gpu(g, &tile, p, [0; 3], out.view_mut()).unwrap();
    out
}

#[test]
fn every_shader_validates_with_naga() {
    let dir = common::repo_root().join("shaders");
    let mut kernels = 0;
    for path in common::files_below(&dir) {
        if path.extension().is_none_or(|e| e != "wgsl") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if path.parent().is_some_and(|p| p.ends_with("shared")) {
            // Shared code is functions only: valid on its own.
            validate_wgsl(&path.display().to_string(), &text).unwrap_or_else(|e| panic!("{e}"));
            continue;
        }
        // A kernel: as the device compiles it, and nothing in shaders/ left out.
        let stem = path.file_stem().unwrap().to_str().unwrap();
        let shader = KERNELS
            .iter()
            .find(|s| s.name == stem)
            .unwrap_or_else(|| panic!("{} is not among gpu::shaders::KERNELS", path.display()));
        assert_eq!(shader.text, text, "{stem}: registered from another file");
        shader.validate().unwrap_or_else(|e| panic!("{e}"));
        kernels += 1;
    }
    assert_eq!(
        kernels,
        KERNELS.len(),
        "gpu::shaders::KERNELS names a file not in shaders/"
    );
    assert!(kernels >= 2, "no kernels under {}", dir.display());
}

#[test]
fn gpu_box_occlusion_is_the_cpu_bit_for_bit() {
    let test = "gpu_box_occlusion_is_the_cpu_bit_for_bit";
    let Some(g) = gpu(test, None) else { return };
    let mut holes = random_volume([40, 30, 50], 61);
    drop_traces(&mut holes, &[(0, 0), (7, 9), (7, 10), (39, 29), (20, 15)]);
    holes.slice_mut(s![10..14, 5..9, 20..30]).fill(f32::NAN);
    holes[[3, 3, 3]] = f32::INFINITY;
    let cases: Vec<(&str, Array3<f32>)> = vec![
        ("random with holes", holes),
        ("clean", random_volume([33, 17, 64], 62)),
        ("constant", Array3::from_elem([20, 20, 20], 0.25)),
        ("1x1xN", random_volume([1, 1, 90], 63)),
        ("Nx1x1", random_volume([70, 1, 1], 64)),
    ];
    let mut failures = Vec::new();
    for (name, v) in &cases {
        for r in [[0, 0, 0], [1, 1, 1], [3, 2, 4], [6, 6, 6]] {
            for b in BOUNDARIES {
                let p = with(&params(boxm(r), -1.0, 1.0), b, Algorithm::Auto);
                if let Some(d) = first_difference(&gpu_occ(&g, v, &p), &occ(v, &p)) {
                    failures.push(format!("{name} r={r:?} {b:?}: {d}"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "GPU differs from CPU on {} ({}):\n{}",
        g.adapter.name,
        g.adapter.backend,
        failures.join("\n")
    );
}

#[test]
fn gpu_cached_sweep_is_the_cpu_bit_for_bit() {
    let test = "gpu_cached_sweep_is_the_cpu_bit_for_bit";
    let Some(g) = gpu(test, None) else { return };
    let mut holes = random_volume([26, 21, 30], 67);
    drop_traces(&mut holes, &[(0, 0), (5, 9), (25, 20)]);
    holes.slice_mut(s![8..11, 4..7, 10..16]).fill(f32::NAN);
    holes[[2, 3, 4]] = f32::NEG_INFINITY;
    let cases: Vec<(&str, Array3<f32>)> = vec![
        ("random with holes", holes),
        ("constant", Array3::from_elem([12, 12, 12], -3.7)),
        ("1x1xN", random_volume([1, 1, 40], 68)),
        ("Nx1x1", random_volume([30, 1, 1], 69)),
    ];
    let cached = Algorithm::Cached(Accumulator::Integer);
    let mut failures = Vec::new();
    for (name, v) in &cases {
        // r = 13 has faces larger than workgroup memory: the kernel reading storage.
        for r in [[0, 0, 0], [1, 1, 1], [3, 2, 4], [2, 13, 3]] {
            for b in BOUNDARIES {
                let gp = with(&params(boxm(r), -4.0, 1.0), b, cached);
                let on_gpu = gpu_occ(&g, v, &gp);
                // The CPU twin (the cached sweep) and the CPU fast path: the same bits.
                for alg in [cached, Algorithm::Auto] {
                    let cp = with(&params(boxm(r), -4.0, 1.0), b, alg);
                    if let Some(d) = first_difference(&on_gpu, &occ(v, &cp)) {
                        failures.push(format!("{name} r={r:?} {b:?} vs CPU {}: {d}", alg.name()));
                    }
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "GPU cached sweep differs from the CPU on {} ({}):\n{}",
        g.adapter.name,
        g.adapter.backend,
        failures.join("\n")
    );
}

#[test]
fn tiles_larger_than_the_vram_budget_give_the_same_bits() {
    let test = "tiles_larger_than_the_vram_budget_give_the_same_bits";
    // 24 KiB of buffers: the 48×20×30 volume is cut into many dispatches.
    let Some(g) = gpu(test, Some(24 << 10)) else {
        return;
    };
    let mut v = random_volume([48, 20, 30], 65);
    drop_traces(&mut v, &[(5, 5), (30, 12)]);
    let exact = [
        (boxm([2, 3, 1]), Algorithm::Auto),
        (boxm([2, 3, 1]), Algorithm::Cached(Accumulator::Integer)),
        (ellipsoid([3, 2, 3]), Algorithm::Auto),
    ];
    for (mask, alg) in exact {
        for b in BOUNDARIES {
            let p = with(&params(mask, -1.0, 1.0), b, alg);
            if let Some(d) = first_difference(&gpu_occ(&g, &v, &p), &occ(&v, &p)) {
                panic!("{:?} {} {b:?}: {d}", mask.shape, alg.name());
            }
        }
    }
    for b in BOUNDARIES {
        let p = with(
            &params(gauss([3, 2, 3], 2.0), -1.0, 1.0),
            b,
            Algorithm::Auto,
        );
        assert_close(&gpu_occ(&g, &v, &p), &occ(&v, &p), CONV_TOLERANCE, "gauss");
    }
    let t = g.take_timings();
    assert!(t.dispatches > 8, "expected many dispatches, got {t:?}");
}

#[test]
fn tiles_in_flight_from_many_threads_share_the_budget() {
    let test = "tiles_in_flight_from_many_threads_share_the_budget";
    // 200 KiB: a few of the eight slabs' dispatches fit at once, the rest wait their turn.
    let Some(g) = gpu(test, Some(200 << 10)) else {
        return;
    };
    let v = random_volume([64, 24, 40], 70);
    let n = [64, 24, 40];
    for alg in [Algorithm::Auto, Algorithm::Cached(Accumulator::Integer)] {
        let p = with(&params(boxm([3, 2, 2]), -1.0, 1.0), BOUNDARIES[1], alg);
        let mut out = Array3::from_elem(n, -1.0f32);
        let tile = Tile {
            data: v.view(),
            origin: [0; 3],
            volume: n,
        };
        std::thread::scope(|scope| {
            for (i, slab) in out.axis_chunks_iter_mut(ndarray::Axis(0), 8).enumerate() {
                let (g, tile, p) = (&g, &tile, &p);
                scope.spawn(move || {
                    occlusion_into_gpu(g, tile, p, [8 * i, 0, 0], slab).unwrap();
                });
            }
        });
        if let Some(d) = first_difference(&out, &occ(&v, &p)) {
            panic!("{}: {d}", alg.name());
        }
    }
    let t = g.take_timings();
    assert!(t.dispatches >= 16, "{t:?}");
}

/// The hard cases of the box test, for the other masks.
fn hard_cases(seed: u64) -> Vec<(&'static str, Array3<f32>)> {
    let mut holes = random_volume([30, 26, 40], seed);
    drop_traces(&mut holes, &[(0, 0), (7, 9), (7, 10), (29, 25), (20, 15)]);
    holes.slice_mut(s![10..14, 5..9, 20..30]).fill(f32::NAN);
    holes[[3, 3, 3]] = f32::INFINITY;
    vec![
        ("random with holes", holes),
        ("clean", random_volume([21, 17, 48], seed + 1)),
        ("constant", Array3::from_elem([16, 16, 16], 0.25)),
        ("1x1xN", random_volume([1, 1, 70], seed + 2)),
        ("Nx1x1", random_volume([50, 1, 1], seed + 3)),
    ]
}

#[test]
fn gpu_spheres_and_ellipsoids_are_the_cpu_bit_for_bit() {
    let test = "gpu_spheres_and_ellipsoids_are_the_cpu_bit_for_bit";
    let Some(g) = gpu(test, None) else { return };
    let mut failures = Vec::new();
    for (name, v) in &hard_cases(71) {
        for r in [[0, 0, 0], [1, 1, 1], [3, 2, 4], [5, 5, 5], [4, 4, 0]] {
            for b in BOUNDARIES {
                let p = with(&params(ellipsoid(r), -1.0, 1.0), b, Algorithm::Auto);
                if let Some(d) = first_difference(&gpu_occ(&g, v, &p), &occ(v, &p)) {
                    failures.push(format!("{name} r={r:?} {b:?}: {d}"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "GPU ellipsoids differ from the CPU on {} ({}):\n{}",
        g.adapter.name,
        g.adapter.backend,
        failures.join("\n")
    );
}

/// Gaussians and distance-weighted boxes sum in f32 on the GPU: within this of the CPU's f64.
const CONV_TOLERANCE: f64 = 1e-5;

#[test]
fn gpu_gaussians_and_distance_weights_are_the_cpu_within_f32_rounding() {
    let test = "gpu_gaussians_and_distance_weights_are_the_cpu_within_f32_rounding";
    let Some(g) = gpu(test, None) else { return };
    let mut worst = 0f64;
    for (name, v) in &hard_cases(81) {
        for r in [[0, 0, 0], [1, 1, 1], [3, 2, 4], [6, 6, 6]] {
            let templates = [
                ("gauss", params(gauss(r, 2.0), -1.0, 1.0)),
                (
                    "distance",
                    with_distance(params(boxm(r), -1.0, 1.0), "distance:1.5"),
                ),
                (
                    "gauss+distance",
                    with_distance(params(gauss(r, 3.0), -1.0, 1.0), "distance:2"),
                ),
            ];
            for (mask, template) in &templates {
                for b in BOUNDARIES {
                    let p = with(template, b, Algorithm::Auto);
                    let what = format!("{name} {mask} r={r:?} {b:?}");
                    let w = assert_close(&gpu_occ(&g, v, &p), &occ(v, &p), CONV_TOLERANCE, &what);
                    worst = worst.max(w.diff);
                }
            }
        }
    }
    eprintln!("{test}: max |GPU − CPU| = {worst:e} on {}", g.adapter.name);
}

#[test]
fn gpu_bilateral_occlusion_is_the_cpu_bit_for_bit() {
    let test = "gpu_bilateral_occlusion_is_the_cpu_bit_for_bit";
    let Some(g) = gpu(test, None) else { return };
    let mut v = random_volume([14, 12, 18], 97);
    drop_traces(&mut v, &[(0, 0), (6, 5)]);
    v[[3, 3, 3]] = f32::NAN;
    for b in BOUNDARIES {
        for mask in [boxm([2, 1, 3]), ellipsoid([2, 2, 2]), gauss([2, 2, 2], 1.0)] {
            let mut p = with(&params(mask, -1.0, 1.0), b, Algorithm::Levels(8));
            p.mask.range_sigma = Some(0.15);
            let (on_gpu, on_cpu) = (gpu_occ(&g, &v, &p), occ(&v, &p));
            if matches!(mask.shape, seisocc::occlusion::MaskShape::Gauss { .. }) {
                assert_close(&on_gpu, &on_cpu, CONV_TOLERANCE, "bilateral gauss");
            } else if let Some(d) = first_difference(&on_gpu, &on_cpu) {
                panic!("bilateral {:?} {b:?}: {d}", mask.shape);
            }
        }
    }
}

#[test]
fn gpu_mask_sums_are_their_cpu_twins() {
    use seisocc::occlusion::occlusion_columns::{column_sums, Columns};
    use seisocc::occlusion::occlusion_conv::conv_sums;
    let test = "gpu_mask_sums_are_their_cpu_twins";
    let Some(g) = gpu(test, None) else { return };
    for (dims, r) in [
        ([9, 7, 11], [1, 2, 3]),
        ([1, 1, 40], [0, 0, 5]),
        ([20, 3, 2], [4, 1, 0]),
        ([30, 30, 16], [13, 13, 2]),
    ] {
        let n = dims.iter().product::<usize>();
        let values: Vec<u64> = (0..n)
            .map(|i| (i as u64).wrapping_mul(2_654_435_761) % (1 << 40))
            .collect();
        let c = Columns::new(dims, &ellipsoid(r));
        assert!(
            g.column_sums(&values, &c).unwrap() == column_sums(&values, &c),
            "columns {dims:?} r {r:?}: the GPU's sums differ from the twin's"
        );
        let f: Vec<f32> = values.iter().map(|&v| (v % 1000) as f32 / 999.0).collect();
        let w: [Vec<f32>; 3] = r.map(|r| {
            (-(r as i32)..=r as i32)
                .map(|d| (-(d * d) as f32 / 8.0).exp())
                .collect()
        });
        let ws = [&w[0][..], &w[1][..], &w[2][..]];
        let (on_gpu, twin) = (g.conv_sums(&f, dims, ws).unwrap(), conv_sums(&f, dims, ws));
        assert_eq!(on_gpu.len(), twin.len());
        for (a, b) in on_gpu.iter().zip(&twin) {
            // The same sums in the same order; a device may fuse a multiply and an add.
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                "conv {dims:?} r {r:?}: {a} vs {b}"
            );
        }
    }
}

#[test]
fn brute_and_float_kernels_are_refused_clearly() {
    let test = "brute_and_float_kernels_are_refused_clearly";
    let Some(g) = gpu(test, None) else { return };
    let v = random_volume([8, 8, 8], 66);
    let mut out = Array3::zeros([8, 8, 8]);
    let tile = Tile {
        data: v.view(),
        origin: [0; 3],
        volume: [8, 8, 8],
    };
    // An ellipsoid with a distance weight has only the brute force; the cached sweep's
    // inexact accumulators are for the accuracy bench, on the CPU.
    let weighted = with_distance(params(ellipsoid([2, 2, 2]), -1.0, 1.0), "distance:2");
    let weighted = with(&weighted, BOUNDARIES[0], Algorithm::Auto);
    let f32_cached = with(
        &params(boxm([2, 2, 2]), -1.0, 1.0),
        BOUNDARIES[0],
        Algorithm::Cached(Accumulator::F32),
    );
    for (p, named) in [(weighted, "brute"), (f32_cached, "F32")] {
        match occlusion_into_gpu(&g, &tile, &p, [0; 3], out.view_mut()) {
            Err(GpuError::Unsupported(why)) => assert!(why.contains(named), "{why}"),
            other => panic!("expected a refusal naming {named}, got {other:?}"),
        }
    }
}

#[test]
fn seisocc_occlusion_on_the_gpu_stores_the_cpu_bits() {
    let test = "seisocc_occlusion_on_the_gpu_stores_the_cpu_bits";
    if gpu(test, None).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("s.sgy");
    let zarr = dir.path().join("s.zarr");
    let run = |args: &[&str]| common::seisocc().args(args).output().unwrap();
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    assert!(
        run(&["synth", "channel", "--dims", "70,50,90", "-o", &path(&sgy)])
            .status
            .success()
    );
    assert!(run(&["ingest", &path(&sgy), "-o", &path(&zarr)])
        .status
        .success());
    for (name, device, algorithm) in [
        ("on_cpu", "cpu", "auto"),
        ("on_gpu", "gpu", "auto"),
        ("cached_on_gpu", "gpu", "cached"),
    ] {
        // A small --vram: every slab is split into several dispatches.
        let o = run(&[
            "occlusion",
            &path(&zarr),
            "--radius",
            "3",
            "--boundary",
            "normalized",
            "--name",
            name,
            "--device",
            device,
            "--algorithm",
            algorithm,
            "--vram",
            "2MiB",
            "--json",
        ]);
        assert!(
            o.status.success(),
            "{device}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            summary["device"].as_str().unwrap().starts_with("GPU"),
            device == "gpu",
            "{summary}"
        );
    }
    let store = bricks::Store::open_any(&zarr).unwrap();
    let read = |name: &str| {
        store
            .volume(name)
            .unwrap()
            .read_region(0, [0; 3], [70, 50, 90])
            .unwrap()
    };
    let c = read("on_cpu");
    for name in ["on_gpu", "cached_on_gpu"] {
        let g = read(name);
        assert!(
            c.iter()
                .zip(g.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{name}: the GPU's store differs from the CPU's"
        );
    }
    // A mask the GPU does not compute (an ellipsoid with a distance weight: the brute force) is
    // refused (exit code 2), not silently moved to the CPU.
    let o = run(&[
        "occlusion",
        &path(&zarr),
        "--mask",
        "sphere",
        "--radius",
        "2",
        "--mapping",
        "distance:2",
        "--name",
        "s",
        "--device",
        "gpu",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("use --device cpu"));
}

#[test]
fn every_mask_on_the_gpu_stores_the_cpu_volume_at_every_brick_size() {
    let test = "every_mask_on_the_gpu_stores_the_cpu_volume_at_every_brick_size";
    if gpu(test, None).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("s.sgy");
    let run = |args: &[&str]| common::seisocc().args(args).output().unwrap();
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let dims = [40, 36, 150];
    for brick in ["16", "64", "128"] {
        let zarr = dir.path().join(format!("b{brick}.zarr"));
        common::synth_store("spheres", "40,36,150", &sgy, &zarr, brick);
        let masks: [(&str, &[&str]); 3] = [
            ("sphere", &["--mask", "sphere", "--radius", "3"]),
            ("ellipsoid", &["--mask", "ellipsoid", "--radii", "4,2,5"]),
            (
                "gauss",
                &["--mask", "gauss", "--sigma", "1.5", "--radius", "4"],
            ),
        ];
        for (mask, spec) in masks {
            for device in ["cpu", "gpu"] {
                let (name, store) = (format!("{mask}_{device}"), path(&zarr));
                let mut args = vec!["occlusion", &store, "--name", &name];
                args.extend_from_slice(spec);
                // A tight --vram: every tile is split into several dispatches.
                args.extend_from_slice(&["--device", device, "--vram", "1MiB"]);
                args.extend_from_slice(&["--boundary", "normalized", "--json"]);
                let o = run(&args);
                assert!(
                    o.status.success(),
                    "{brick} {mask} {device}: {}",
                    String::from_utf8_lossy(&o.stderr)
                );
                let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
                let on = summary["device"].as_str().unwrap_or_default();
                assert_eq!(on.starts_with("GPU"), device == "gpu", "{summary}");
            }
            let store = bricks::Store::open_any(&zarr).unwrap();
            let read = |name: String| {
                store
                    .volume(&name)
                    .unwrap()
                    .read_region(0, [0; 3], dims)
                    .unwrap()
            };
            let (c, g) = (read(format!("{mask}_cpu")), read(format!("{mask}_gpu")));
            if mask == "gauss" {
                assert_close(&g, &c, CONV_TOLERANCE, &format!("brick {brick} gauss"));
            } else {
                assert!(
                    c.iter()
                        .zip(g.iter())
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "brick {brick} {mask}: the GPU's store differs from the CPU's"
                );
            }
        }
    }
}

#[test]
fn gpu_box_sums_are_their_cpu_twins() {
    use seisocc::occlusion::gpu::Kernel;
    use seisocc::occlusion::occlusion_box;
    let test = "gpu_box_sums_are_their_cpu_twins";
    let Some(g) = gpu(test, None) else { return };
    for (dims, r) in [
        ([9, 7, 11], [1, 2, 3]),
        ([1, 1, 40], [0, 0, 5]),
        ([20, 3, 2], [4, 1, 0]),
        ([16, 30, 30], [2, 13, 13]),
    ] {
        let values: Vec<u64> = (0..dims.iter().product::<usize>())
            .map(|i| (i as u64).wrapping_mul(2_654_435_761) % (1 << 40))
            .collect();
        let twin = occlusion_box::box_sums(&values, dims, r);
        for kernel in [Kernel::Box, Kernel::Cached] {
            let sums = g.box_sums(kernel, &values, dims, r).unwrap();
            assert!(
                sums == twin,
                "{kernel:?} {dims:?} r {r:?}: the GPU's sums differ from the twin's"
            );
        }
    }
}
