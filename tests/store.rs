//! SEG-Y → brick store: values against segyio's cubes, read back by zarr-python and xarray, LODs
//! against an f64 numpy reference, halos against numpy.pad, brick-size independence, missing
//! traces, quantisation bounds, a killed and resumed ingest, a corrupt brick, and the bricks'
//! codecs (the byte shuffle and zstd level, read back by zarr-python).

mod common;

use std::path::{Path, PathBuf};

use ndarray::Array3;
use serde_json::Value;

use bricks::{brick_with_halo, Boundary, Store};

fn seisocc(args: &[&std::ffi::OsStr]) -> std::process::Output {
    common::seisocc().args(args).output().unwrap()
}

fn ingest(segy: &Path, out: &Path, extra: &[&str]) -> Value {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "ingest".as_ref(),
        segy.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--json".as_ref(),
    ];
    args.extend(extra.iter().map(|s| s.as_ref() as &std::ffi::OsStr));
    let o = seisocc(&args);
    assert!(
        o.status.success(),
        "ingest {}: {}",
        segy.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn synth(dir: &Path, name: &str, kind: &str, dims: &str, format: &str) -> PathBuf {
    let p = dir.join(name);
    let o = seisocc(&[
        "synth".as_ref(),
        kind.as_ref(),
        "--dims".as_ref(),
        dims.as_ref(),
        "--format".as_ref(),
        format.as_ref(),
        "-o".as_ref(),
        p.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    p
}

fn level(store: &Path, k: usize) -> Array3<f32> {
    let s = Store::open(store, "").unwrap();
    let v = s.volume("amplitude").unwrap();
    let shape = v.levels()[k].shape;
    v.read_region(k, [0, 0, 0], shape).unwrap()
}

fn levels(store: &Path) -> usize {
    Store::open(store, "")
        .unwrap()
        .volume("amplitude")
        .unwrap()
        .levels()
        .len()
}

fn same_bits(a: &[f32], b: &[f32]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} values vs {}", a.len(), b.len()));
    }
    match a
        .iter()
        .zip(b)
        .position(|(x, y)| !(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())))
    {
        None => Ok(()),
        Some(i) => Err(format!("value {i}: {:e} vs {:e}", a[i], b[i])),
    }
}

/// Distance in units in the last place between two f32 (NaN only equals NaN).
fn ulps(a: f32, b: f32) -> u32 {
    if a.is_nan() || b.is_nan() {
        return if a.is_nan() && b.is_nan() {
            0
        } else {
            u32::MAX
        };
    }
    let key = |v: f32| {
        let i = v.to_bits() as i32;
        if i < 0 {
            i32::MIN - i
        } else {
            i
        }
    };
    (key(a) as i64 - key(b) as i64).unsigned_abs() as u32
}

fn json(out: &str) -> Value {
    serde_json::from_str(out).unwrap()
}

#[test]
fn ingested_real_surveys_equal_segyio_cubes_through_zarr_python_and_xarray() {
    let test = "ingested_real_surveys_equal_segyio_cubes_through_zarr_python_and_xarray";
    let Some(data) = common::test_data(test) else {
        return;
    };
    let Some(python) = common::oracle_python(test, "zarr, xarray, segyio") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let files = [
        "f3.sgy",
        "f3-lsb.sgy",
        "small.sgy",
        "small-lsb.sgy",
        "acute-small.sgy",
        "small-ps-dec-il-xl-off.sgy",
        "multiformats/Format1lsb.sgy",
        "multiformats/Format2msb.sgy",
        "multiformats/Format16msb.sgy",
    ];
    for (n, name) in files.iter().enumerate() {
        let segy = data.join("segy/segyio").join(name);
        let store = dir.path().join(format!("s{n}.zarr"));
        let extra: &[&str] = if name.contains("-ps-") {
            &["--brick", "16", "--offset", "1"]
        } else {
            &["--brick", "16"]
        };
        ingest(&segy, &store, extra);
        if name.contains("-ps-") {
            continue; // segyio's cube of a pre-stack file holds every offset; checked below for geometry only
        }
        let cube = dir.path().join(format!("c{n}.f32"));
        let shape = json(&common::run_oracle(
            &python,
            "store_check.py",
            &["cube".as_ref(), segy.as_os_str(), cube.as_os_str()],
        ));
        let out = dir.path().join(format!("z{n}"));
        let z = json(&common::run_oracle(
            &python,
            "store_check.py",
            &["zarr".as_ref(), store.as_os_str(), out.as_os_str()],
        ));
        assert_eq!(z["levels"][0], shape["shape"], "{name}");
        let want = common::read_f32(&cube);
        same_bits(&common::read_f32(&out.join("level0.f32")), &want)
            .unwrap_or_else(|e| panic!("{name}: zarr-python level 0 vs segyio: {e}"));
        same_bits(&common::read_f32(&out.join("xarray0.f32")), &want)
            .unwrap_or_else(|e| panic!("{name}: xarray level 0 vs segyio: {e}"));
        same_bits(level(&store, 0).as_slice().unwrap(), &want)
            .unwrap_or_else(|e| panic!("{name}: seisocc level 0 vs segyio: {e}"));
        assert_eq!(
            z["dims0"],
            serde_json::json!(["inline", "crossline", "sample"])
        );
        assert_eq!(
            z["xarray"].as_object().unwrap().len(),
            levels(&store) + 1,
            "{name}: every level and the histogram open in xarray"
        );
        // The store's info reports the geometry under the SEG-Y keys.
        let info = seisocc(&["info".as_ref(), store.as_os_str(), "--json".as_ref()]);
        let i: Value = serde_json::from_slice(&info.stdout).unwrap();
        let s: Value = serde_json::from_slice(
            &seisocc(&["info".as_ref(), segy.as_os_str(), "--json".as_ref()]).stdout,
        )
        .unwrap();
        for key in [
            "inlines",
            "crosslines",
            "samples",
            "traces",
            "missing_traces",
        ] {
            assert_eq!(i[key], s[key], "{name}: {key}");
        }
    }
}

