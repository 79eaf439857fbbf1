//! `seisocc render` and `seisocc slice`: skipping changes nothing, a sparse TF loads few
//! bricks, 2D TFs over occlusion, slices equal the stored values through the colour map pixel
//! for pixel, and bad input gets clear errors (exit code 2).

mod common;
#[path = "common/render.rs"]
mod render_common;

use std::ffi::OsStr;

use common::{seisocc, seisocc_ok};
use render_common::*;
use serde_json::Value;

use bricks::Store;
use seisocc::render::slice::{slice_colour, slice_range};
use seisocc::util::colormap::Colormap;

#[test]
fn skipping_changes_nothing_and_a_sparse_tf_loads_few_bricks() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    let tf = bright_tf(dir.path());
    let tf = tf.to_str().unwrap();
    let (a, b) = (dir.path().join("skip.png"), dir.path().join("noskip.png"));
    let skip = render(&zarr, &a, &["--tf", tf]);
    let full = render(&zarr, &b, &["--tf", tf, "--no-skip"]);
    let (ia, ib) = (png_rgb(&a), png_rgb(&b));
    let worst =
        ia.2.iter()
            .zip(&ib.2)
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap();
    // The same samples on the same grid: the same bytes, not merely within 1/255.
    assert_eq!(worst, 0, "skipping changed a pixel by {worst}/255");
    // The blobs are drawn: some pixels are bright.
    assert!(
        ia.2.iter().filter(|&&c| c > 100).count() > 100,
        "no blob in the picture"
    );
    let n = |v: &Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert_eq!(n(&skip, "bricks_total"), 512);
    // 90% of the survey transparent: at most 20% of the bricks loaded.
    assert!(n(&skip, "bricks_visible") <= 27, "{skip}");
    assert!(
        n(&skip, "bricks_loaded") * 5 <= n(&skip, "bricks_total"),
        "{skip}"
    );
    assert!(n(&skip, "samples_skipped") > 0 && n(&full, "samples_skipped") == 0);
    assert!(
        n(&skip, "samples_taken") * 3 < n(&full, "samples_taken"),
        "{skip} vs {full}"
    );
    assert!(n(&full, "bricks_loaded") > n(&skip, "bricks_loaded"));
    for k in ["bricks_uploaded", "frames", "samples_taken", "level"] {
        assert!(skip.get(k).is_some(), "{k} missing from {skip}");
    }
    assert!(skip["device"].as_str().unwrap().starts_with("CPU"));
}

