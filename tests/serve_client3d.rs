//! The page's own raycaster (WebGL2 in headless Chromium, through SwiftShader) against the
//! server's CPU renderer (`tests/oracles/serve_client3d.py`): in every mode — composite with a
//! 1D TF, the channel's 2D polygon shaded, MIP, iso, cut open at the slices, a map view, and
//! clipped to the box the (zoomed) slice views show —
//! the page's picture equals `/api/…/render` of the same view within mean 2/255 and max 16/255
//! per channel; the map view shows the channel where it is; a brick pool of an eighth of the
//! survey completes the same picture (its rays suspended and resumed over many passes, bricks
//! evicted and fetched again); orbiting
//! by mouse changes the picture and no page frame stalls while bricks stream.

mod common;
#[path = "common/render.rs"]
mod render_common;

use std::ffi::OsStr;
use std::path::Path;

use common::{os, seisocc_ok};
use render_common::{drawn, png_rgb, ChannelCheck};
use seisocc::serve::{ServeOptions, Server};
use serde_json::Value;

const DIMS: [usize; 3] = [96, 96, 128];
const BRICK: usize = 16;
/// The oracle's picture size.
const SIZE: (usize, usize) = (160, 120);
const CASES: [&str; 7] = [
    "composite",
    "channel_shaded",
    "mip",
    "iso",
    "cut",
    "channel_map",
    "clip",
];

/// The picture size of the small pool's case.
const POOL_SIZE: (usize, usize) = (100, 75);

/// Mean and largest difference per channel, in levels of 255, of two pictures of `size`.
fn difference(a: &Path, b: &Path, size: (usize, usize)) -> (f64, u8) {
    let (wa, ha, pa) = png_rgb(a);
    let (wb, hb, pb) = png_rgb(b);
    assert_eq!((wa, ha), (wb, hb), "{} and {}", a.display(), b.display());
    assert_eq!((wa, ha), size);
    let d: Vec<u8> = pa.iter().zip(&pb).map(|(x, y)| x.abs_diff(*y)).collect();
    let mean = d.iter().map(|&x| x as f64).sum::<f64>() / d.len() as f64;
    (mean, d.iter().copied().max().unwrap_or(0))
}

#[test]
fn the_page_raycaster_draws_what_the_server_draws() {
    let test = "the_page_raycaster_draws_what_the_server_draws";
    let Some(python) = common::browser_oracle(test, "playwright") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let store = render_common::channel_store(dir.path(), "96,96,128", &BRICK.to_string());
    // The channel's separating mapping (its band of the spectrum is the oracle's polygon).
    seisocc_ok(&[
        os("occlusion"),
        store.as_os_str(),
        os("--radius"),
        os("3"),
        os("--mapping"),
        os("seismic-ramp:0.02,0.3"),
        os("--boundary"),
        os("normalized"),
    ]);
    let mut options = ServeOptions::new(vec![store.clone()]);
    options.port = 0;
    let server = Server::start(options).expect("server starts");
    let out = common::repo_root().join("target/serve-client3d");
    // An eighth of the survey's f32 voxels.
    let survey_bytes = DIMS.iter().product::<usize>() * 4;
    let pool_mib = survey_bytes as f64 / 8.0 / (1 << 20) as f64;
    let text = common::run_oracle(
        &python,
        "serve_client3d.py",
        &[
            OsStr::new(&server.url),
            out.as_os_str(),
            OsStr::new(&pool_mib.to_string()),
        ],
    );
    let report: Value =
        serde_json::from_str(text.lines().last().unwrap_or("")).unwrap_or_else(|e| {
            panic!("the oracle's report: {e}\n{text}");
        });
    eprintln!("{report}");
    assert_eq!(report["errors"], serde_json::json!([]), "page errors");
    assert_eq!(report["page_errors"], serde_json::json!([]), "page errors");
    assert_eq!(report["renderer"], "client");

    // 1. Every mode against the server's CPU picture of the same view.
    for case in CASES {
        let (client, server_png) = (
            out.join(format!("{case}.client.png")),
            out.join(format!("{case}.server.png")),
        );
        let (mean, max) = difference(&client, &server_png, SIZE);
        eprintln!("{case}: mean {:.4}/255, max {max}/255", mean);
        assert!(
            mean <= 2.0 && max <= 16,
            "{case}: the page's picture differs from the server's by mean {mean:.3}/255, max {max}/255"
        );
        let stats = &report["cases"][case];
        assert_eq!(stats["level"], 0, "{case}: {stats}");
    }

    // The clip box is the zoomed views' (smaller than the survey along each axis they show).
    let clip = &report["cases"]["clip"]["clip"];
    for a in 0..3 {
        let (lo, hi) = (clip[a][0].as_u64().unwrap(), clip[a][1].as_u64().unwrap());
        assert!(
            lo > 0 && hi < DIMS[a] as u64 - 1,
            "axis {a} unclipped: {clip}"
        );
    }

    // 2. The map view shows the channel where it lies.
    let check = ChannelCheck::map_view(&store, DIMS, SIZE.0, SIZE.1);
    assert!(check.footprint_px() > 50, "{}", check.footprint_px());
    let shown = drawn(&out.join("channel_map.client.png"), SIZE);
    let (covered, core) = check.covers(&shown);
    eprintln!(
        "channel: {:.0}% of its footprint, {:.0}% of its core, {:.0}% of what is drawn near it",
        100.0 * covered,
        100.0 * core,
        100.0 * check.inside(&shown)
    );
    assert!(
        core >= 0.9 && covered >= 0.55 && check.inside(&shown) >= 0.9,
        "the page's map view misses the channel"
    );

    // 3. A pool of an eighth of the survey completes the same picture, over many passes. Its
    // slots hold bricks with their apron (from the stored faces): (brick + 1)³ each.
    let pool = &report["pool"];
    let slots = pool["slots"].as_u64().unwrap();
    assert_eq!(
        slots as usize,
        (survey_bytes / 8) / ((BRICK + 1).pow(3) * 4),
        "{pool}"
    );
    assert!(pool["passes"].as_u64().unwrap() > 1, "{pool}");
    let fetched = pool["fetched"].as_u64().unwrap();
    assert!(fetched > slots, "no brick was evicted: {pool}");
    let (mean, max) = difference(
        &out.join("pool.client.png"),
        &out.join("pool.server.png"),
        POOL_SIZE,
    );
    eprintln!("pool of {slots} slots: mean {mean:.4}/255, max {max}/255");
    assert!(
        mean <= 2.0 && max <= 16,
        "a small pool's picture differs from the server's: mean {mean:.3}/255, max {max}/255"
    );

    // The frustum keeps what a narrow view shows, not the rest.
    let f = &report["frustum"];
    let (shown, total) = (f["shown"].as_u64().unwrap(), f["total"].as_u64().unwrap());
    assert!(shown > 0 && shown < total / 2, "{f}");

    // 4. Orbiting changes the picture; the page's frames never stall.
    let orbit = &report["orbit"];
    assert_eq!(orbit["changed"], true, "{orbit}");
    assert!(orbit["frames"].as_u64().unwrap() >= 1, "{orbit}");
    assert!(orbit["bricks"].as_u64().unwrap() >= 1, "{orbit}");
    assert!(
        orbit["longest_frame_ms"].as_f64().unwrap() < 250.0,
        "{orbit}"
    );
    drop(server);
}