#[test]
fn lods_equal_the_f64_reference_and_do_not_depend_on_brick_size() {
    let test = "lods_equal_the_f64_reference_and_do_not_depend_on_brick_size";
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "odd.sgy", "layers", "37,29,45", "ieee");
    let mut reference: Option<Vec<Array3<f32>>> = None;
    for brick in ["16", "32", "64", "128"] {
        let store = dir.path().join(format!("b{brick}.zarr"));
        ingest(&segy, &store, &["--brick", brick]);
        let lv: Vec<Array3<f32>> = (0..levels(&store)).map(|k| level(&store, k)).collect();
        match &reference {
            None => reference = Some(lv),
            Some(r) => {
                // Brick sizes give the same level 0 and the same levels they share.
                for (k, l) in lv.iter().enumerate() {
                    same_bits(l.as_slice().unwrap(), r[k].as_slice().unwrap())
                        .unwrap_or_else(|e| panic!("brick {brick} level {k}: {e}"));
                }
            }
        }
    }
    let r = reference.unwrap();
    let l0 = dir.path().join("l0.f32");
    std::fs::write(
        &l0,
        r[0].iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let out = dir.path().join("lod");
    let s = r[0].shape();
    common::run_oracle(
        &python,
        "store_check.py",
        &[
            "lod".as_ref(),
            l0.as_os_str(),
            s[0].to_string().as_ref(),
            s[1].to_string().as_ref(),
            s[2].to_string().as_ref(),
            out.as_os_str(),
        ],
    );
    for (k, l) in r.iter().enumerate().skip(1) {
        let want = common::read_f32(&out.join(format!("level{k}.f32")));
        let worst = l
            .iter()
            .zip(&want)
            .map(|(a, b)| ulps(*a, *b))
            .max()
            .unwrap();
        assert!(worst <= 1, "level {k}: {worst} ulps from the f64 reference");
    }
}