/// The thesis's own scene: the channel, occlusion r = 4 with the demo's seismic ramp, the
/// demo's channel TF. The bricks a ray may not skip, and those it loads, are bounded by those
/// holding a voxel the TF selects, counted here from the stored voxels (each brick's reach is
/// exact: its own voxels and its upper neighbours' first planes, which its apron holds);
/// skipping changes no pixel, nor does the apron (against a store without faces).
#[test]
fn on_the_channel_only_bricks_near_what_the_tf_selects_are_visible() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "128,128,128", "32");
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("4"),
        os("--mapping"),
        os("seismic-ramp:0.02,0.3"),
        os("--boundary"),
        os("normalized"),
    ]);
    let tf = common::repo_root().join("examples/tf/channel.json");
    let tf = tf.to_str().unwrap();
    let (a, b) = (dir.path().join("skip.png"), dir.path().join("all.png"));
    let size = ["--size", "200x150"];
    let skip = render(
        &zarr,
        &a,
        &[&["--tf", tf, "--count-selected"][..], &size].concat(),
    );
    let _ = render(&zarr, &b, &[&["--tf", tf, "--no-skip"][..], &size].concat());
    assert!(
        png_rgb(&a).2 == png_rgb(&b).2,
        "skipping changed the picture"
    );

    // Bricks holding a voxel the TF gives opacity, from the stored amplitude and occlusion.
    let selected = skip["bricks_selected"].as_u64().unwrap();
    let visible = skip["bricks_visible"].as_u64().unwrap();
    let total = skip["bricks_total"].as_u64().unwrap();
    println!(
        "channel: {selected} of {} bricks hold a selected voxel; {visible} of {total} visible \
         (both volumes), {} loaded, {} bricks' faces read",
        total / 2,
        skip["bricks_loaded"],
        skip["faces_loaded"]
    );
    assert!(selected > 0);
    // Both volumes' bricks are counted: at most 1.5 × 2 × the selected ones, visible and
    // loaded (the stored faces give each brick its apron: no neighbour decoded for it).
    let loaded = skip["bricks_loaded"].as_u64().unwrap();
    assert!(
        visible * 2 <= 3 * 2 * selected && loaded * 2 <= 3 * 2 * selected,
        "{visible} visible, {loaded} loaded, {selected} selected: {skip}"
    );

    // A store without faces (written before them): neighbours decoded, the same picture.
    for volume in ["amplitude", "occlusion"] {
        std::fs::remove_dir_all(zarr.join(volume).join("brick_faces")).unwrap();
    }
    let c = dir.path().join("old.png");
    let old = render(&zarr, &c, &[&["--tf", tf][..], &size].concat());
    assert!(
        png_rgb(&a).2 == png_rgb(&c).2,
        "the apron changed the picture"
    );
    assert!(old["bricks_loaded"].as_u64().unwrap() > loaded, "{old}");
    assert_eq!(old["faces_loaded"].as_u64(), Some(0), "{old}");
}

#[test]
fn polygons_classify_by_occlusion_and_skipping_still_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    // High intensity and high occlusion: the blobs' interiors.
    let tf = dir.path().join("poly.json");
    std::fs::write(
        &tf,
        r#"{"polygons": [{"points": [[0.6, 0.5], [1.0, 0.5], [1.0, 1.0], [0.6, 1.0]],
                           "color": [1.0, 0.5, 0.0], "opacity": 0.6}]}"#,
    )
    .unwrap();
    let tf = tf.to_str().unwrap();
    let (a, b) = (dir.path().join("p.png"), dir.path().join("pn.png"));
    let skip = render(&zarr, &a, &["--tf", tf]);
    let _ = render(&zarr, &b, &["--tf", tf, "--no-skip"]);
    let (ia, ib) = (png_rgb(&a), png_rgb(&b));
    assert!(ia.2 == ib.2, "skipping changed the picture");
    // Orange pixels where the blobs are; amplitude and occlusion bricks both counted.
    let orange = ia.2.chunks(3).filter(|p| p[0] > 120 && p[2] < 60).count();
    assert!(orange > 50, "{orange} orange pixels");
    assert_eq!(skip["bricks_total"].as_u64(), Some(1024), "{skip}");
    assert!(
        skip["bricks_loaded"].as_u64().unwrap() * 5 <= 1024,
        "{skip}"
    );
}

