//! `GET /api/stores/{id}/render` against `seisocc render`: the same camera, TF, mode, clip box
//! and cutting planes give the same bytes (both the CPU reference renderer) and the same
//! statistics; bad requests get 400 naming the field, as the CLI names its flag; `/scene` gives
//! the page's raycaster the renderer's own intensity map, spacing and levels.

mod common;
#[path = "common/http.rs"]
mod http;
#[path = "common/render.rs"]
mod render_common;

use std::net::SocketAddr;
use std::path::Path;

use common::{os, seisocc_ok};
use http::get;
use render_common::{channel_store, png_rgb, render};
use seisocc::serve::{ServeOptions, Server};
use serde_json::Value;

/// High amplitudes split by occlusion into two classes.
const POLYGONS: &str = r#"{"colormap": "viridis", "polygons": [
    {"points": [[0.6, 0.0], [1.0, 0.0], [1.0, 0.5], [0.6, 0.5]], "color": [0.2, 0.4, 1.0], "opacity": 0.3},
    {"points": [[0.6, 0.5], [1.0, 0.5], [1.0, 1.0], [0.6, 1.0]], "color": [1.0, 0.5, 0.0], "opacity": 0.8}]}"#;

/// Percent-encodes a query value.
fn encode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// The API's picture and stats for `query`, and `seisocc render`'s for `flags`: equal bytes,
/// equal sample counts.
fn same_as_the_cli(addr: SocketAddr, zarr: &Path, dir: &Path, query: &str, flags: &[&str]) {
    let r = get(
        addr,
        &format!("/api/stores/c/render?device=cpu&frame=0&{query}"),
    );
    assert_eq!(
        r.status,
        200,
        "{query}: {}",
        String::from_utf8_lossy(&r.body)
    );
    assert_eq!(r.header("content-type"), Some("image/png"));
    let stats: Value = serde_json::from_str(r.header("x-seisocc-stats").unwrap()).unwrap();
    assert!(
        stats["device"].as_str().unwrap().starts_with("CPU"),
        "{stats}"
    );
    let api = dir.join("api.png");
    std::fs::write(&api, &r.body).unwrap();
    let cli = dir.join("cli.png");
    let cli_stats = render(zarr, &cli, &[flags, &["--device", "cpu"]].concat());
    let (a, b) = (png_rgb(&api), png_rgb(&cli));
    assert_eq!((a.0, a.1), (b.0, b.1), "{query}");
    assert!(
        a.2 == b.2,
        "{query}: the API's picture differs from seisocc render's"
    );
    for k in [
        "samples_taken",
        "samples_skipped",
        "bricks_total",
        "bricks_visible",
        "level",
    ] {
        assert_eq!(stats[k], cli_stats[k], "{query}: {k}");
    }
    // Something is drawn: not all background.
    assert!(a.2.iter().any(|&c| c > 60), "{query}: nothing drawn");
}

