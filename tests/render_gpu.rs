//! The GPU raycaster (`shaders/raycast.wgsl`) against its CPU twin, the reference renderer:
//! within a mean of 1/255 and a maximum of 8/255 per channel over every mode (1D and 2D TFs,
//! shading, MIP, iso surfaces, cutting planes and a clip box, a coarser level, per-brick levels of detail,
//! occlusion on demand), with
//! the same samples and the same bricks loaded; a VRAM budget far smaller than the picture's
//! working set gives the same bytes; a sparse TF loads as few bricks as on the CPU. On
//! lavapipe where there is no GPU (CI).

mod common;
#[path = "common/render.rs"]
mod render_common;

use std::path::Path;

use common::seisocc_ok;
use render_common::*;
use serde_json::Value;

/// Whether a GPU adapter (lavapipe included) is there; a panic under SEISOCC_REQUIRE_ORACLES
/// when not, else the test is skipped.
fn have_gpu(test: &str) -> bool {
    match seisocc::gpu::GpuContext::open(seisocc::gpu::AdapterChoice::AnyIncludingSoftware) {
        Ok(ctx) => {
            seisocc::render::GpuRenderer::new(ctx);
            true
        }
        Err(e) => {
            if std::env::var("SEISOCC_REQUIRE_ORACLES").is_ok_and(|v| v == "1") {
                panic!("{test}: {e} (install mesa-vulkan-drivers for lavapipe; scripts/test does)");
            }
            eprintln!("SKIPPED {test}: {e}");
            false
        }
    }
}

fn n(v: &Value, k: &str) -> u64 {
    v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"))
}

/// (mean, max) absolute difference per channel, in 1/255.
fn difference(a: &Path, b: &Path) -> (f64, u8) {
    let (x, y) = (png_rgb(a), png_rgb(b));
    assert_eq!((x.0, x.1), (y.0, y.1));
    let d: Vec<u8> = x.2.iter().zip(&y.2).map(|(p, q)| p.abs_diff(*q)).collect();
    (
        d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64,
        *d.iter().max().unwrap(),
    )
}

/// Renders `view` on the CPU and on the GPU; checks the images and counts agree and returns
/// (cpu stats, gpu stats).
fn both(zarr: &Path, dir: &Path, name: &str, view: &[&str]) -> (Value, Value) {
    let (a, b) = (
        dir.join(format!("{name}_cpu.png")),
        dir.join(format!("{name}_gpu.png")),
    );
    let cpu = render(zarr, &a, &[view, &["--device", "cpu"]].concat());
    let gpu = render(zarr, &b, &[view, &["--device", "gpu"]].concat());
    assert!(gpu["device"].as_str().unwrap().starts_with("GPU"), "{gpu}");
    let (mean, max) = difference(&a, &b);
    eprintln!("{name}: mean {mean:.4}/255, max {max}/255; cpu {cpu}; gpu {gpu}");
    assert!(
        mean <= 1.0 && max <= 8,
        "{name}: GPU differs from the CPU by mean {mean}/255, max {max}/255"
    );
    // The same sample grid (f32 positions on the GPU may move a sample at the clip box's edge
    // or a brick's border across), and the same bricks decoded.
    let (tc, tg) = (n(&cpu, "samples_taken"), n(&gpu, "samples_taken"));
    assert!(
        tc.abs_diff(tg) * 1000 <= tc.max(1000),
        "{name}: samples {tc} vs {tg}"
    );
    let (lc, lg) = (n(&cpu, "bricks_loaded"), n(&gpu, "bricks_loaded"));
    assert!(
        lc.abs_diff(lg) * 50 <= lc.max(50),
        "{name}: loaded {lc} vs {lg}"
    );
    assert!(n(&gpu, "bricks_uploaded") >= lg);
    (cpu, gpu)
}

#[test]
fn the_gpu_draws_what_the_cpu_draws_in_every_mode() {
    if !have_gpu("the_gpu_draws_what_the_cpu_draws_in_every_mode") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "96,80,120", "16");
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("3"),
        os("--boundary"),
        os("normalized"),
    ]);
    let select = dir.path().join("select.json");
    // High amplitudes, split by occlusion into two classes.
    std::fs::write(
        &select,
        r#"{"colormap": "viridis", "polygons": [
            {"points": [[0.6, 0.0], [1.0, 0.0], [1.0, 0.5], [0.6, 0.5]], "color": [0.2, 0.4, 1.0], "opacity": 0.3},
            {"points": [[0.6, 0.5], [1.0, 0.5], [1.0, 1.0], [0.6, 1.0]], "color": [1.0, 0.5, 0.0], "opacity": 0.8}]}"#,
    )
    .unwrap();
    let select = select.to_str().unwrap();
    let size = ["--size", "96x72"];
    let views: [(&str, Vec<&str>); 11] = [
        ("default", vec![]),
        ("shading", vec!["--shading"]),
        ("mip", vec!["--mode", "mip"]),
        // Iso surfaces of the noise: crossings everywhere; then a rarer value, where bricks are
        // skipped by their side of it, at per-brick levels of detail.
        ("iso", vec!["--mode", "iso", "--iso", "1200"]),
        (
            "iso_lod",
            vec!["--mode", "iso", "--iso", "3800", "--quality", "3"],
        ),
        ("polygons", vec!["--tf", select, "--camera", "120,35,2.0"]),
        (
            "cut",
            vec![
                "--cut",
                "time:200",
                "--cut",
                "inline:150",
                "--clip",
                ",310:360,",
            ],
        ),
        ("level1", vec!["--level", "1", "--shading"]),
        // Per-brick LOD: near bricks at level 0, far ones at level 1.
        ("lod", vec!["--quality", "3", "--shading"]),
        // ... classified by the occlusion of each level.
        ("polygons_lod", vec!["--tf", select, "--quality", "3"]),
        (
            "on_demand",
            vec![
                "--tf",
                select,
                "--occlusion",
                "od",
                "--occlusion-radius",
                "2",
                "--level",
                "0",
            ],
        ),
    ];
    for (name, view) in &views {
        let (cpu, gpu) = both(&zarr, dir.path(), name, &[&size[..], view].concat());
        // Something is drawn, and the frame took more than one pass to stream its bricks.
        assert!(n(&cpu, "samples_taken") > 0, "{name}: {cpu}");
        assert!(n(&gpu, "frames") > 1, "{name}: {gpu}");
        if name.ends_with("lod") {
            for v in [&cpu, &gpu] {
                let levels = v["cells_per_level"].as_object().unwrap();
                assert_eq!(levels.len(), 2, "{name}: {v}");
            }
        }
        if *name == "polygons" {
            assert_eq!(n(&cpu, "bricks_total"), 2 * 240);
        }
        if *name == "on_demand" {
            // The CPU's run computed the bricks; the GPU's found them in the store.
            assert_eq!(
                n(&gpu["occlusion_on_demand"], "bricks_computed"),
                0,
                "{gpu}"
            );
        }
    }
}