#[test]
fn slices_are_the_stored_values_through_the_colour_map() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "70,50,90", "16");
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    let store = Store::open_any(&zarr).unwrap();
    let geometry = store.root_attributes().unwrap()["geometry"].clone();
    let il0 = geometry["inlines"]["first"].as_f64().unwrap();
    let xl0 = geometry["crosslines"]["first"].as_f64().unwrap();
    let dt = geometry["samples"]["interval_us"].as_f64().unwrap() / 1000.0;
    let t0 = geometry["samples"]["start"].as_f64().unwrap();
    // (flag, value, array, level, the region read, image axes (columns, rows)).
    type Case<'a> = (
        &'a str,
        f64,
        &'a str,
        usize,
        [usize; 3],
        [usize; 3],
        (usize, usize),
    );
    let cases: Vec<Case> = vec![
        (
            "--inline",
            il0 + 33.0,
            "amplitude",
            0,
            [33, 0, 0],
            [1, 50, 90],
            (1, 2),
        ),
        (
            "--crossline",
            xl0 + 7.0,
            "occlusion",
            0,
            [0, 7, 0],
            [70, 1, 90],
            (0, 2),
        ),
        (
            "--time",
            t0 + 41.0 * dt,
            "amplitude",
            1,
            [0, 0, 20],
            [35, 25, 1],
            (0, 1),
        ),
    ];
    for (flag, value, array, level, start, shape, (cols, rows)) in cases {
        let out = dir.path().join(format!("{array}{flag}.png"));
        let o = seisocc()
            .args([
                os("slice"),
                zarr.as_os_str(),
                os(flag),
                os(&value.to_string()),
                os("--array"),
                os(array),
                os("--level"),
                os(&level.to_string()),
                os("--json"),
                os("-o"),
                out.as_os_str(),
            ])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{flag}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let summary: Value = serde_json::from_slice(&o.stdout).unwrap();
        let want = store
            .volume(array)
            .unwrap()
            .read_region(level, start, shape)
            .unwrap();
        let range = slice_range(&store, array).unwrap();
        let (w, h, rgb) = png_rgb(&out);
        assert_eq!((w, h), (shape[cols], shape[rows]), "{flag}");
        for y in 0..h {
            for x in 0..w {
                let mut p = [0; 3];
                p[cols] = x;
                p[rows] = y;
                let c = slice_colour(want[p], range, Colormap::Seismic);
                assert_eq!(
                    &rgb[3 * (y * w + x)..3 * (y * w + x) + 3],
                    &c,
                    "{flag} pixel ({x}, {y})"
                );
            }
        }
        // Only the bricks the slice crosses: one layer of them.
        let b = 16;
        let crossed: usize = (0..3)
            .map(|a| {
                if shape[a] == 1 {
                    1
                } else {
                    shape[a].div_ceil(b)
                }
            })
            .product();
        assert_eq!(
            summary["bricks_read"].as_u64(),
            Some(crossed as u64),
            "{flag}: {summary}"
        );
    }
}

#[test]
fn bad_input_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    let refused = |args: &[&OsStr], needle: &str| {
        let o = seisocc().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: expected '{needle}' in: {err}"
        );
        err
    };
    let out = dir.path().join("x.png");
    // A TF file written, then refused by `render` with `needle` in the message.
    let bad_tf = |name: &str, text: &str, needle: &str| {
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        let args = [
            os("render"),
            zarr.as_os_str(),
            os("-o"),
            out.as_os_str(),
            os("--tf"),
            file.as_os_str(),
        ];
        refused(&args, needle);
    };
    bad_tf(
        "syntax.json",
        "{\"opacity\": [[0, 0], [1, 1]\n",
        "syntax.json",
    );
    bad_tf(
        "two.json",
        r#"{"polygons": [{"points": [[0.1, 0.1], [0.5, 0.5]], "color": [1, 0, 0]}]}"#,
        "polygons[0].points",
    );
    // Polygons with no occlusion volume in the store: says how to make one.
    bad_tf(
        "poly.json",
        r#"{"polygons": [{"points": [[0, 0], [1, 0], [1, 1]], "color": [1, 0, 0]}]}"#,
        "seisocc occlusion",
    );
    refused(
        &[
            os("slice"),
            zarr.as_os_str(),
            os("--inline"),
            os("500"),
            os("-o"),
            out.as_os_str(),
        ],
        "--inline 500",
    );
    refused(
        &[
            os("slice"),
            zarr.as_os_str(),
            os("--time"),
            os("-5"),
            os("-o"),
            out.as_os_str(),
        ],
        "--time",
    );
    refused(
        &[
            os("slice"),
            zarr.as_os_str(),
            os("--inline"),
            os("3"),
            os("--level"),
            os("9"),
            os("-o"),
            out.as_os_str(),
        ],
        "--level 9",
    );
    refused(
        &[
            os("render"),
            zarr.as_os_str(),
            os("-o"),
            out.as_os_str(),
            os("--size"),
            os("0x10"),
        ],
        "WIDTHxHEIGHT",
    );
    assert!(!out.exists(), "nothing written on bad input");
}

