//! Iso-surface mode (`seisocc render --mode iso --iso VALUE`, thesis §7.4) on the CPU and the
//! GPU (lavapipe where there is no GPU): the surface of a ball's distance field, seen whole and
//! through a clip box that starts the rays inside it, lies on the analytic sphere, pixel for
//! pixel against analytic ray–sphere intersections; skipping bricks changes no byte; the GPU
//! finds the same surface; bad requests are refused naming the flag.

mod common;
#[path = "common/render.rs"]
mod render_common;

use std::path::{Path, PathBuf};

use common::{seisocc, seisocc_ok};
use render_common::*;
use seisocc::render::{
    render_cpu, Camera, Frame, GpuRenderer, Image, Mode, RenderOptions, Scene, TransferFunction,
};

const N: usize = 64;
const R: f64 = 20.0;
/// The ball's centre in voxel indices (voxel centres at integers).
const C: f64 = (N as f64 - 1.0) / 2.0;

/// A 64³ store (bricks of 16³) of R − |x − C|: positive inside the ball, its zero the sphere.
fn ball(dir: &Path) -> PathBuf {
    let mut v = Vec::with_capacity(N * N * N);
    for i in 0..N {
        for j in 0..N {
            for k in 0..N {
                let d = [i, j, k].map(|x| x as f64 - C);
                v.push((R - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()) as f32);
            }
        }
    }
    let raw = dir.join("ball.f32");
    std::fs::write(
        &raw,
        v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
    .unwrap();
    let zarr = dir.join("ball.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os("64,64,64"),
        os("--brick"),
        os("16"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    zarr
}

fn options(camera: Camera, clip: Option<[[usize; 2]; 3]>, skip: bool) -> RenderOptions {
    RenderOptions {
        width: 160,
        height: 120,
        camera,
        level: Some(0),
        mode: Mode::Iso,
        iso: 0.0,
        clip,
        skip,
        ..RenderOptions::default()
    }
}

/// Checks each pixel against the analytic sphere: a ray meets the surface where it comes
/// within R of the centre (with `from`, the first crossing at or past that voxel coordinate x:
/// the clip box's face). Returns (hits, the largest distance of a hit
/// from the sphere, in voxels).
fn against_the_sphere(
    scene: &Scene,
    opts: &RenderOptions,
    image: &Image,
    from: f64,
) -> (usize, f64) {
    let frame = Frame::new(scene, opts);
    let sp = scene.spacing;
    let (mut hits, mut worst, mut rim) = (0, 0f64, 0);
    for py in 0..opts.height {
        for px in 0..opts.width {
            let d = frame.ray(px, py, opts.width, opts.height);
            // In voxel coordinates: origin o, direction e (not unit).
            let o = [0, 1, 2].map(|a| frame.eye[a] / sp[a] - 0.5 - C);
            let e = [0, 1, 2].map(|a| d[a] / sp[a]);
            let (a2, b, c) = (
                e.iter().map(|x| x * x).sum::<f64>(),
                2.0 * (0..3).map(|a| o[a] * e[a]).sum::<f64>(),
                o.iter().map(|x| x * x).sum::<f64>() - R * R,
            );
            // The ray's closest approach to the centre, in voxels.
            let tc = -b / (2.0 * a2);
            let closest = (0..3)
                .map(|a| (o[a] + tc * e[a]).powi(2))
                .sum::<f64>()
                .sqrt();
            let disc = b * b - 4.0 * a2 * c;
            let roots = (disc >= 0.0).then(|| {
                let s = disc.sqrt();
                [(-b - s) / (2.0 * a2), (-b + s) / (2.0 * a2)]
            });
            // The first root inside the clip box (x ≥ from).
            let x_at = |t: f64| o[0] + t * e[0] + C;
            let e_len = a2.sqrt();
            let want = roots.and_then(|r| r.into_iter().find(|&t| x_at(t) >= from));
            let depth = image.depth[py * opts.width + px];
            let got = depth.is_finite();
            if got != want.is_some() {
                // Only where the ray grazes the sphere (within a voxel of its silhouette), or
                // meets it within a voxel of the clip box's face (before its first sample).
                let near_face = want.is_some_and(|t| (x_at(t) - from) * e_len / e[0].abs() < 1.0);
                assert!(
                    (closest - R).abs() < 1.0 || near_face,
                    "pixel ({px}, {py}): hit {got}, analytic {want:?}, closest {closest:.3}"
                );
                rim += 1;
                continue;
            }
            if got {
                hits += 1;
                let p = [0, 1, 2].map(|a| o[a] + depth as f64 * e[a]);
                let r = p.iter().map(|x| x * x).sum::<f64>().sqrt();
                worst = worst.max((r - R).abs());
            }
        }
    }
    assert!(
        rim * 20 < hits.max(1),
        "{rim} rim pixels disagree, {hits} hits"
    );
    (hits, worst)
}

#[test]
fn the_iso_surface_lies_on_the_analytic_sphere_and_skipping_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = ball(dir.path());
    let scene = Scene::open(&zarr, None, 1.0, 1 << 30).unwrap();
    let tables = TransferFunction::default().bake();
    let camera = Camera {
        azimuth: 20.0,
        elevation: 15.0,
        distance: 2.0,
        fov: 35.0,
    };
    // Whole: the rays meet the front of the sphere.
    let whole = options(camera, None, true);
    let (image, stats) = render_cpu(&scene, &tables, &whole).unwrap();
    let (hits, worst) = against_the_sphere(&scene, &whole, &image, f64::NEG_INFINITY);
    eprintln!("whole: {hits} hits, worst {worst:.4} voxels; {stats:?}");
    assert!(hits > 2000, "{hits}");
    assert!(worst < 0.05, "a hit {worst} voxels off the sphere");
    assert!(stats.samples_skipped > 0, "{stats:?}");
    // Skipping jumps only where no crossing can be: the same bytes.
    let (full, full_stats) = render_cpu(&scene, &tables, &options(camera, None, false)).unwrap();
    assert_eq!(full.rgb, image.rgb);
    assert_eq!(full.depth, image.depth);
    assert!(full_stats.samples_taken > stats.samples_taken);

    // Cut open at x = 32, seen from the cut side: the rays start inside the ball (in bricks
    // skipped whole, at or above the iso value) and meet the back of the sphere.
    let inside = Camera {
        azimuth: 180.0,
        elevation: 10.0,
        ..camera
    };
    let cut = options(inside, Some([[32, 63], [0, 63], [0, 63]]), true);
    let (image, stats) = render_cpu(&scene, &tables, &cut).unwrap();
    let (hits, worst) = against_the_sphere(&scene, &cut, &image, 31.5);
    eprintln!("cut: {hits} hits, worst {worst:.4} voxels; {stats:?}");
    assert!(hits > 2000, "{hits}");
    assert!(worst < 0.05, "a hit {worst} voxels off the sphere");
    let (full, _) = render_cpu(&scene, &tables, &options(inside, cut.clip, false)).unwrap();
    assert_eq!(full.rgb, image.rgb);

    // The GPU finds the same surface.
    let ctx =
        match seisocc::gpu::GpuContext::open(seisocc::gpu::AdapterChoice::AnyIncludingSoftware) {
            Ok(ctx) => ctx,
            Err(e) if common::required("SEISOCC_REQUIRE_ORACLES") => {
                panic!(
                "no GPU adapter: {e} (install mesa-vulkan-drivers for lavapipe; scripts/test does)"
            )
            }
            Err(e) => return eprintln!("SKIPPED the GPU part: {e}"),
        };
    let gpu = GpuRenderer::new(ctx);
    for opts in [&whole, &cut] {
        let (cpu, _) = render_cpu(&scene, &tables, opts).unwrap();
        let (img, gstats) = gpu.render(&scene, &tables, opts, None).unwrap();
        assert!(gstats.device.starts_with("GPU"), "{gstats:?}");
        let mut off = 0usize;
        for (a, b) in cpu.depth.iter().zip(&img.depth) {
            match (a.is_finite(), b.is_finite()) {
                (true, true) => assert!((a - b).abs() < 0.05, "depth {a} vs {b}"),
                (false, false) => {}
                _ => off += 1,
            }
        }
        assert!(
            off * 200 < cpu.depth.len(),
            "{off} pixels hit on one device only"
        );
        let worst = cpu
            .rgb
            .iter()
            .zip(&img.rgb)
            .map(|(x, y)| x.abs_diff(*y))
            .max();
        assert!(worst <= Some(8), "GPU differs by {worst:?}/255");
    }
}

#[test]
fn iso_requests_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = ball(dir.path());
    let out = dir.path().join("x.png");
    let refused = |extra: &[&str], needle: &str| {
        let o = seisocc()
            .arg("render")
            .arg(&zarr)
            .arg("-o")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains(needle),
            "{extra:?}: expected '{needle}' in {err}"
        );
    };
    refused(&["--mode", "iso"], "--iso");
    refused(&["--iso", "0.5"], "--mode iso");
    refused(&["--mode", "iso", "--iso", "nan"], "--iso");
    assert!(!out.exists(), "nothing written on bad input");
    // And the CLI draws it.
    let s = render(&zarr, &out, &["--mode", "iso", "--iso", "0"]);
    assert!(s["samples_taken"].as_u64().unwrap() > 0, "{s}");
    let (_, _, rgb) = png_rgb(&out);
    assert!(rgb.iter().any(|&c| c > 150), "no surface drawn");
}