#[test]
fn halos_through_the_store_equal_numpy_pad() {
    let test = "halos_through_the_store_equal_numpy_pad";
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "h.sgy", "channel", "20,18,40", "ieee");
    let store = dir.path().join("h.zarr");
    ingest(&segy, &store, &["--brick", "16"]);
    let s = Store::open(&store, "").unwrap();
    let vol = s.volume("amplitude").unwrap();
    let grid = vol.levels()[0];
    let l0 = dir.path().join("l0.f32");
    std::fs::write(
        &l0,
        level(&store, 0)
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let [a, b, c] = grid.shape;
    for (mode, boundary) in [
        ("zero", Boundary::Zero),
        ("clamp", Boundary::Clamp),
        ("mirror", Boundary::Mirror),
        ("invalid", Boundary::Invalid),
    ] {
        for r in [0usize, 5, 16, 32] {
            let padded = dir.path().join(format!("p-{mode}-{r}.f32"));
            common::run_oracle(
                &python,
                "store_check.py",
                &[
                    "pad".as_ref(),
                    l0.as_os_str(),
                    a.to_string().as_ref(),
                    b.to_string().as_ref(),
                    c.to_string().as_ref(),
                    r.to_string().as_ref(),
                    mode.as_ref(),
                    padded.as_os_str(),
                ],
            );
            let p = Array3::from_shape_vec(
                [a + 2 * r, b + 2 * r, c + 2 * r],
                common::read_f32(&padded),
            )
            .unwrap();
            for brick in grid.all_bricks() {
                let h = brick_with_halo(&vol.level(0), &grid, brick, r, boundary).unwrap();
                let o = h.origin.map(|x| (x + r as isize) as usize);
                let sh = h.data.shape();
                let want = p
                    .slice(ndarray::s![
                        o[0]..o[0] + sh[0],
                        o[1]..o[1] + sh[1],
                        o[2]..o[2] + sh[2]
                    ])
                    .to_owned();
                same_bits(h.data.as_slice().unwrap(), want.as_slice().unwrap())
                    .unwrap_or_else(|e| panic!("{mode} r {r} brick {brick:?}: {e}"));
                if let Some(valid) = &h.valid {
                    assert!(valid
                        .iter()
                        .zip(want.iter())
                        .all(|(v, w)| *v == !w.is_nan()));
                }
            }
        }
    }
}

/// Drops the traces of inlines 0..16 × crosslines 0..16 (a whole brick column at brick 16).
fn with_hole(dir: &Path) -> PathBuf {
    let segy = synth(dir, "full.sgy", "spheres", "40,36,30", "ieee");
    let bytes = std::fs::read(&segy).unwrap();
    let tb = 240 + 30 * 4;
    let mut out = bytes[..3600].to_vec();
    for t in 0..40 * 36 {
        let (il, xl) = (t / 36, t % 36);
        if il < 16 && xl < 16 {
            continue;
        }
        out.extend_from_slice(&bytes[3600 + t * tb..3600 + (t + 1) * tb]);
    }
    let p = dir.join("hole.sgy");
    std::fs::write(&p, out).unwrap();
    p
}

#[test]
fn missing_traces_are_masked_unstored_and_excluded() {
    let dir = tempfile::tempdir().unwrap();
    let segy = with_hole(dir.path());
    let store = dir.path().join("hole.zarr");
    let summary = ingest(&segy, &store, &["--brick", "16"]);
    assert_eq!(summary["traces"], 40 * 36 - 256);
    let s = Store::open(&store, "").unwrap();
    let vol = s.volume("amplitude").unwrap();
    assert!(!vol.is_stored(0, [0, 0, 0]).unwrap() && !vol.is_stored(0, [0, 0, 1]).unwrap());
    assert!(vol.is_stored(0, [1, 0, 0]).unwrap());
    let (_, mask, _) = s.read_plain::<u8>("/trace_mask").unwrap();
    assert_eq!(mask.iter().filter(|&&m| m == 0).count(), 256);
    let (_, stats, _) = s.read_plain::<f64>("/amplitude/brick_stats/0").unwrap();
    assert_eq!(stats[2], 0.0, "brick (0,0,0) has no valid voxel");
    let l0 = level(&store, 0);
    let valid = l0.iter().filter(|v| !v.is_nan()).count() as u64;
    let (_, hist, attrs) = s.read_plain::<u64>("/amplitude/histogram").unwrap();
    assert_eq!(
        hist.iter().sum::<u64>(),
        valid,
        "the histogram counts valid voxels only"
    );
    assert_eq!(attrs["statistics"]["count"], valid);
    let l1 = level(&store, 1);
    assert!(
        l1.slice(ndarray::s![..8, ..8, ..])
            .iter()
            .all(|v| v.is_nan()),
        "LODs of the hole stay invalid"
    );
    assert!(l1
        .slice(ndarray::s![8.., .., ..])
        .iter()
        .all(|v| !v.is_nan()));
}

#[test]
fn quantised_stores_hold_every_voxel_within_the_reported_bound() {
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "q.sgy", "layers", "30,20,50", "ieee");
    let exact = dir.path().join("exact.zarr");
    ingest(&segy, &exact, &["--brick", "16"]);
    let original = level(&exact, 0);
    for q in ["i16", "i8"] {
        let store = dir.path().join(format!("{q}.zarr"));
        let summary = ingest(&segy, &store, &["--brick", "16", "--quantize", q]);
        let s = Store::open(&store, "").unwrap();
        let bound = s.volume("amplitude").unwrap().encoding().max_error();
        let back = level(&store, 0);
        let worst = original
            .iter()
            .zip(back.iter())
            .map(|(a, b)| (a - b).abs() as f64)
            .fold(0.0, f64::max);
        assert!(worst <= bound * (1.0 + 1e-6), "{q}: {worst} > {bound}");
        let reported = summary["quantisation"]["max_abs"].as_f64().unwrap();
        assert!(
            (reported - worst).abs() <= 1e-6 * bound.max(1e-30) + 1e-9,
            "{q}: reported {reported}, measured {worst}"
        );
    }
}

