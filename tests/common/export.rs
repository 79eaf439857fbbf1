//! Helpers of the export tests: synthetic stores, what export should write, survey corners.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use bricks::Store;
use seisocc::export::Layer;

use crate::common::seisocc_ok;

pub use crate::common::os;

/// A synthetic survey ingested into `dir/NAME.zarr`.
pub fn survey(dir: &Path, name: &str, kind: &str, dims: &str, format: &str) -> (PathBuf, PathBuf) {
    let sgy = dir.join(format!("{name}.sgy"));
    let zarr = dir.join(format!("{name}.zarr"));
    seisocc_ok(&[
        os("synth"),
        os(kind),
        os("--dims"),
        os(dims),
        os("--format"),
        os(format),
        os("-o"),
        sgy.as_os_str(),
    ]);
    seisocc_ok(&[os("ingest"), sgy.as_os_str(), os("-o"), zarr.as_os_str()]);
    (sgy, zarr)
}

/// The values export writes for `array` (level, box), as a little-endian f32 file.
pub fn dump(
    store: &Path,
    array: &str,
    level: usize,
    lo: [usize; 3],
    shape: [usize; 3],
    out: &Path,
) -> PathBuf {
    let store = Store::open_any(store).unwrap();
    let layer = Layer::open(&store, array).unwrap();
    let data = layer.read(level, lo, shape).unwrap();
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(out, bytes).unwrap();
    out.to_path_buf()
}

/// The whole amplitude at level 0 dumped to `dir/NAME.f32`: the store's geometry, the shape,
/// and the file.
pub fn dump_amplitude(zarr: &Path, dir: &Path, name: &str) -> (Value, [usize; 3], PathBuf) {
    let g = geometry(zarr);
    let shape = shape_of(&g);
    let file = dir.join(format!("{name}.f32"));
    let raw = dump(zarr, "amplitude", 0, [0; 3], shape, &file);
    (g, shape, raw)
}

pub fn geometry(store: &Path) -> Value {
    Store::open_any(store).unwrap().root_attributes().unwrap()["geometry"].clone()
}

/// The survey corners' world positions at (0,0,0) and the far corner of level `k`.
pub fn corners(g: &Value, shape: [usize; 3]) -> Value {
    let c = g["corners"].as_array().unwrap();
    let at = |il: i64, xl: i64| {
        let e = c
            .iter()
            .find(|e| e["inline"].as_i64() == Some(il) && e["crossline"].as_i64() == Some(xl))
            .unwrap();
        [e["x"].as_f64().unwrap(), e["y"].as_f64().unwrap()]
    };
    let (i0, i1) = (
        g["inlines"]["first"].as_i64().unwrap(),
        g["inlines"]["last"].as_i64().unwrap(),
    );
    let (x0, x1) = (
        g["crosslines"]["first"].as_i64().unwrap(),
        g["crosslines"]["last"].as_i64().unwrap(),
    );
    let t0 = g["samples"]["start"].as_f64().unwrap();
    let dt = g["samples"]["interval_us"].as_f64().unwrap() / 1000.0;
    let (a, b) = (at(i0, x0), at(i1, x1));
    json!([
        [[0, 0, 0], [a[0], a[1], t0]],
        [
            [shape[0] - 1, shape[1] - 1, shape[2] - 1],
            [b[0], b[1], t0 + (shape[2] - 1) as f64 * dt]
        ],
    ])
}

/// The corners placed by line numbers: x = inline, y = crossline.
pub fn line_corners(g: &Value, shape: [usize; 3]) -> Value {
    let n = |axis: &str, end: &str| g[axis][end].as_f64().unwrap();
    let t0 = g["samples"]["start"].as_f64().unwrap();
    let dt = g["samples"]["interval_us"].as_f64().unwrap() / 1000.0;
    json!([
        [
            [0, 0, 0],
            [n("inlines", "first"), n("crosslines", "first"), t0]
        ],
        [
            [shape[0] - 1, shape[1] - 1, shape[2] - 1],
            [
                n("inlines", "last"),
                n("crosslines", "last"),
                t0 + (shape[2] - 1) as f64 * dt
            ]
        ],
    ])
}

/// The level-0 shape of the store's geometry.
pub fn shape_of(g: &Value) -> [usize; 3] {
    ["inlines", "crosslines", "samples"].map(|a| g[a]["count"].as_u64().unwrap() as usize)
}

/// `seisocc export STORE --format FORMAT -o OUT EXTRA…`; its standard output.
pub fn export(store: &Path, format: &str, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        os("export"),
        store.as_os_str(),
        os("--format"),
        os(format),
        os("-o"),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(|s| os(s)));
    seisocc_ok(&args)
}
