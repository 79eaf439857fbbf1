//! `seisocc export` checked by the real tools: OpenVDB (pyopenvdb, vdb_print and a C++ program
//! running OpenVDB's own box filter), segyio, and RAW round trips through `import-raw`.

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use bricks::Store;
use common::{seisocc, seisocc_ok};
use seisocc::export::Layer;

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// A synthetic survey ingested into `dir/NAME.zarr`.
fn survey(dir: &Path, name: &str, kind: &str, dims: &str, format: &str) -> (PathBuf, PathBuf) {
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
fn dump(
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

fn geometry(store: &Path) -> Value {
    Store::open_any(store).unwrap().root_attributes().unwrap()["geometry"].clone()
}

/// The survey corners' world positions at (0,0,0) and the far corner of level `k`.
fn corners(g: &Value, shape: [usize; 3]) -> Value {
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
fn line_corners(g: &Value, shape: [usize; 3]) -> Value {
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

#[test]
fn openvdb_reads_every_grid_bit_for_bit_with_the_survey_transform() {
    let test = "openvdb_reads_every_grid_bit_for_bit_with_the_survey_transform";
    let Some(python) = common::openvdb_python(test) else {
        return;
    };
    let Some(vdb_print) = common::openvdb_tool(test, "vdb_print") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // 70 × 60 × 90: partial leaves and nodes at every edge; occlusion alongside.
    let (_, zarr) = survey(dir.path(), "s", "channel", "70,60,90", "ieee");
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    let g = geometry(&zarr);
    let shape = [70, 60, 90];
    let arrays = ["amplitude", "occlusion", "visibility"];
    let raws: Vec<PathBuf> = arrays
        .iter()
        .map(|a| {
            dump(
                &zarr,
                a,
                0,
                [0; 3],
                shape,
                &dir.path().join(format!("{a}.f32")),
            )
        })
        .collect();
    for (compression, half) in [
        ("none", false),
        ("zlib", false),
        ("zlib", true),
        ("blosc", false),
        ("blosc", true),
    ] {
        let vdb = dir.path().join(format!("s-{compression}-{half}.vdb"));
        let mut args = vec![
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("vdb"),
            os("-o"),
            vdb.as_os_str(),
            os("--arrays"),
            os("amplitude,occlusion,visibility"),
            os("--compression"),
            os(compression),
            os("--json"),
        ];
        if half {
            args.push(os("--half"));
        }
        let summary: Value = serde_json::from_str(&seisocc_ok(&args)).unwrap();
        if half {
            let e = summary["grids"][0]["half_max_rel_error"].as_f64().unwrap();
            assert!(e > 0.0 && e <= 1.0 / 2048.0, "half error {e}");
        }
        let expect = json!({
            "grids": arrays.iter().zip(&raws).map(|(a, raw)| json!({
                "name": a, "raw": raw, "lo": [0, 0, 0], "shape": shape, "half": half,
                "class": if *a == "amplitude" { "unknown" } else { "fog volume" },
            })).collect::<Vec<_>>(),
            "corners": corners(&g, shape),
        });
        let expect_path = dir.path().join("expect.json");
        std::fs::write(&expect_path, expect.to_string()).unwrap();
        let report = common::run_oracle(
            &python,
            "vdb_check.py",
            &[vdb.as_os_str(), expect_path.as_os_str()],
        );
        let report: Value = serde_json::from_str(&report).unwrap();
        assert_eq!(report["grids"][0]["active"], 70 * 60 * 90);
        let listed = std::process::Command::new(&vdb_print)
            .arg("-l")
            .arg(&vdb)
            .output()
            .unwrap();
        assert!(
            listed.status.success(),
            "vdb_print -l {}: {}",
            vdb.display(),
            String::from_utf8_lossy(&listed.stderr)
        );
        let text = String::from_utf8_lossy(&listed.stdout);
        for a in arrays {
            assert!(
                text.contains(&format!("Name: {a}")),
                "vdb_print lists {a}:\n{text}"
            );
        }
    }
}

#[test]
fn missing_traces_coarse_levels_and_regions_stay_sparse_and_placed() {
    let test = "missing_traces_coarse_levels_and_regions_stay_sparse_and_placed";
    let Some(python) = common::openvdb_python(test) else {
        return;
    };
    let Some(data) = common::test_data(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // Real surveys: rotated, left- and right-handed grids, descending lines near i32::MAX.
    for (name, src) in [
        ("acute", "segyio/acute-small.sgy"),
        ("left", "segyio/left-small.sgy"),
        ("right", "segyio/right-small.sgy"),
        ("decrement", "segyio/decrement.sgy"),
        ("f3", "segyio/f3.sgy"),
    ] {
        // decrement.sgy's coordinates do not span a grid (every crossline at one place): its
        // voxels are placed by line numbers.
        let by_lines = name == "decrement";
        let zarr = dir.path().join(format!("{name}.zarr"));
        seisocc_ok(&[
            os("ingest"),
            data.join("segy").join(src).as_os_str(),
            os("-o"),
            zarr.as_os_str(),
        ]);
        let g = geometry(&zarr);
        let shape = [0, 1, 2].map(|a| {
            [
                &g["inlines"]["count"],
                &g["crosslines"]["count"],
                &g["samples"]["count"],
            ][a]
                .as_u64()
                .unwrap() as usize
        });
        let vdb = dir.path().join(format!("{name}.vdb"));
        seisocc_ok(&[
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("vdb"),
            os("-o"),
            vdb.as_os_str(),
        ]);
        let raw = dump(
            &zarr,
            "amplitude",
            0,
            [0; 3],
            shape,
            &dir.path().join(format!("{name}.f32")),
        );
        let corners = if by_lines {
            line_corners(&g, shape)
        } else {
            corners(&g, shape)
        };
        let expect = json!({"grids": [{"name": "amplitude", "raw": raw, "lo": [0, 0, 0], "shape": shape, "class": "unknown"}], "corners": corners});
        let e = dir.path().join(format!("{name}.json"));
        std::fs::write(&e, expect.to_string()).unwrap();
        common::run_oracle(&python, "vdb_check.py", &[vdb.as_os_str(), e.as_os_str()]);
    }
    // Missing traces (a synthetic survey with a hole), a region, level 1.
    let (_, zarr) = survey(dir.path(), "c", "channel", "40,50,70", "ieee");
    let store = Store::open_any(&zarr).unwrap();
    let v = store.volume("amplitude").unwrap();
    let mut col = v.read_region(0, [0, 0, 0], [40, 50, 70]).unwrap();
    col.slice_mut(ndarray::s![5..9, 10..30, ..]).fill(f32::NAN);
    col.slice_mut(ndarray::s![20, 20, 30..40]).fill(f32::NAN);
    v.write_column(0, [0, 0], col.view()).unwrap();
    let g = geometry(&zarr);
    let il0 = g["inlines"]["first"].as_i64().unwrap();
    let xl0 = g["crosslines"]["first"].as_i64().unwrap();
    let region = format!("{}:{},{}:{},", il0 + 3, il0 + 30, xl0 + 8, xl0 + 44);
    let vdb = dir.path().join("region.vdb");
    seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("vdb"),
        os("-o"),
        vdb.as_os_str(),
        os("--region"),
        os(&region),
    ]);
    let raw = dump(
        &zarr,
        "amplitude",
        0,
        [3, 8, 0],
        [28, 37, 70],
        &dir.path().join("region.f32"),
    );
    let no_corners = json!({"grids": [{"name": "amplitude", "raw": raw, "lo": [3, 8, 0], "shape": [28, 37, 70], "class": "unknown"}], "corners": []});
    let e = dir.path().join("region.json");
    std::fs::write(&e, no_corners.to_string()).unwrap();
    let report: Value = serde_json::from_str(&common::run_oracle(
        &python,
        "vdb_check.py",
        &[vdb.as_os_str(), e.as_os_str()],
    ))
    .unwrap();
    assert_eq!(
        report["grids"][0]["active"],
        28 * 37 * 70 - 4 * 20 * 70 - 10,
        "the hole is inactive"
    );
    // Level 1: voxel i lies at level-0 index 2i + 0.5.
    let vdb = dir.path().join("l1.vdb");
    seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("vdb"),
        os("-o"),
        vdb.as_os_str(),
        os("--level"),
        os("1"),
    ]);
    let raw = dump(
        &zarr,
        "amplitude",
        1,
        [0; 3],
        [20, 25, 35],
        &dir.path().join("l1.f32"),
    );
    let p0 = seisocc::export::Placement::of_level(&g, 0);
    let far = p0.world([2.0 * 19.0 + 0.5, 2.0 * 24.0 + 0.5, 2.0 * 34.0 + 0.5]);
    let start = p0.world([0.5, 0.5, 0.5]);
    let expect = json!({"grids": [{"name": "amplitude", "raw": raw, "lo": [0, 0, 0], "shape": [20, 25, 35], "class": "unknown"}], "corners": [[[0, 0, 0], start], [[19, 24, 34], far]]});
    let e = dir.path().join("l1.json");
    std::fs::write(&e, expect.to_string()).unwrap();
    common::run_oracle(&python, "vdb_check.py", &[vdb.as_os_str(), e.as_os_str()]);
}

#[test]
fn openvdb_box_filter_of_the_visibility_is_our_box_occlusion() {
    let test = "openvdb_box_filter_of_the_visibility_is_our_box_occlusion";
    let Some(oracle) = common::openvdb_cpp_oracle(test, "vdb_mean") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (_, zarr) = survey(dir.path(), "s", "layers", "60,50,80", "ieee");
    for r in [1, 3, 8] {
        let name = format!("occ{r}");
        seisocc_ok(&[
            os("occlusion"),
            zarr.as_os_str(),
            os("--radius"),
            os(&r.to_string()),
            os("--boundary"),
            os("zero"),
            os("--mapping"),
            os("seismic-ramp:0.02,0.3"),
            os("--name"),
            os(&name),
        ]);
        let vdb = dir.path().join(format!("{name}.vdb"));
        let arrays = format!("visibility:{name},{name}");
        seisocc_ok(&[
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("vdb"),
            os("-o"),
            vdb.as_os_str(),
            os("--arrays"),
            os(&arrays),
        ]);
        let out = std::process::Command::new(&oracle)
            .arg(&vdb)
            .args(["visibility", &name, &r.to_string()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "vdb_mean r={r}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["compared"], 60 * 50 * 80, "{report}");
        let d = report["max_abs_diff"].as_f64().unwrap();
        assert!(
            d <= 1e-5,
            "r={r}: OpenVDB's mean differs from our occlusion by {d} ({report})"
        );
        // The check can fail: OpenVDB's filter of another radius does not match.
        let other = std::process::Command::new(&oracle)
            .arg(&vdb)
            .args(["visibility", &name, &(r + 1).to_string()])
            .output()
            .unwrap();
        let other: Value = serde_json::from_slice(&other.stdout).unwrap();
        assert!(
            other["max_abs_diff"].as_f64().unwrap() > 1e-3,
            "r={r}: radius {} matched too: {other}",
            r + 1
        );
    }
}

/// segyio's view of an export against its source.
fn segy_compare(
    python: &Path,
    src: &Path,
    out: &Path,
    endian: &str,
    expect: Option<&Path>,
) -> Value {
    let mut args = vec![
        os("compare"),
        src.as_os_str(),
        out.as_os_str(),
        os(endian),
        os(if expect.is_some() { "expect" } else { "same" }),
    ];
    if let Some(e) = expect {
        args.push(e.as_os_str());
    }
    serde_json::from_str(&common::run_oracle(python, "segy_export_check.py", &args)).unwrap()
}

/// Bytes of the traces (everything after the 3600-byte headers).
fn trace_bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()[3600..].to_vec()
}

#[test]
fn segy_export_is_the_source_for_segyio_bit_for_bit() {
    let test = "segy_export_is_the_source_for_segyio_bit_for_bit";
    let Some(python) = common::oracle_python(test, "segyio") else {
        return;
    };
    let Some(data) = common::test_data(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let segyio = data.join("segy/segyio");
    // IBM exported as IBM: byte for byte; as IEEE: the same values. Little-endian and int16
    // sources keep their byte order and headers.
    let xline = dir.path().join("small-xline.sgy");
    common::run_oracle(
        &python,
        "segy_export_check.py",
        &[
            os("crossline"),
            segyio.join("small.sgy").as_os_str(),
            xline.as_os_str(),
            os("big"),
        ],
    );
    for (src, endian) in [
        (segyio.join("small.sgy"), "big"),
        (segyio.join("small-lsb.sgy"), "little"),
        (segyio.join("f3.sgy"), "big"),
        (xline.clone(), "big"),
    ] {
        let name = src.file_stem().unwrap().to_string_lossy().into_owned();
        let zarr = dir.path().join(format!("{name}.zarr"));
        seisocc_ok(&[os("ingest"), src.as_os_str(), os("-o"), zarr.as_os_str()]);
        let ieee = dir.path().join(format!("{name}-ieee.sgy"));
        let summary: Value = serde_json::from_str(&seisocc_ok(&[
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("segy"),
            os("-o"),
            ieee.as_os_str(),
            os("--json"),
        ]))
        .unwrap();
        assert_eq!(summary["segy"]["headers"], "source");
        let expect_sorting = if name.contains("xline") {
            "crossline"
        } else {
            "inline"
        };
        assert_eq!(summary["segy"]["sorting"], expect_sorting, "{name}");
        let g = geometry(&zarr);
        let shape = [0, 1, 2].map(|a| {
            [
                &g["inlines"]["count"],
                &g["crosslines"]["count"],
                &g["samples"]["count"],
            ][a]
                .as_u64()
                .unwrap() as usize
        });
        let raw = dump(
            &zarr,
            "amplitude",
            0,
            [0; 3],
            shape,
            &dir.path().join(format!("{name}.f32")),
        );
        segy_compare(&python, &src, &ieee, endian, Some(&raw));
        let fmt = std::fs::read(&src).unwrap()[3224..3226].to_vec();
        let is_ibm = fmt == [0, 1] || fmt == [1, 0];
        if is_ibm {
            let ibm = dir.path().join(format!("{name}-ibm.sgy"));
            seisocc_ok(&[
                os("export"),
                zarr.as_os_str(),
                os("--format"),
                os("segy"),
                os("-o"),
                ibm.as_os_str(),
                os("--ibm"),
            ]);
            segy_compare(&python, &src, &ibm, endian, None);
            assert!(
                trace_bytes(&src) == trace_bytes(&ibm),
                "{name}: IBM exported as IBM is byte-identical"
            );
            assert_eq!(
                std::fs::read(&src).unwrap()[3200..3600],
                std::fs::read(&ibm).unwrap()[3200..3600],
                "{name}: binary header kept"
            );
        }
    }
    // IEEE source → IEEE export: the trace bytes themselves.
    let (sgy, zarr) = survey(dir.path(), "ieee", "spheres", "70,80,90", "ieee");
    let out = dir.path().join("ieee-out.sgy");
    seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("segy"),
        os("-o"),
        out.as_os_str(),
    ]);
    assert!(
        trace_bytes(&sgy) == trace_bytes(&out),
        "IEEE exported as IEEE is bit-identical"
    );
    // The occlusion, on a region: segyio reads the region's geometry with the store's values.
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("2")]);
    let g = geometry(&zarr);
    let (il0, xl0) = (
        g["inlines"]["first"].as_i64().unwrap(),
        g["crosslines"]["first"].as_i64().unwrap(),
    );
    let t0 = g["samples"]["start"].as_f64().unwrap();
    let dt = g["samples"]["interval_us"].as_f64().unwrap() / 1000.0;
    let region = format!(
        "{}:{},{}:{},{}:{}",
        il0 + 2,
        il0 + 11,
        xl0 + 5,
        xl0 + 25,
        t0 + 3.0 * dt,
        t0 + 30.0 * dt
    );
    // Level 1: headers built from the geometry, every other line, samples at their centres.
    let coarse = dir.path().join("level1.sgy");
    seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("segy"),
        os("--level"),
        os("1"),
        os("-o"),
        coarse.as_os_str(),
    ]);
    let raw = dump(
        &zarr,
        "amplitude",
        1,
        [0; 3],
        [35, 40, 45],
        &dir.path().join("level1.f32"),
    );
    check_region(
        &python,
        &coarse,
        &raw,
        [il0, xl0],
        t0 + 0.5 * dt,
        [35, 40, 45],
    );
    for array in ["occlusion", "amplitude"] {
        let out = dir.path().join(format!("{array}-cut.sgy"));
        seisocc_ok(&[
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("segy"),
            os("--arrays"),
            os(array),
            os("--region"),
            os(&region),
            os("-o"),
            out.as_os_str(),
        ]);
        let raw = dump(
            &zarr,
            array,
            0,
            [2, 5, 3],
            [10, 21, 28],
            &dir.path().join(format!("{array}-cut.f32")),
        );
        check_region(
            &python,
            &out,
            &raw,
            [il0 + 2, xl0 + 5],
            t0 + 3.0 * dt,
            [10, 21, 28],
        );
    }
}

