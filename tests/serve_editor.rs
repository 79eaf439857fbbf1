//! The editor loop in a real browser (`tests/oracles/serve_editor.py`): a visibility mapping
//! painted by mouse and computed from the page gives the store `seisocc occlusion` gives with
//! that mapping, byte for byte; a job cancelled by the page's button leaves nothing behind; its "auto" ranking is `seisocc select-mapping`'s; a polygon drawn by mouse over the channel's band of the
//! spectrum makes the 3D view show the channel (its footprint, as the render tests measure it),
//! a 1D TF over the same intensities shows noise; the convex hull of picked channel voxels
//! contains their spectrum points and shows the channel; hovering a polygon marks on a slice
//! exactly the voxels it selects; the TF saved by the page's button is one `seisocc render`
//! reads; a bad TF file is refused with the
//! renderer's message; orbiting changes the picture and no page frame stalls.

mod common;
#[path = "common/render.rs"]
mod render_common;

use std::ffi::OsStr;
use std::path::Path;

use common::{os, seisocc_ok, volume_files};
use render_common::{drawn, ChannelCheck};
use seisocc::serve::{ServeOptions, Server};
use serde_json::Value;

const DIMS: [usize; 3] = [96, 96, 128];
/// The page's 3D view.
const VIEW: (usize, usize) = (420, 320);