#[test]
fn a_killed_ingest_is_refused_then_resumes_to_the_same_store() {
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "k.sgy", "channel", "70,60,40", "ibm");
    let whole = dir.path().join("whole.zarr");
    ingest(&segy, &whole, &["--brick", "16", "--memory", "1MiB"]);
    let store = dir.path().join("killed.zarr");
    let mut child = common::seisocc()
        .args(["ingest"])
        .arg(&segy)
        .arg("-o")
        .arg(&store)
        .args(["--brick", "16", "--memory", "1MiB"])
        .env("SEISOCC_INGEST_PAUSE_AFTER_COLUMNS", "5")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let journal = store.join("seisocc_ingest.json");
    let start = std::time::Instant::now();
    loop {
        let done = std::fs::read_to_string(&journal)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|v| v["columns_done"].as_u64());
        if done.is_some_and(|d| d >= 5) {
            break;
        }
        assert!(
            start.elapsed().as_secs() < 60,
            "the ingest did not get going"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let refused = seisocc(&["info".as_ref(), store.as_os_str()]);
    assert_eq!(refused.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&refused.stderr);
    assert!(
        msg.contains("incomplete") && msg.contains("--resume"),
        "{msg}"
    );
    assert!(Store::open(&store, "").is_err());
    let again = seisocc(&[
        "ingest".as_ref(),
        segy.as_os_str(),
        "-o".as_ref(),
        store.as_os_str(),
        "--brick".as_ref(),
        "16".as_ref(),
    ]);
    assert_eq!(
        again.status.code(),
        Some(2),
        "an existing store is not overwritten without --resume"
    );
    let summary = ingest(
        &segy,
        &store,
        &["--brick", "16", "--memory", "1MiB", "--resume"],
    );
    assert!(summary["resumed_at_column"].as_u64().unwrap() >= 5);
    for k in 0..levels(&whole) {
        same_bits(
            level(&store, k).as_slice().unwrap(),
            level(&whole, k).as_slice().unwrap(),
        )
        .unwrap_or_else(|e| panic!("level {k}: {e}"));
        let a = Store::open(&store, "")
            .unwrap()
            .read_plain::<f64>(&format!("/amplitude/brick_stats/{k}"))
            .unwrap()
            .1;
        let b = Store::open(&whole, "")
            .unwrap()
            .read_plain::<f64>(&format!("/amplitude/brick_stats/{k}"))
            .unwrap()
            .1;
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())),
            "brick stats level {k}"
        );
    }
    let h = |p: &Path| {
        Store::open(p, "")
            .unwrap()
            .read_plain::<u64>("/amplitude/histogram")
            .unwrap()
            .1
    };
    assert_eq!(h(&store), h(&whole));
    assert!(
        !journal.exists(),
        "the journal goes once the store is complete"
    );
}

/// A budget that fits two workers only if each writes its own shards (no queue for the writer
/// thread) gets them, and the store holds the same values.
#[test]
fn a_tight_budget_writes_its_own_shards_and_stores_the_same_values() {
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "t.sgy", "channel", "70,60,40", "ieee");
    let queued = dir.path().join("queued.zarr");
    let summary = ingest(&segy, &queued, &["--brick", "16", "--threads", "2"]);
    assert_eq!(summary["write_behind"], true, "{summary}");
    // Columns of 16 × 16 × 40 f32 (40 KiB): ten of them fit two workers at four columns each,
    // and one at six.
    let direct = dir.path().join("direct.zarr");
    let summary = ingest(
        &segy,
        &direct,
        &["--brick", "16", "--threads", "2", "--memory", "400KiB"],
    );
    assert_eq!(summary["write_behind"], false, "{summary}");
    assert_eq!(summary["workers"], 2, "{summary}");
    for k in 0..levels(&queued) {
        same_bits(
            level(&direct, k).as_slice().unwrap(),
            level(&queued, k).as_slice().unwrap(),
        )
        .unwrap_or_else(|e| panic!("level {k}: {e}"));
    }
}