/// segyio reads `file` as the region of `shape` starting at lines `first` and time `t0`, with
/// the values of `raw`.
fn check_region(
    python: &Path,
    file: &Path,
    raw: &Path,
    first: [i64; 2],
    t0: f64,
    shape: [usize; 3],
) {
    let code = format!(
        "import segyio, numpy as np\nf = segyio.open({file:?}, 'r')\nc = segyio.tools.cube(f)\nw = np.fromfile({raw:?}, dtype='<f4').reshape(c.shape)\nassert c.shape == {shape:?}, c.shape\nassert f.ilines[0] == {} and f.xlines[0] == {}, (f.ilines, f.xlines)\nassert abs(f.samples[0] - {t0}) < 1e-6, f.samples[:3]\nassert np.array_equal(c.view(np.uint32), w.view(np.uint32))\nprint('ok')",
        first[0], first[1],
        file = file.display().to_string(),
        raw = raw.display().to_string(),
        shape = (shape[0], shape[1], shape[2]),
    );
    let out = std::process::Command::new(python)
        .args(["-c", &code])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "segyio reading {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn raw_export_and_import_round_trip_with_subvolumes() {
    let dir = tempfile::tempdir().unwrap();
    let (_, zarr) = survey(dir.path(), "r", "channel", "30,40,50", "ieee");
    let raw = dir.path().join("r.raw");
    seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("raw"),
        os("-o"),
        raw.as_os_str(),
    ]);
    let want = std::fs::read(dump(
        &zarr,
        "amplitude",
        0,
        [0; 3],
        [30, 40, 50],
        &dir.path().join("r.f32"),
    ))
    .unwrap();
    assert!(
        std::fs::read(&raw).unwrap() == want,
        "RAW is the store's voxels in C order"
    );
    let side: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.raw.json")).unwrap()).unwrap();
    assert_eq!(side["dims"], json!([30, 40, 50]));
    assert_eq!(side["geometry"]["inlines"], geometry(&zarr)["inlines"].clone().as_object().map(|o| json!({"first": o["first"], "last": o["last"], "step": o["step"], "count": o["count"]})).unwrap());
    // Round trip through the sidecar: the same voxels, the same geometry.
    let back = dir.path().join("back.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("-o"),
        back.as_os_str(),
    ]);
    let again = dir.path().join("again.raw");
    seisocc_ok(&[
        os("export"),
        back.as_os_str(),
        os("--format"),
        os("raw"),
        os("-o"),
        again.as_os_str(),
    ]);
    assert!(std::fs::read(&again).unwrap() == want);
    assert_eq!(geometry(&back)["samples"], geometry(&zarr)["samples"]);
    // A subvolume, from --dims alone (no sidecar), of u8 samples.
    let bytes: Vec<u8> = (0..6 * 7 * 8).map(|n| (n % 251) as u8).collect();
    let u8raw = dir.path().join("cube.u8");
    std::fs::write(&u8raw, &bytes).unwrap();
    let part = dir.path().join("part.zarr");
    seisocc_ok(&[
        os("import-raw"),
        u8raw.as_os_str(),
        os("--dims"),
        os("6,7,8"),
        os("--dtype"),
        os("u8"),
        os("--subvolume"),
        os("1:3,,2:5"),
        os("-o"),
        part.as_os_str(),
    ]);
    let v = Store::open_any(&part).unwrap().volume("amplitude").unwrap();
    let got = v.read_region(0, [0; 3], [3, 7, 4]).unwrap();
    for ((i, j, k), &x) in got.indexed_iter() {
        assert_eq!(x, bytes[((i + 1) * 7 + j) * 8 + k + 2] as f32);
    }
    // A size that does not match the dims is refused before anything is written.
    let out = seisocc()
        .args([
            os("import-raw"),
            u8raw.as_os_str(),
            os("--dims"),
            os("6,7,9"),
            os("--dtype"),
            os("u8"),
            os("-o"),
            dir.path().join("bad.zarr").as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("336 bytes"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!dir.path().join("bad.zarr").exists());
}

#[test]
fn bad_requests_are_clear_errors_and_leave_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    let (_, zarr) = survey(dir.path(), "b", "layers", "20,20,30", "ieee");
    let out = dir.path().join("out.vdb");
    let run = |extra: &[&OsStr]| {
        let mut args = vec![
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("vdb"),
            os("-o"),
            out.as_os_str(),
        ];
        args.extend_from_slice(extra);
        seisocc().args(args).output().unwrap()
    };
    for (extra, says) in [
        (vec![os("--arrays"), os("nosuch")], "no array 'nosuch'"),
        (
            vec![os("--arrays"), os("visibility")],
            "no occlusion volume 'occlusion'",
        ),
        (vec![os("--level"), os("9")], "--level 9"),
        (vec![os("--ibm")], "--ibm applies to --format segy"),
    ] {
        let o = run(&extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(says), "{extra:?}: {err}");
        assert!(!out.exists());
    }
    let nowhere = dir.path().join("no/such/dir/out.vdb");
    let o = seisocc()
        .args([
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("segy"),
            os("-o"),
            nowhere.as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is not a directory"));
    // An existing output is kept: refused without --overwrite, and untouched by a failed export.
    std::fs::write(&out, b"precious").unwrap();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
    // Amplitudes beyond half floats' range are refused after the file was started.
    let store = Store::open_any(&zarr).unwrap();
    let v = store.volume("amplitude").unwrap();
    let mut col = v.read_region(0, [0; 3], [20, 20, 30]).unwrap();
    col[[3, 4, 5]] = 1.0e6;
    v.write_column(0, [0, 0], col.view()).unwrap();
    let o = run(&[os("--half"), os("--overwrite")]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("half float"));
    assert_eq!(std::fs::read(&out).unwrap(), b"precious");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "partial files left: {left:?}");
    // With --overwrite and a good request, it is replaced.
    let o = run(&[os("--overwrite")]);
    assert!(o.status.success());
    assert_eq!(
        &std::fs::read(&out).unwrap()[..8],
        &0x5644_4220i64.to_le_bytes()
    );
}

#[test]
fn uniform_leaves_and_blocks_are_tiles_that_openvdb_reads_back() {
    let test = "uniform_leaves_and_blocks_are_tiles_that_openvdb_reads_back";
    let Some(python) = common::openvdb_python(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // 136 × 130 × 140 u8: one whole 128³ block of 7 (a tile of the upper node), two leaves of 3
    // (tiles of their lower node), a ramp elsewhere.
    let dims = [136usize, 130, 140];
    let mut bytes = vec![0u8; dims.iter().product()];
    for i in 0..dims[0] {
        for j in 0..dims[1] {
            for k in 0..dims[2] {
                let v = if i < 128 && j < 128 && k < 128 {
                    7
                } else if i >= 128 && j < 16 && k < 8 {
                    3
                } else {
                    ((i + 2 * j + 3 * k) % 200) as u8
                };
                bytes[(i * dims[1] + j) * dims[2] + k] = v;
            }
        }
    }
    let raw = dir.path().join("tiles.u8");
    std::fs::write(&raw, &bytes).unwrap();
    let zarr = dir.path().join("tiles.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os("136,130,140"),
        os("--dtype"),
        os("u8"),
        os("--spacing"),
        os("12.5,25,4"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    let vdb = dir.path().join("tiles.vdb");
    let summary: Value = serde_json::from_str(&seisocc_ok(&[
        os("export"),
        zarr.as_os_str(),
        os("--format"),
        os("vdb"),
        os("-o"),
        vdb.as_os_str(),
        os("--json"),
    ]))
    .unwrap();
    assert_eq!(summary["grids"][0]["tiles"], 3, "{summary}");
    let f32s = dump(
        &zarr,
        "amplitude",
        0,
        [0; 3],
        dims,
        &dir.path().join("tiles.f32"),
    );
    // Spacing 12.5 × 25 × 4 (ms) from the origin, without survey coordinates.
    let far = [135.0 * 12.5, 129.0 * 25.0, 139.0 * 4.0];
    let expect = json!({"grids": [{"name": "amplitude", "raw": f32s, "lo": [0, 0, 0], "shape": dims, "class": "unknown"}], "corners": [[[0, 0, 0], [0.0, 0.0, 0.0]], [[135, 129, 139], far]]});
    let e = dir.path().join("tiles.json");
    std::fs::write(&e, expect.to_string()).unwrap();
    common::run_oracle(&python, "vdb_check.py", &[vdb.as_os_str(), e.as_os_str()]);
}