#[test]
fn a_vram_budget_smaller_than_the_working_set_completes_with_the_same_image() {
    if !have_gpu("a_vram_budget_smaller_than_the_working_set_completes_with_the_same_image") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "96,80,120", "16");
    let (a, b) = (dir.path().join("roomy.png"), dir.path().join("tight.png"));
    let view = ["--size", "96x72", "--device", "gpu", "--shading"];
    let roomy = render(&zarr, &a, &view);
    // The rays' state (96·72·48 bytes) and tables, and 20 bricks of 16³: a twelfth of the 240
    // bricks the picture samples.
    let tight = render(&zarr, &b, &[&view[..], &["--vram", "700KiB"]].concat());
    assert_eq!(n(&roomy, "bricks_loaded"), 240, "{roomy}");
    assert_eq!(n(&roomy, "bricks_uploaded"), 240, "{roomy}");
    let slots = n(&tight, "pool_slots");
    assert!(slots * 8 <= 240 && slots >= 16, "{tight}");
    assert_eq!(
        png_rgb(&a).2,
        png_rgb(&b).2,
        "a small pool changed the picture"
    );
    assert_eq!(n(&tight, "samples_taken"), n(&roomy, "samples_taken"));
    // Bricks were evicted and streamed in again, over many more passes.
    assert!(
        n(&tight, "bricks_uploaded") > n(&roomy, "bricks_uploaded"),
        "{tight}"
    );
    assert!(n(&tight, "frames") > n(&roomy, "frames"), "{tight}");

    // The same with bricks of two levels sharing the pool (per-brick LOD).
    let (c, d) = (
        dir.path().join("lod_roomy.png"),
        dir.path().join("lod_tight.png"),
    );
    let lod = [&view[..], &["--quality", "3"]].concat();
    let roomy = render(&zarr, &c, &lod);
    let tight = render(&zarr, &d, &[&lod[..], &["--vram", "700KiB"]].concat());
    assert_eq!(roomy["cells_per_level"].as_object().unwrap().len(), 2);
    assert!(
        n(&tight, "pool_slots") * 4 <= n(&roomy, "bricks_loaded"),
        "{tight}"
    );
    assert_eq!(
        png_rgb(&c).2,
        png_rgb(&d).2,
        "a small pool changed the picture"
    );
    assert!(n(&tight, "bricks_uploaded") > n(&roomy, "bricks_uploaded"));

    // A budget that cannot hold one ray's bricks is refused, naming --vram (exit code 2).
    let o = common::seisocc()
        .args([
            os("render"),
            zarr.as_os_str(),
            os("-o"),
            dir.path().join("x.png").as_os_str(),
            os("--size"),
            os("96x72"),
            os("--device"),
            os("gpu"),
            os("--vram"),
            os("400KiB"),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--vram"));
    assert!(!dir.path().join("x.png").exists());
}

#[test]
fn a_sparse_tf_loads_only_the_bricks_its_rays_need_on_the_gpu() {
    if !have_gpu("a_sparse_tf_loads_only_the_bricks_its_rays_need_on_the_gpu") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    let tf = bright_tf(dir.path());
    let tf = tf.to_str().unwrap();
    let (_, gpu) = both(
        &zarr,
        dir.path(),
        "blobs",
        &["--tf", tf, "--size", "96x72", "--level", "0"],
    );
    assert_eq!(n(&gpu, "bricks_total"), 512);
    // 90% of the survey transparent: at most 20% of the bricks loaded (the blob's 8, their
    // lower neighbours and the upper ones their samples reach: 64).
    assert!(n(&gpu, "bricks_loaded") * 5 <= 512, "{gpu}");
    assert!(n(&gpu, "samples_skipped") > 0);
    let (_, full) = both(
        &zarr,
        dir.path(),
        "blobs_noskip",
        &["--tf", tf, "--size", "96x72", "--level", "0", "--no-skip"],
    );
    assert_eq!(
        png_rgb(&dir.path().join("blobs_gpu.png")).2,
        png_rgb(&dir.path().join("blobs_noskip_gpu.png")).2,
        "skipping changed the GPU's picture"
    );
    assert!(n(&full, "bricks_loaded") > n(&gpu, "bricks_loaded"));
}