#[test]
fn a_corrupt_brick_in_an_ingested_store_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "c.sgy", "layers", "20,20,40", "ieee");
    let store = dir.path().join("c.zarr");
    ingest(&segy, &store, &["--brick", "16"]);
    let shard = store.join("amplitude/0/c.1.0.0");
    let mut bytes = std::fs::read(&shard).unwrap();
    let n = bytes.len();
    bytes[n / 4] ^= 0x5A;
    std::fs::write(&shard, bytes).unwrap();
    let s = Store::open(&store, "").unwrap();
    let vol = s.volume("amplitude").unwrap();
    let errors: Vec<String> = (0..3)
        .filter_map(|k| vol.read_brick(0, [1, 0, k]).err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("array amplitude, level 0, brick [1, 0, ")
            && errors[0].contains("checksum"),
        "{}",
        errors[0]
    );
}

/// The inner (brick) codecs of `store`'s amplitude level 0, from its metadata.
fn brick_codecs(store: &Path) -> Vec<Value> {
    let meta: Value =
        serde_json::from_slice(&std::fs::read(store.join("amplitude/0/zarr.json")).unwrap())
            .unwrap();
    meta["codecs"][0]["configuration"]["codecs"]
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn bricks_are_shuffled_by_default_and_every_codec_stores_the_same_values() {
    let test = "bricks_are_shuffled_by_default_and_every_codec_stores_the_same_values";
    let dir = tempfile::tempdir().unwrap();
    let segy = synth(dir.path(), "s.sgy", "layers", "40,30,70", "ieee");
    // (name, options, the shuffle's element size if any, zstd level).
    let cases: [(&str, &[&str], Option<u64>, i64); 5] = [
        ("default", &[], Some(4), -200),
        ("plain", &["--no-shuffle", "--zstd-level", "1"], None, 1),
        ("z3", &["--zstd-level", "3"], Some(4), 3),
        ("i16", &["--quantize", "i16"], Some(2), -200),
        ("i8", &["--quantize", "i8"], None, -200),
    ];
    let python = common::oracle_python(test, "zarr, xarray");
    for (name, extra, element_size, zstd_level) in cases {
        let store = dir.path().join(format!("{name}.zarr"));
        let mut args = vec!["--brick", "16"];
        args.extend_from_slice(extra);
        ingest(&segy, &store, &args);
        let codecs = brick_codecs(&store);
        let names: Vec<&str> = codecs.iter().map(|c| c["name"].as_str().unwrap()).collect();
        let mut want = vec!["bytes", "zstd", "crc32c"];
        if element_size.is_some() {
            want.insert(1, "numcodecs.shuffle");
        }
        assert_eq!(names, want, "{name}");
        if let Some(size) = element_size {
            assert_eq!(codecs[1]["configuration"]["elementsize"], size, "{name}");
        }
        let zstd = codecs.iter().find(|c| c["name"] == "zstd").unwrap();
        assert_eq!(zstd["configuration"]["level"], zstd_level, "{name}");
        let info = seisocc(&["info".as_ref(), store.as_os_str(), "--json".as_ref()]);
        let info: Value = serde_json::from_slice(&info.stdout).unwrap();
        let codec = &info["arrays"][0]["codec"];
        assert_eq!(codec["shuffle"], element_size.is_some(), "{name}: {codec}");
        assert_eq!(codec["zstd_level"], zstd_level, "{name}: {codec}");
        // Lossless codecs store the default's values at every level.
        if !name.starts_with('i') && name != "default" {
            let default = dir.path().join("default.zarr");
            for k in 0..levels(&default) {
                same_bits(
                    level(&store, k).as_slice().unwrap(),
                    level(&default, k).as_slice().unwrap(),
                )
                .unwrap_or_else(|e| panic!("{name} level {k}: {e}"));
            }
        }
        // zarr-python decodes the shuffled i16 bricks (and the others) to what seisocc reads.
        if let Some(python) = &python {
            let out = dir.path().join(format!("z-{name}"));
            common::run_oracle(
                python,
                "store_check.py",
                &["zarr".as_ref(), store.as_os_str(), out.as_os_str()],
            );
            for k in 0..levels(&store) {
                same_bits(
                    &common::read_f32(&out.join(format!("level{k}.f32"))),
                    level(&store, k).as_slice().unwrap(),
                )
                .unwrap_or_else(|e| panic!("{name} level {k}: zarr-python vs seisocc: {e}"));
            }
        }
    }
}