#[test]
fn a_2d_tf_draws_the_channel_and_little_else_where_a_1d_tf_draws_noise() {
    use seisocc::render::Scene;
    use seisocc::render::{render_cpu, Camera, Frame, RenderOptions, TransferFunction};
    let dir = tempfile::tempdir().unwrap();
    let dims = [96, 96, 128];
    let zarr = channel_store(dir.path(), "96,96,128", "32");
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("3"),
        os("--mapping"),
        os("seismic-ramp:0.02,0.3"),
        os("--boundary"),
        os("normalized"),
    ]);
    // A map view, straight down, nearly orthographic, at full resolution.
    let opts = RenderOptions {
        width: 240,
        height: 240,
        camera: Camera {
            azimuth: 0.0,
            elevation: 90.0,
            distance: 30.0,
            fov: 4.0,
        },
        level: Some(0),
        ..RenderOptions::default()
    };
    let tfs = common::repo_root().join("examples/tf");
    let opaque = |tf: &str| {
        let tf = TransferFunction::load(&tfs.join(tf)).unwrap();
        let scene = Scene::open(
            &zarr,
            tf.uses_occlusion().then_some("occlusion"),
            1.0,
            1 << 30,
        )
        .unwrap();
        let (image, _) = render_cpu(&scene, &tf.bake(), &opts).unwrap();
        let frame = Frame::new(&scene, &opts);
        (
            image.alpha.iter().map(|&a| a > 0.2).collect::<Vec<bool>>(),
            frame,
            scene.spacing,
        )
    };
    let (two, frame, sp) = opaque("channel.json");
    let (one, _, _) = opaque("channel_1d.json");
    let check = ChannelCheck::new(dims, &frame, sp, opts.width, opts.height);
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    let (covered, core_covered) = check.covers(&two);
    let inside = |o: &[bool]| check.inside(o);
    let footprint = vec![true; check.footprint_px()];
    eprintln!(
        "footprint {} px: 2D TF covers {:.0}% of it ({:.0}% of its core), {:.0}% of its {} opaque px near it; 1D TF {} opaque px, {:.0}% near it",
        count(&footprint),
        100.0 * covered,
        100.0 * core_covered,
        100.0 * inside(&two),
        count(&two),
        count(&one),
        100.0 * inside(&one)
    );
    assert!(
        count(&footprint) > 500,
        "the channel projects to {} pixels",
        count(&footprint)
    );
    // The channel's rim mixes with the noise within the mask's radius: its core must be drawn,
    // and most of the whole.
    assert!(
        core_covered >= 0.9,
        "the 2D TF covers {:.0}% of the channel's core",
        100.0 * core_covered
    );
    assert!(
        covered >= 0.55,
        "the 2D TF covers {:.0}% of the channel's footprint",
        100.0 * covered
    );
    assert!(
        inside(&two) >= 0.9,
        "{:.0}% of the 2D TF's picture lies on the channel",
        100.0 * inside(&two)
    );
    // The same intensities by a 1D TF: noise everywhere (the thesis's Fig. 8.1).
    assert!(
        inside(&one) < 0.5 && count(&one) > 2 * count(&two),
        "the 1D TF should show noise"
    );
}

#[test]
fn mip_skips_what_cannot_raise_a_ray_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    let (a, b) = (dir.path().join("mip.png"), dir.path().join("mipn.png"));
    let skip = render(&zarr, &a, &["--mode", "mip"]);
    let full = render(&zarr, &b, &["--mode", "mip", "--no-skip"]);
    assert!(
        png_rgb(&a).2 == png_rgb(&b).2,
        "MIP skipping changed the picture"
    );
    assert!(skip["samples_skipped"].as_u64().unwrap() > 0, "{skip}");
    assert!(skip["samples_taken"].as_u64() < full["samples_taken"].as_u64());
    // The blob is the brightest thing: the top of the seismic colour map (dark red).
    let (_, _, rgb) = png_rgb(&a);
    assert!(
        rgb.chunks(3).any(|p| p[0] > 120 && p[1] < 60),
        "no bright blob in the MIP"
    );
}