#[test]
fn the_editor_loop_works_in_a_real_browser() {
    let test = "the_editor_loop_works_in_a_real_browser";
    let Some(python) = common::browser_oracle(test, "playwright") else {
        return;
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let served = render_common::channel_store(a.path(), "96,96,128", "32");
    let by_cli = render_common::channel_store(b.path(), "96,96,128", "32");
    let mut options = ServeOptions::new(vec![served.clone()]);
    options.port = 0;
    let server = Server::start(options).expect("server starts");
    let out = common::repo_root().join("target/serve-editor");
    let text = common::run_oracle(
        &python,
        "serve_editor.py",
        &[OsStr::new(&server.url), out.as_os_str()],
    );
    let report: Value =
        serde_json::from_str(text.lines().last().unwrap_or("")).unwrap_or_else(|e| {
            panic!("the oracle's report: {e}\n{text}");
        });
    eprintln!("{report}");
    assert_eq!(report["errors"], serde_json::json!([]), "page errors");

    // 1. The painted mapping's job against seisocc occlusion with its spec.
    let painted = report["painted"].as_str().unwrap();
    same_as_cli(
        &served,
        &by_cli,
        "occlusion_painted",
        &["--mapping", painted],
    );

    // 1a. The job cancelled by the page's button left nothing behind.
    assert_eq!(
        report["cancelled"]["state"], "cancelled",
        "{}",
        report["cancelled"]
    );
    for leftover in ["occlusion_cancelled", "occlusion_cancelled.staging"] {
        assert!(
            !served.join(leftover).exists(),
            "{leftover} is left in the store"
        );
    }

    // 1b. The page's bilateral job is `seisocc occlusion --range-sigma 0.1`'s, bit for bit,
    //     and a bad σr is refused by name.
    let mapping = report["bilateral_mapping"].as_str().unwrap();
    same_as_cli(
        &served,
        &by_cli,
        "occlusion_bilateral",
        &["--mapping", mapping, "--range-sigma", "0.1"],
    );
    assert_eq!(
        report["bilateral_summary"]["algorithm"], "histogram",
        "{}",
        report["bilateral_summary"]
    );
    let refused = report["bilateral_refused"].as_str().unwrap();
    assert!(refused.contains("range"), "{refused}");

    // 1c. The page's ranking is `seisocc select-mapping`'s, and a click takes a candidate.
    let radius = report["ranking_radius"].to_string();
    let o = common::seisocc()
        .args([
            os("select-mapping"),
            by_cli.as_os_str(),
            os("--radius"),
            os(&radius),
            os("--json"),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cli: Value = serde_json::from_slice(&o.stdout).unwrap();
    let cli_ranking: Vec<&str> = cli["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["mapping"].as_str().unwrap())
        .collect();
    let page_ranking: Vec<&str> = report["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    assert_eq!(page_ranking, cli_ranking, "the page's ranking");
    assert_eq!(report["chosen"], cli_ranking[1]);

    // 2. The 3D view's pictures against the channel's footprint in the same map view.
    let check = ChannelCheck::map_view(&served, DIMS, VIEW.0, VIEW.1);
    assert!(check.footprint_px() > 500, "{}", check.footprint_px());
    let count = |o: &[bool]| o.iter().filter(|&&b| b).count();
    let two = drawn(&out.join("channel_2d.png"), VIEW);
    let one = drawn(&out.join("channel_1d.png"), VIEW);
    let hull = drawn(&out.join("channel_hull.png"), VIEW);
    let (covered, core) = check.covers(&two);
    let (hull_covered, hull_core) = check.covers(&hull);
    eprintln!(
        "footprint {} px; polygon: {:.0}% of it, {:.0}% of its core, {:.0}% of {} px near it; 1D: {} px, {:.0}% near; hull: {:.0}%, {:.0}% of the core, {:.0}% near",
        check.footprint_px(),
        100.0 * covered,
        100.0 * core,
        100.0 * check.inside(&two),
        count(&two),
        count(&one),
        100.0 * check.inside(&one),
        100.0 * hull_covered,
        100.0 * hull_core,
        100.0 * check.inside(&hull)
    );
    assert!(
        core >= 0.9 && covered >= 0.55,
        "the polygon's view misses the channel"
    );
    assert!(
        check.inside(&two) >= 0.9,
        "the polygon's view shows more than the channel"
    );
    assert!(
        check.inside(&one) < 0.5 && count(&one) > 2 * count(&two),
        "the 1D TF should show noise"
    );
    assert_eq!(report["hull"]["outside"], 0, "picks outside their hull");
    assert!(report["hull"]["picks"].as_u64().unwrap() >= 10);
    assert!(
        hull_core >= 0.6 && check.inside(&hull) >= 0.9,
        "the hull's view misses the channel"
    );

    // 3. The polygon is where the mouse put it, and the TF the page saves is one
    // `seisocc render --tf` reads, with that polygon; a bad TF is refused as the CLI refuses it.
    let band = [[0.47, 0.02], [0.58, 0.02], [0.58, 0.17], [0.47, 0.17]];
    for (p, q) in report["polygon"].as_array().unwrap().iter().zip(band) {
        for k in 0..2 {
            assert!(
                (p[k].as_f64().unwrap() - q[k]).abs() <= 1.5 / 300.0,
                "{p} vs {q:?}"
            );
        }
    }
    let saved =
        seisocc::render::TransferFunction::parse(report["saved_tf"].as_str().unwrap(), "saved")
            .expect("the page's saved TF parses as seisocc render reads it");
    assert_eq!(saved.polygons.len(), 1);
    for (p, q) in saved.polygons[0].points.iter().zip(band) {
        assert!((p[0] - q[0]).abs() <= 1.5 / 300.0 && (p[1] - q[1]).abs() <= 1.5 / 300.0);
    }
    // Forward highlight: the marked voxels of the time slice are those the polygon selects.
    let hl = &report["highlight"];
    assert!(hl["checked"].as_u64().unwrap() > 5000, "{hl}");
    assert!(hl["selected"].as_u64().unwrap() > 20, "{hl}");
    assert_eq!(hl["wrong"], 0, "{hl}");
    let bad = report["bad_tf_error"].as_str().unwrap();
    assert!(
        bad.contains("polygons[0].points") && bad.contains("at least 3"),
        "{bad}"
    );

    // 4. Orbiting drew new pictures and moved the camera; no page frame stalled.
    let orbit = &report["orbit"];
    assert!(orbit["frames"].as_u64().unwrap() >= 2, "{orbit}");
    assert!(
        orbit["camera"]["azimuth"].as_f64().unwrap() < -30.0,
        "{orbit}"
    );
    assert!(
        orbit["longest_frame_ms"].as_f64().unwrap() < 250.0,
        "{orbit}"
    );
}

/// The page's job `name` (radius 2) is `seisocc occlusion --radius 2 ARGS` on `by_cli`, file for
/// file.
fn same_as_cli(served: &Path, by_cli: &Path, name: &str, args: &[&str]) {
    let mut cmd = vec![os("occlusion"), by_cli.as_os_str(), os("--radius"), os("2")];
    cmd.extend(args.iter().map(|a| os(a)));
    cmd.extend([os("--name"), os(name)]);
    seisocc_ok(&cmd);
    let (page, cli) = (volume_files(served, name), volume_files(by_cli, name));
    assert!(cli.len() > 4, "{:?}", cli.keys());
    let differ: Vec<_> = cli.keys().filter(|k| page.get(*k) != cli.get(*k)).collect();
    assert!(
        differ.is_empty() && page.len() == cli.len(),
        "the page's {name} differs from seisocc occlusion {args:?}: {differ:?}"
    );
}
