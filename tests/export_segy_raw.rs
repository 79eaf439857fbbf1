//! `seisocc export --format segy|raw` checked by segyio and by round trips through
//! `import-raw`, and export's handling of bad requests.

mod common;
#[path = "common/export.rs"]
mod export_common;

use std::ffi::OsStr;
use std::path::Path;

use serde_json::{json, Value};

use bricks::Store;
use common::{seisocc, seisocc_ok};
use export_common::{dump, dump_amplitude, export, geometry, os, survey};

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
        let summary: Value =
            serde_json::from_str(&export(&zarr, "segy", &ieee, &["--json"])).unwrap();
        assert_eq!(summary["segy"]["headers"], "source");
        let expect_sorting = if name.contains("xline") {
            "crossline"
        } else {
            "inline"
        };
        assert_eq!(summary["segy"]["sorting"], expect_sorting, "{name}");
        let (_, _, raw) = dump_amplitude(&zarr, dir.path(), &name);
        segy_compare(&python, &src, &ieee, endian, Some(&raw));
        let fmt = std::fs::read(&src).unwrap()[3224..3226].to_vec();
        let is_ibm = fmt == [0, 1] || fmt == [1, 0];
        if is_ibm {
            let ibm = dir.path().join(format!("{name}-ibm.sgy"));
            export(&zarr, "segy", &ibm, &["--ibm"]);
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
    export(&zarr, "segy", &out, &[]);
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
    export(&zarr, "raw", &raw, &[]);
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
    export(&back, "raw", &again, &[]);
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
    // A volume whose computation did not finish is refused.
    let occ = dir.path().join("occ.sgy");
    seisocc_ok(&[os("occlusion"), zarr.as_os_str(), os("--radius"), os("1")]);
    let store = Store::open_any(&zarr).unwrap();
    let mut attrs = store.volume("occlusion").unwrap().attributes().clone();
    attrs.insert("state".into(), json!("computing"));
    store
        .set_volume_attributes("occlusion", attrs.clone())
        .unwrap();
    let o = seisocc()
        .args([
            os("export"),
            zarr.as_os_str(),
            os("--format"),
            os("segy"),
            os("--arrays"),
            os("occlusion"),
            os("-o"),
            occ.as_os_str(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not complete"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!occ.exists());
    attrs.insert("state".into(), json!("complete"));
    store.set_volume_attributes("occlusion", attrs).unwrap();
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