#[test]
fn the_clip_box_and_cutting_planes_draw_what_they_cut() {
    use seisocc::render::Scene;
    use seisocc::render::{render_cpu, Camera, Frame, Plane, RenderOptions, TransferFunction};
    let dir = tempfile::tempdir().unwrap();
    let zarr = blobs(dir.path());
    // A clip box away from the blob: nothing drawn, nothing decoded.
    let tf = dir.path().join("bright.json");
    std::fs::write(
        &tf,
        r#"{"colormap": "greys", "opacity": [[0.5, 0.0], [0.6, 0.5]]}"#,
    )
    .unwrap();
    let out = dir.path().join("clip.png");
    let s = render(
        &zarr,
        &out,
        &["--tf", tf.to_str().unwrap(), "--clip", "0:25,,"],
    );
    assert_eq!(s["bricks_loaded"].as_u64(), Some(0), "{s}");
    let (_, _, rgb) = png_rgb(&out);
    assert!(
        rgb.iter().all(|&c| c < 40),
        "the clipped view should be background only"
    );
    // A transparent volume cut by a time plane through the blob's middle, seen from above: the
    // plane shows the blob's 32×32 section white on black.
    let tf =
        TransferFunction::parse(r#"{"colormap": "greys", "opacity": [[0.0, 0.0]]}"#, "t").unwrap();
    let scene = Scene::open(&zarr, None, 1.0, 1 << 30).unwrap();
    let opts = RenderOptions {
        width: 200,
        height: 200,
        camera: Camera {
            azimuth: 0.0,
            elevation: 90.0,
            distance: 20.0,
            fov: 5.0,
        },
        level: Some(0),
        planes: vec![Plane { axis: 2, at: 64.0 }],
        ..RenderOptions::default()
    };
    let (image, _) = render_cpu(&scene, &tf.bake(), &opts).unwrap();
    let white = image
        .rgb
        .chunks(3)
        .filter(|p| p.iter().all(|&c| c > 200))
        .count() as f64;
    let frame = Frame::new(&scene, &opts);
    let sp = scene.spacing;
    let corner = |i: f64, j: f64| {
        frame
            .project([i * sp[0], j * sp[1], 64.5 * sp[2]], 200, 200)
            .unwrap()
    };
    let (a, b) = (corner(48.0, 48.0), corner(80.0, 80.0));
    let area = ((b.0 - a.0) * (b.1 - a.1)).abs();
    assert!(
        (white - area).abs() < 0.25 * area,
        "{white} white pixels, the section projects to {area:.0}"
    );
    assert!(
        image.alpha.iter().all(|&a| a == 1.0 || a == 0.0),
        "the plane is opaque, the rest empty"
    );
}

#[test]
fn occlusion_on_demand_computes_only_what_rays_reach_and_matches_the_precomputed_picture() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "96,96,128", "16");
    let tf = common::repo_root().join("examples/tf/channel.json");
    let tf = tf.to_str().unwrap();
    // Part of the survey (inlines 100..119 of 100..195): the rays reach only its bricks.
    let view = [
        "--tf",
        tf,
        "--level",
        "0",
        "--clip",
        "100:119,,",
        "--camera",
        "35,40,1.8",
    ];
    let demand = [
        "--occlusion",
        "ondemand",
        "--occlusion-radius",
        "3",
        "--occlusion-mapping",
        "seismic-ramp:0.02,0.3",
        "--occlusion-normalized",
    ];
    let first = render(
        &zarr,
        &dir.path().join("a.png"),
        &[&view[..], &demand[..]].concat(),
    );
    let od = &first["occlusion_on_demand"];
    let n = |v: &Value| v.as_u64().unwrap();
    let total = 6 * 6 * 8;
    assert!(
        n(&od["bricks_reached"]) > 0 && n(&od["bricks_reached"]) < total / 2,
        "{first}"
    );
    assert_eq!(
        n(&od["bricks_computed"]),
        n(&od["bricks_reached"]),
        "{first}"
    );
    // The store holds them as a partial volume, which other commands refuse.
    let store = Store::open_any(&zarr).unwrap();
    let attrs = store.volume("ondemand").unwrap().attributes().clone();
    assert_eq!(attrs["state"], "partial");
    assert_eq!(
        attrs["on_demand"]["computed"].as_array().unwrap().len() as u64,
        n(&od["bricks_computed"])
    );
    let o = seisocc()
        .args([
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("raw"),
            os("--arrays"),
            os("ondemand"),
            os("-o"),
            dir.path().join("x.raw").as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("partial"));
    // Again: nothing new to compute, the same picture.
    let again = render(
        &zarr,
        &dir.path().join("b.png"),
        &[&view[..], &demand[..]].concat(),
    );
    assert_eq!(
        n(&again["occlusion_on_demand"]["bricks_computed"]),
        0,
        "{again}"
    );
    assert!(png_rgb(&dir.path().join("a.png")).2 == png_rgb(&dir.path().join("b.png")).2);
    // The same picture as from occlusion computed over the whole survey first.
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--radius"),
        os("3"),
        os("--mapping"),
        os("seismic-ramp:0.02,0.3"),
        os("--boundary"),
        os("normalized"),
        os("--name"),
        os("full"),
    ]);
    let _ = render(
        &zarr,
        &dir.path().join("c.png"),
        &[&view[..], &["--occlusion", "full"][..]].concat(),
    );
    let (a, c) = (
        png_rgb(&dir.path().join("a.png")),
        png_rgb(&dir.path().join("c.png")),
    );
    assert!(
        a.2 == c.2,
        "on demand differs from the precomputed occlusion"
    );
    // Asking on demand for parameters a complete volume already has: it is used, nothing computed.
    let mut reuse = demand.to_vec();
    reuse[1] = "full";
    let r = render(
        &zarr,
        &dir.path().join("e.png"),
        &[&view[..], &reuse[..]].concat(),
    );
    assert!(r.get("occlusion_on_demand").is_none(), "{r}");
    assert!(png_rgb(&dir.path().join("e.png")).2 == c.2);
    assert!(
        a.2.chunks(3).filter(|p| p[0] > 150 && p[2] < 80).count() > 50,
        "the channel is drawn"
    );
    // Other parameters under the same name are refused.
    let o = seisocc()
        .args(
            [
                "render",
                zarr.to_str().unwrap(),
                "-o",
                dir.path().join("d.png").to_str().unwrap(),
                "--tf",
                tf,
                "--occlusion",
                "ondemand",
                "--occlusion-radius",
                "5",
            ]
            .map(os),
        )
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("other parameters"));
}

