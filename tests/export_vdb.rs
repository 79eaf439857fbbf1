//! `seisocc export --format vdb` checked by the real OpenVDB library: pyopenvdb reads every grid
//! bit for bit, vdb_print lists them, and a C++ program runs OpenVDB's own box filter on the
//! exported visibility to check the box occlusion.

mod common;
#[path = "common/export.rs"]
mod export_common;

use std::path::PathBuf;

use serde_json::{json, Value};

use bricks::Store;
use common::seisocc_ok;
use export_common::{corners, dump, dump_amplitude, export, geometry, line_corners, os, survey};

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
        let vdb = dir.path().join(format!("{name}.vdb"));
        export(&zarr, "vdb", &vdb, &[]);
        let (g, shape, raw) = dump_amplitude(&zarr, dir.path(), name);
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
    export(&zarr, "vdb", &vdb, &["--region", &region]);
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
    export(&zarr, "vdb", &vdb, &["--level", "1"]);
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
        export(&zarr, "vdb", &vdb, &["--arrays", &arrays]);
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
    let summary: Value = serde_json::from_str(&export(&zarr, "vdb", &vdb, &["--json"])).unwrap();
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

#[test]
fn a_grid_across_two_upper_nodes_reads_back() {
    let test = "a_grid_across_two_upper_nodes_reads_back";
    let Some(python) = common::openvdb_python(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // 4200 samples: the root holds two 4096³ internal nodes along z.
    let dims = [3usize, 2, 4200];
    let bytes: Vec<u8> = (0..dims.iter().product::<usize>())
        .map(|n| (n % 251) as u8)
        .collect();
    let raw = dir.path().join("thin.u8");
    std::fs::write(&raw, &bytes).unwrap();
    let zarr = dir.path().join("thin.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os("3,2,4200"),
        os("--dtype"),
        os("u8"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    let vdb = dir.path().join("thin.vdb");
    export(&zarr, "vdb", &vdb, &["--compression", "none"]);
    let f32s = dump(
        &zarr,
        "amplitude",
        0,
        [0; 3],
        dims,
        &dir.path().join("thin.f32"),
    );
    let expect = json!({"grids": [{"name": "amplitude", "raw": f32s, "lo": [0, 0, 0], "shape": dims, "class": "unknown"}], "corners": [[[0, 0, 0], [0.0, 0.0, 0.0]], [[2, 1, 4199], [2.0, 1.0, 4199.0]]]});
    let e = dir.path().join("thin.json");
    std::fs::write(&e, expect.to_string()).unwrap();
    common::run_oracle(&python, "vdb_check.py", &[vdb.as_os_str(), e.as_os_str()]);
}