#[test]
fn renders_equal_seisocc_render_and_bad_requests_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = channel_store(dir.path(), "48,40,64", "16");
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    let mut options = ServeOptions::new(vec![zarr.clone()]);
    options.port = 0;
    let server = Server::start(options).expect("server starts");
    let addr = server.address;
    let cases: [(String, Vec<&str>); 4] = [
        (
            "size=96x72&camera=40,30,2.0".into(),
            vec!["--size", "96x72", "--camera", "40,30,2.0"],
        ),
        (
            format!("size=96x72&camera=120,35,2.0&tf={}", encode(POLYGONS)),
            vec![
                "--size",
                "96x72",
                "--camera",
                "120,35,2.0",
                "--tf",
                "@polygons",
            ],
        ),
        (
            "size=80x64&mode=iso&iso=230&shading=1&level=1".into(),
            vec![
                "--size",
                "80x64",
                "--mode",
                "iso",
                "--iso",
                "230",
                "--level",
                "1",
                "--shading",
            ],
        ),
        (
            format!(
                "size=80x64&mode=mip&clip={}&cut={}",
                encode(",310:330,"),
                encode("time:100")
            ),
            vec![
                "--size",
                "80x64",
                "--mode",
                "mip",
                "--clip",
                ",310:330,",
                "--cut",
                "time:100",
            ],
        ),
    ];
    let tf = dir.path().join("polygons.json");
    std::fs::write(&tf, POLYGONS).unwrap();
    for (query, flags) in &cases {
        let flags: Vec<&str> = flags
            .iter()
            .map(|&f| {
                if f == "@polygons" {
                    tf.to_str().unwrap()
                } else {
                    f
                }
            })
            .collect();
        same_as_the_cli(addr, &zarr, dir.path(), query, &flags);
    }
    let bad = [
        ("size=5x5", "size"),
        ("camera=1,2", "camera"),
        ("camera=0,95,2", "camera"),
        ("fov=0", "fov"),
        ("mode=xray", "mode"),
        ("mode=iso", "iso"),
        ("iso=3", "iso"),
        ("mode=iso&iso=nan", "iso"),
        ("level=9", "level"),
        ("quality=-1", "quality"),
        ("clip=1:2:3", "clip"),
        ("cut=diagonal:5", "cut"),
        ("cut=time:99999", "cut"),
        ("device=tpu", "device"),
        ("tf=%7B%22opacity%22", "tf"),
        (
            "tf=%7B%22polygons%22%3A%5B%7B%22points%22%3A%5B%5B0%2C0%5D%5D%7D%5D%7D",
            "tf",
        ),
    ];
    for (query, field) in bad {
        let r = get(addr, &format!("/api/stores/c/render?{query}"));
        assert_eq!(
            r.status,
            400,
            "{query}: {}",
            String::from_utf8_lossy(&r.body)
        );
        assert_eq!(r.json()["field"], field, "{query}: {}", r.json());
    }
    // The outline, drawn by default, is the one `seisocc render` draws.
    let r = get(
        addr,
        "/api/stores/c/render?device=cpu&size=96x72&camera=40,30,3",
    );
    assert_eq!(r.status, 200);
    std::fs::write(dir.path().join("api_framed.png"), &r.body).unwrap();
    let cli = dir.path().join("cli_framed.png");
    render(
        &zarr,
        &cli,
        &[
            "--size", "96x72", "--camera", "40,30,3", "--device", "cpu", "--frame",
        ],
    );
    let (framed, bare) = (png_rgb(&dir.path().join("api_framed.png")), png_rgb(&cli));
    assert!(
        framed.2 == bare.2,
        "the API's outline differs from seisocc render's"
    );
    // Without `device`, the server picks (a hardware GPU where there is one, else the CPU).
    let r = get(addr, "/api/stores/c/render?size=64x48");
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(&r.body[1..4], b"PNG");
    let stats: Value = serde_json::from_str(r.header("x-seisocc-stats").unwrap()).unwrap();
    assert!(stats["samples_taken"].as_u64().unwrap() > 0, "{stats}");
    let r = get(addr, "/api/stores/nope/render");
    assert_eq!(r.status, 404);

    // What the page's raycaster reads is what the renderer uses.
    let r = get(addr, "/api/stores/c/scene");
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let scene: Value = serde_json::from_slice(&r.body).unwrap();
    let reference = seisocc::render::Scene::open(&zarr, Some("occlusion"), 1.0, 1 << 20).unwrap();
    let (lo, inv) = reference.intensity_map();
    assert_eq!(scene["intensity"], serde_json::json!([lo, inv]), "{scene}");
    assert_eq!(scene["spacing"], serde_json::json!(reference.spacing));
    assert_eq!(scene["brick"], 16);
    let levels = reference.amplitude.levels();
    assert_eq!(scene["levels"].as_array().unwrap().len(), levels.len());
    assert_eq!(
        scene["levels"][1]["shape"],
        serde_json::json!(levels[1].shape)
    );
    assert_eq!(
        scene["levels"][1]["bricks"],
        serde_json::json!(levels[1].bricks())
    );
    assert_eq!(scene["occlusion"]["name"], "occlusion");
    assert_eq!(scene["occlusion"]["levels"][0], 0);
    // A store without the volume named is drawn by intensity alone.
    let r = get(addr, "/api/stores/c/scene?occlusion=nothing");
    let bare: Value = serde_json::from_slice(&r.body).unwrap();
    assert_eq!(bare["occlusion"], Value::Null, "{bare}");
    assert_eq!(get(addr, "/api/stores/c/scene?z_scale=-1").status, 400);
}