/// Peak signal-to-noise ratio of b against a (RGB bytes), dB.
fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10()
}

#[test]
fn each_brick_is_drawn_at_the_level_its_footprint_needs() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "96,80,120", "16");
    let path = |name: &str| dir.path().join(format!("{name}.png"));
    let size = ["--size", "96x72"];
    let fine = render(
        &zarr,
        &path("fine"),
        &[&size[..], &["--level", "0"]].concat(),
    );
    let lod = render(
        &zarr,
        &path("lod"),
        &[&size[..], &["--quality", "3"]].concat(),
    );
    let cells = lod["cells_per_level"].as_object().unwrap();
    // Near bricks at level 0, far ones at level 1 (each a 2×2×2 of level 0's).
    assert_eq!(
        cells.keys().collect::<Vec<_>>(),
        ["0", "1"],
        "one level for near and far: {lod}"
    );
    let drawn: u64 = cells.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(lod["bricks_total"].as_u64(), Some(drawn));
    assert_eq!(lod["level"].as_u64(), Some(0));
    // Fewer bricks and samples than full resolution, and a picture close to it.
    let n = |v: &Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert!(
        n(&lod, "bricks_loaded") * 2 < n(&fine, "bricks_loaded"),
        "{lod} vs {fine}"
    );
    assert!(n(&lod, "samples_taken") < n(&fine, "samples_taken"));
    let db = psnr(&png_rgb(&path("fine")).2, &png_rgb(&path("lod")).2);
    // Closer than drawing every brick at level 1, as a level per frame would.
    render(
        &zarr,
        &path("level1"),
        &[&size[..], &["--level", "1"]].concat(),
    );
    let uniform = psnr(&png_rgb(&path("fine")).2, &png_rgb(&path("level1")).2);
    eprintln!("against --level 0: --quality 3 {db:.1} dB, --level 1 {uniform:.1} dB; {lod}");
    assert!(db > 20.0 && db > uniform, "{db} vs {uniform} dB");
    // Coarser still: fewer bricks again, and a worse picture.
    let coarse = render(
        &zarr,
        &path("coarse"),
        &[&size[..], &["--quality", "8"]].concat(),
    );
    assert!(
        n(&coarse, "bricks_loaded") < n(&lod, "bricks_loaded"),
        "{coarse}"
    );
    let worse = psnr(&png_rgb(&path("fine")).2, &png_rgb(&path("coarse")).2);
    assert!(worse < db, "{worse} vs {db} dB");

    // Skipping changes nothing across the cut's levels: the blobs under a sparse TF.
    let zarr = blobs(dir.path());
    let tf = bright_tf(dir.path());
    let view = ["--quality", "2", "--tf", tf.to_str().unwrap()];
    let skip = render(&zarr, &path("skip"), &view);
    let full = render(
        &zarr,
        &path("noskip"),
        &[&view[..], &["--no-skip"]].concat(),
    );
    assert!(n(&skip, "samples_skipped") > 0, "{skip}");
    assert_eq!(
        skip["cells_per_level"].as_object().unwrap().len(),
        2,
        "{skip}"
    );
    assert_eq!(
        png_rgb(&path("skip")).2,
        png_rgb(&path("noskip")).2,
        "skipping changed the picture"
    );
    assert_eq!(
        n(&skip, "samples_taken") + n(&skip, "samples_skipped"),
        n(&full, "samples_taken")
    );
}

#[test]
fn the_outline_frames_the_survey_and_labels_its_axes() {
    use seisocc::render::{Camera, Frame, RenderOptions, Scene};
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "48,40,64", "16");
    let (framed, bare) = (dir.path().join("framed.png"), dir.path().join("bare.png"));
    let view = ["--size", "320x240", "--camera", "35,25,3.5"];
    render(&zarr, &framed, &[&view[..], &["--frame"]].concat());
    render(&zarr, &bare, &view);
    let ((w, h, a), (_, _, b)) = (png_rgb(&framed), png_rgb(&bare));
    // The box's corners where the renderer's camera puts them.
    let scene = Scene::open(&zarr, None, 1.0, 1 << 26).unwrap();
    let opts = RenderOptions {
        width: w,
        height: h,
        camera: Camera {
            azimuth: 35.0,
            elevation: 25.0,
            distance: 3.5,
            ..Camera::default()
        },
        ..RenderOptions::default()
    };
    let frame = Frame::new(&scene, &opts);
    let e = frame.extent;
    let corners: Vec<(f64, f64)> = (0..8)
        .map(|c| {
            let p = [0, 1, 2].map(|k| if c >> k & 1 == 1 { e[k] } else { 0.0 });
            frame.project(p, w, h).expect("in front of the camera")
        })
        .collect();
    let changed = |x: usize, y: usize| {
        let i = 3 * (y * w + x);
        a[i..i + 3] != b[i..i + 3]
    };
    for &(cx, cy) in &corners {
        assert!((8.0..w as f64 - 8.0).contains(&cx) && (8.0..h as f64 - 8.0).contains(&cy));
        let near = (-1..=1).any(|dy| {
            (-1..=1).any(|dx| changed((cx as isize + dx) as usize, (cy as isize + dy) as usize))
        });
        assert!(near, "no outline at the corner ({cx:.1}, {cy:.1})");
    }
    // Everything drawn lies near the box (edges, ticks, labels): within 70 px of its corners'
    // bounding box; labels (the text colour) lie outside the box's own bounding box.
    let (x0, x1) = corners
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, r), c| (l.min(c.0), r.max(c.0)));
    let (y0, y1) = corners
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, r), c| (l.min(c.1), r.max(c.1)));
    let (mut drawn, mut text_outside) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            if !changed(x, y) {
                continue;
            }
            drawn += 1;
            let (fx, fy) = (x as f64, y as f64);
            assert!(
                fx > x0 - 70.0 && fx < x1 + 70.0 && fy > y0 - 70.0 && fy < y1 + 70.0,
                "outline pixel ({x}, {y}) far from the box"
            );
            let i = 3 * (y * w + x);
            let outside = fx < x0 || fx > x1 || fy < y0 || fy > y1;
            if outside && a[i..i + 3] == [235, 235, 240] {
                text_outside += 1;
            }
        }
    }
    assert!(drawn > 400, "{drawn} pixels of outline");
    assert!(
        text_outside > 60,
        "{text_outside} label pixels outside the box"
    );
}

#[test]
fn a_depth_survey_is_drawn_in_metres_not_through_the_time_z_scale() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("d.sgy");
    let time = common::synth_store(
        "channel",
        "24,20,32",
        &sgy,
        &dir.path().join("time.zarr"),
        "16",
    );
    let depth = dir.path().join("depth.zarr");
    seisocc_ok(&[
        OsStr::new("ingest"),
        sgy.as_os_str(),
        OsStr::new("-o"),
        depth.as_os_str(),
        OsStr::new("--brick"),
        OsStr::new("16"),
        OsStr::new("--domain"),
        OsStr::new("depth"),
    ]);
    let geometry = |zarr: &std::path::Path| {
        Store::open_any(zarr).unwrap().root_attributes().unwrap()["geometry"]["samples"].clone()
    };
    assert_eq!(geometry(&depth)["domain"], "depth");
    // A time store is written as before: no domain recorded.
    assert!(
        geometry(&time).get("domain").is_none(),
        "{}",
        geometry(&time)
    );
    let interval = geometry(&depth)["interval_us"].as_f64().unwrap();
    for z in [1.0, 5.0] {
        let d = seisocc::render::Scene::open(&depth, None, z, 1 << 20).unwrap();
        assert_eq!(d.spacing[2], interval / 1000.0, "depth in metres, unscaled");
        assert_eq!(d.axes[2].name, "depth");
        let t = seisocc::render::Scene::open(&time, None, z, 1 << 20).unwrap();
        assert_eq!(t.spacing[2], interval / 1000.0 * z);
        assert_eq!(t.axes[2].name, "time");
    }
    // The picture of a depth survey does not change with --z-scale.
    let (a, b) = (dir.path().join("z1.png"), dir.path().join("z5.png"));
    render(&depth, &a, &["--z-scale", "1"]);
    render(&depth, &b, &["--z-scale", "5"]);
    assert_eq!(png_rgb(&a), png_rgb(&b));
    let c = dir.path().join("t5.png");
    render(&time, &c, &["--z-scale", "5"]);
    assert_ne!(
        png_rgb(&a),
        png_rgb(&c),
        "the time survey's z-scale changes its picture"
    );
}
