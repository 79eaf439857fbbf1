//! The occlusion spectrum against numpy.histogram2d on stores built with the bricks API (a shape
//! that is no multiple of the brick, NaN and infinite voxels, a missing trace, unstored bricks),
//! regions, the level the occlusion was computed at, the PNG and CSV files, and the command's
//! exit codes.

mod common;

use std::path::{Path, PathBuf};

use ndarray::{s, Array3};
use serde_json::{json, Map, Value};

use bricks::{BrickCodec, BrickGrid, Encoding, Store, VolumeSpec};
use seisocc::spectrum::{self, render, Spectrum, SpectrumError, SpectrumOptions};
use seisocc::store::region::VoxelRegion;

const SHAPE: [usize; 3] = [37, 21, 50];
const BRICK: usize = 16;
const RANGE: (f64, f64) = (-4.0, 4.5);

/// A uniform value in [0, 1) from a seed (splitmix64).
fn uniform(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

/// Amplitudes roughly normal (sum of four uniforms) over -6..6, some outside RANGE; occlusion
/// correlated with them, in [0, 1], with exact 0 and 1 at places; invalid voxels of every kind.
fn volumes(shape: [usize; 3], salt: u64) -> (Array3<f32>, Array3<f32>) {
    let mut amp = Array3::<f32>::zeros(shape);
    let mut occ = Array3::<f32>::zeros(shape);
    for ((i, j, k), a) in amp.indexed_iter_mut() {
        let n = (((i * shape[1] + j) * shape[2] + k) as u64) * 8 + salt;
        let g = (0..4).map(|q| uniform(n + q)).sum::<f64>() - 2.0;
        let v = g * 3.0;
        *a = v as f32;
        let o = (0.5 + 0.08 * v + 0.3 * (uniform(n + 5) - 0.5)).clamp(0.0, 1.0);
        occ[[i, j, k]] = o as f32;
    }
    for (n, (a, o)) in amp.iter_mut().zip(occ.iter_mut()).enumerate() {
        if n % 997 == 3 {
            *a = f32::NAN;
        }
        if n % 1499 == 7 {
            *o = f32::NAN;
        }
        if n % 1201 == 11 {
            *o = 1.0;
        }
        if n % 1301 == 13 {
            *o = 0.0;
        }
        if n % 1409 == 17 {
            *a = RANGE.1 as f32;
        }
    }
    amp[[0, 0, 1]] = f32::INFINITY;
    occ[[0, 0, 2]] = f32::NEG_INFINITY;
    amp[[1, 2, 3]] = RANGE.0 as f32;
    // A missing trace: invalid in both.
    amp.slice_mut(s![3, 4, ..]).fill(f32::NAN);
    occ.slice_mut(s![3, 4, ..]).fill(f32::NAN);
    (amp, occ)
}

fn geometry() -> Value {
    json!({
        "inlines": {"first": 1000, "last": 1072, "step": 2, "count": SHAPE[0]},
        "crosslines": {"first": 500, "last": 520, "step": 1, "count": SHAPE[1]},
        "samples": {"count": SHAPE[2], "interval_us": 4000.0, "start": 0.0},
    })
}

fn write_level(volume: &bricks::Volume, level: usize, data: &Array3<f32>, skip: &[[usize; 2]]) {
    let grid = volume.levels()[level];
    assert_eq!(data.shape(), grid.shape);
    let [bi, bj, _] = grid.bricks();
    for ci in 0..bi {
        for cj in 0..bj {
            if skip.contains(&[ci, cj]) {
                continue;
            }
            let e = grid.extent([ci, cj, 0]);
            volume
                .write_column(
                    level,
                    [ci, cj],
                    data.slice(s![e[0].0..e[0].1, e[1].0..e[1].1, ..]),
                )
                .unwrap();
        }
    }
}

/// One level's data of the built store.
struct Level {
    amp: Array3<f32>,
    occ: Array3<f32>,
}

/// A store with `amplitude` (levels 0 and 1 written) and, unless `occlusion_at` is None, an
/// `occlusion` volume computed at that level: column (2, 1) of level 0 is left out and brick
/// (1, 0, 1) is all invalid, so neither is stored.
fn build(dir: &Path, name: &str, occlusion_at: Option<usize>) -> (PathBuf, Vec<Level>) {
    build_with(dir, name, occlusion_at, Map::new())
}

/// `build`, with extra attributes for the occlusion volume's group.
fn build_with(
    dir: &Path,
    name: &str,
    occlusion_at: Option<usize>,
    extra: Map<String, Value>,
) -> (PathBuf, Vec<Level>) {
    let path = dir.join(name);
    let mut root = Map::new();
    root.insert("geometry".into(), geometry());
    let store = Store::create(&path, root).unwrap();
    let grid = BrickGrid::new(SHAPE, BRICK);
    let amplitude = store
        .create_volume(&VolumeSpec {
            name: "amplitude".into(),
            grid,
            encoding: Encoding::F32,
            codec: BrickCodec::default(),
            attributes: Map::new(),
        })
        .unwrap();
    let mut levels = Vec::new();
    for k in 0..2 {
        let (amp, mut occ) = volumes(grid.levels()[k].shape, k as u64 * 7919);
        if k == 0 {
            occ.slice_mut(s![16..32, 0..16, 16..32]).fill(f32::NAN);
            occ.slice_mut(s![32.., 16.., ..]).fill(f32::NAN);
        }
        write_level(&amplitude, k, &amp, &[]);
        levels.push(Level { amp, occ });
    }
    if let Some(at) = occlusion_at {
        let mut attrs = extra;
        attrs.insert(
            "occlusion".into(),
            json!({
                "input": "amplitude",
                "range": [RANGE.0, RANGE.1],
                "level": at,
                "mapping": "linear",
                "mask": {"kind": "box", "radius": [2, 2, 2]},
                "boundary": "zero",
                "algorithm": "prefix",
            }),
        );
        let occlusion = store
            .create_volume(&VolumeSpec {
                name: "occlusion".into(),
                grid,
                encoding: Encoding::F32,
                codec: BrickCodec::default(),
                attributes: attrs,
            })
            .unwrap();
        let skip: &[[usize; 2]] = if at == 0 { &[[2, 1]] } else { &[] };
        write_level(&occlusion, at, &levels[at].occ, skip);
    }
    store.mark_complete().unwrap();
    (path, levels)
}

fn dump(dir: &Path, name: &str, a: &Array3<f32>) -> PathBuf {
    let p = dir.join(name);
    let bytes: Vec<u8> = a.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&p, bytes).unwrap();
    p
}

/// numpy's histogram2d of one level (inside a voxel box of that level, if given).
fn oracle(
    python: &Path,
    dir: &Path,
    level: &Level,
    bins: usize,
    region: Option<VoxelRegion>,
) -> Value {
    let occ = dump(dir, "occ.f32", &level.occ);
    let amp = dump(dir, "amp.f32", &level.amp);
    let sh = level.occ.shape();
    let mut args: Vec<String> = vec![
        occ.display().to_string(),
        amp.display().to_string(),
        sh[0].to_string(),
        sh[1].to_string(),
        sh[2].to_string(),
        RANGE.0.to_string(),
        RANGE.1.to_string(),
        bins.to_string(),
        BRICK.to_string(),
    ];
    if let Some(r) = region {
        for a in 0..3 {
            args.push(r.lo[a].to_string());
            args.push(r.hi[a].to_string());
        }
    }
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|s| s.as_ref()).collect();
    serde_json::from_str(&common::run_oracle(python, "spectrum_check.py", &args)).unwrap()
}

fn compute(path: &Path, options: &SpectrumOptions) -> Result<Spectrum, SpectrumError> {
    let store = Store::open(path, "").unwrap();
    spectrum::compute(&store, options, &|_| {})
}

fn assert_matches(got: &Spectrum, want: &Value, what: &str) {
    let counts: Vec<u64> = serde_json::from_value(want["counts"].clone()).unwrap();
    assert_eq!(got.counts.len(), counts.len(), "{what}");
    if let Some(i) = (0..counts.len()).find(|&i| got.counts[i] != counts[i]) {
        let b = got.bins;
        panic!(
            "{what}: bin (intensity {}, occlusion {}): {} vs numpy {}",
            i % b,
            i / b,
            got.counts[i],
            counts[i]
        );
    }
    assert_eq!(
        got.voxels,
        want["voxels"].as_u64().unwrap(),
        "{what}: voxels"
    );
    assert_eq!(
        got.skipped_invalid,
        want["skipped_invalid"].as_u64().unwrap(),
        "{what}: skipped"
    );
    assert_eq!(got.counts.iter().sum::<u64>(), got.voxels, "{what}");
}

#[test]
fn spectrum_equals_numpy_histogram2d() {
    let test = "spectrum_equals_numpy_histogram2d";
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (path, levels) = build(dir.path(), "s.zarr", Some(0));
    // Power-of-two bin counts match numpy exactly by construction; 100 and 7 do on this data.
    for bins in [256, 64, 100, 7, 1] {
        let options = SpectrumOptions {
            bins,
            ..SpectrumOptions::default()
        };
        let got = compute(&path, &options).unwrap();
        assert_matches(
            &got,
            &oracle(&python, dir.path(), &levels[0], bins, None),
            &format!("bins {bins}"),
        );
        assert_eq!(got.level, 0);
        assert_eq!(got.range, RANGE);
        // 3 × 2 × 4 bricks: the 4 of column (2, 1) and brick (1, 0, 1) are not stored.
        assert_eq!(
            (got.bricks_read, got.bricks_missing),
            (19, 5),
            "bins {bins}"
        );
        assert!(got.voxels > 25_000 && got.skipped_invalid > 50, "{got:?}");
        assert_eq!(got.parameters["mapping"], "linear");
    }
}

#[test]
fn a_region_restricts_the_counts() {
    let test = "a_region_restricts_the_counts";
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (path, levels) = build(dir.path(), "s.zarr", Some(0));
    let region = VoxelRegion {
        lo: [5, 3, 10],
        hi: [30, 15, 41],
    };
    let options = SpectrumOptions {
        region: Some(region),
        ..SpectrumOptions::default()
    };
    let got = compute(&path, &options).unwrap();
    assert_matches(
        &got,
        &oracle(&python, dir.path(), &levels[0], 256, Some(region)),
        "region",
    );
    let all = compute(&path, &SpectrumOptions::default()).unwrap();
    assert!(
        got.voxels < all.voxels / 3 && got.voxels > 1000,
        "{} of {}",
        got.voxels,
        all.voxels
    );
    // A region inside the unstored column reads no brick.
    let none = VoxelRegion {
        lo: [33, 17, 0],
        hi: [37, 21, 50],
    };
    let empty = compute(
        &path,
        &SpectrumOptions {
            region: Some(none),
            ..SpectrumOptions::default()
        },
    )
    .unwrap();
    assert_eq!(
        (empty.voxels, empty.bricks_read, empty.bricks_missing),
        (0, 0, 4)
    );
    // The same region in survey units through the command.
    let o = common::seisocc()
        .arg("spectrum")
        .arg(&path)
        .arg("-o")
        .arg(dir.path().join("r.png"))
        .args(["--region", "1010:1058,514:503,40:160", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["voxels"].as_u64(), Some(got.voxels));
    assert_eq!(j["region"], json!({"lo": [5, 3, 10], "hi": [30, 15, 41]}));
    // Outside the volume.
    let bad = VoxelRegion {
        lo: [0, 0, 0],
        hi: [38, 1, 1],
    };
    let e = compute(
        &path,
        &SpectrumOptions {
            region: Some(bad),
            ..SpectrumOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(e, SpectrumError::RegionOutside { .. }) && e.is_bad_input(),
        "{e}"
    );
}

#[test]
fn the_level_the_occlusion_was_computed_at_is_read() {
    let test = "the_level_the_occlusion_was_computed_at_is_read";
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (path, levels) = build(dir.path(), "k1.zarr", Some(1));
    let got = compute(
        &path,
        &SpectrumOptions {
            bins: 32,
            ..SpectrumOptions::default()
        },
    )
    .unwrap();
    assert_eq!(got.level, 1);
    assert_matches(
        &got,
        &oracle(&python, dir.path(), &levels[1], 32, None),
        "level 1",
    );
    // A level-0 region counts the level-1 voxels that hold any of it.
    let region = VoxelRegion {
        lo: [5, 3, 10],
        hi: [30, 15, 41],
    };
    let options = SpectrumOptions {
        bins: 32,
        region: Some(region),
        ..SpectrumOptions::default()
    };
    let got = compute(&path, &options).unwrap();
    assert_eq!(
        region.at_level(1),
        VoxelRegion {
            lo: [2, 1, 5],
            hi: [15, 8, 21]
        }
    );
    let want = oracle(
        &python,
        dir.path(),
        &levels[1],
        32,
        Some(region.at_level(1)),
    );
    assert_matches(&got, &want, "level 1 region");
    for level in [0, 3] {
        let options = SpectrumOptions {
            level: Some(level),
            ..SpectrumOptions::default()
        };
        let e = compute(&path, &options).unwrap_err();
        assert!(
            matches!(e, SpectrumError::Level { .. }) && e.is_bad_input(),
            "{e}"
        );
        assert!(e.to_string().contains("k1.zarr"), "{e}");
    }
}

#[test]
fn bad_requests_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = build(dir.path(), "s.zarr", Some(0));
    for bins in [0, 4097] {
        let e = compute(
            &path,
            &SpectrumOptions {
                bins,
                ..SpectrumOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(e, SpectrumError::Bins(b) if b == bins), "{e}");
    }
    let options = SpectrumOptions {
        name: "sweetness".into(),
        ..SpectrumOptions::default()
    };
    let e = compute(&path, &options).unwrap_err();
    assert!(
        matches!(e, SpectrumError::NoVolume { .. }) && e.is_bad_input(),
        "{e}"
    );
    assert!(
        e.to_string().contains("'sweetness'") && e.to_string().contains("s.zarr"),
        "{e}"
    );
    // An occlusion run that did not finish, and one that did.
    for (state, ok) in [("computing", false), ("complete", true)] {
        let mut extra = Map::new();
        extra.insert("state".into(), json!(state));
        let (p, _) = build_with(dir.path(), &format!("{state}.zarr"), Some(0), extra);
        match compute(&p, &SpectrumOptions::default()) {
            Ok(_) => assert!(ok, "{state}"),
            Err(e) => {
                assert!(
                    !ok && matches!(e, SpectrumError::Unfinished { .. }) && e.is_bad_input(),
                    "{e}"
                );
                assert!(e.to_string().contains("computing"), "{e}");
            }
        }
    }
    // The amplitude volume is no occlusion volume.
    let options = SpectrumOptions {
        name: "amplitude".into(),
        ..SpectrumOptions::default()
    };
    let e = compute(&path, &options).unwrap_err();
    assert!(matches!(e, SpectrumError::Attributes { .. }), "{e}");
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn the_command_writes_a_png_and_a_csv() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = build(dir.path(), "s.zarr", Some(0));
    let (png, csv) = (
        dir.path().join("spectrum.png"),
        dir.path().join("spectrum.csv"),
    );
    let o = common::seisocc()
        .arg("spectrum")
        .arg(&path)
        .arg("-o")
        .arg(&png)
        .arg("--csv")
        .arg(&csv)
        .args(["--bins", "64", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        j.get("counts").is_none(),
        "the JSON summary leaves the counts to the CSV"
    );
    assert_eq!(j["bins"], 64);
    assert_eq!(j["parameters"]["boundary"], "zero");
    let voxels = j["voxels"].as_u64().unwrap();
    if let Some(keep) = std::env::var_os("SEISOCC_SPECTRUM_PNG") {
        std::fs::copy(&png, format!("{}.store.png", keep.to_string_lossy())).unwrap();
    }
    let (w, h, pixels) = decode_png(&png);
    assert_eq!((w, h), (render::WIDTH, render::HEIGHT));
    assert!(
        pixels.chunks(3).any(|p| p == [253, 231, 37]),
        "the colour bar's top is viridis's end"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "amplitude_lo,amplitude_hi,intensity_lo,intensity_hi,occlusion_lo,occlusion_hi,count"
    );
    assert_eq!(lines.len(), 64 * 64 + 1);
    let total: u64 = lines[1..]
        .iter()
        .map(|l| l.rsplit(',').next().unwrap().parse::<u64>().unwrap())
        .sum();
    assert_eq!(total, voxels);
    let first: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(
        &first[..6],
        &[
            RANGE.0,
            RANGE.0 + 8.5 / 64.0,
            0.0,
            1.0 / 64.0,
            0.0,
            1.0 / 64.0
        ]
    );
    let partial: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
        .collect();
    assert!(partial.is_empty(), "no partial file is left: {partial:?}");
    // Without --json: a short summary, files written.
    let o = common::seisocc()
        .arg("spectrum")
        .arg(&path)
        .arg("-o")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("voxels") && err.contains("spectrum.png"),
        "{err}"
    );
}

#[test]
fn bad_input_exits_with_2() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, _) = build(dir.path(), "bare.zarr", None);
    let (path, _) = build(dir.path(), "s.zarr", Some(0));
    let png = dir.path().join("x.png");
    let run = |store: &Path, extra: &[&str]| {
        let o = common::seisocc()
            .arg("spectrum")
            .arg(store)
            .arg("-o")
            .arg(&png)
            .args(extra)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (code, err) = run(&bare, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no occlusion volume 'occlusion'") && err.contains("bare.zarr"),
        "{err}"
    );
    let cases: [&[&str]; 6] = [
        &["--bins", "0"],
        &["--bins", "5000"],
        &["--region", "1000:x"],
        &["--region", "3000:4000"],
        &["--level", "9"],
        &["--name", "../amplitude"],
    ];
    for extra in cases {
        let (code, err) = run(&path, extra);
        assert_eq!(code, Some(2), "{extra:?}: {err}");
    }
    let (code, err) = run(&dir.path().join("nothing.zarr"), &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(!png.exists(), "no image for bad input");
}

/// A spectrum like a real survey's: a broad blob of amplitudes around zero with occlusion rising
/// with intensity, and a smaller bright cluster, counts from 1 to about 10^5.
fn realistic() -> Spectrum {
    let bins = 256;
    let mut counts = vec![0u64; bins * bins];
    for j in 0..bins {
        for i in 0..bins {
            let (x, y) = (
                (i as f64 + 0.5) / bins as f64,
                (j as f64 + 0.5) / bins as f64,
            );
            let (dx, dy) = (x - 0.48, y - (0.3 + 0.5 * x));
            let main = 2e5
                * (-(dx * dx) / (2.0 * 0.08f64.powi(2)) - dy * dy / (2.0 * 0.05f64.powi(2))).exp();
            let (ex, ey) = (x - 0.82, y - 0.78);
            let bright = 3e3 * (-(ex * ex + ey * ey) / (2.0 * 0.03f64.powi(2))).exp();
            counts[j * bins + i] = (main + bright).floor() as u64;
        }
    }
    let voxels = counts.iter().sum();
    Spectrum {
        store: "/data/f3-netherlands.zarr".into(),
        name: "occlusion".into(),
        input: "amplitude".into(),
        bins,
        range: (-7543.2, 8123.9),
        level: 0,
        region: Some(VoxelRegion {
            lo: [0, 0, 100],
            hi: [651, 951, 462],
        }),
        max_count: counts.iter().copied().max().unwrap(),
        nonzero_bins: counts.iter().filter(|&&c| c > 0).count() as u64,
        counts,
        voxels,
        skipped_invalid: 0,
        bricks_read: 0,
        bricks_missing: 0,
        parameters: json!({
            "input": "amplitude", "range": [-7543.2, 8123.9], "level": 0,
            "mapping": "seismic-ramp", "mask": {"kind": "box", "radius": [8, 8, 4]},
            "boundary": "zero", "algorithm": "prefix-sums",
        }),
    }
}

#[test]
fn a_realistic_spectrum_renders() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("realistic.png");
    let sp = realistic();
    spectrum::render_png(&sp, &png).unwrap();
    // SEISOCC_SPECTRUM_PNG=path keeps a copy to look at.
    if let Some(keep) = std::env::var_os("SEISOCC_SPECTRUM_PNG") {
        std::fs::copy(&png, keep).unwrap();
    }
    let (w, h, pixels) = decode_png(&png);
    assert_eq!((w, h), (render::WIDTH, render::HEIGHT));
    assert!(w >= 700 && h >= 600);
    // Text, empty bins and the colour map are all there.
    let has = |rgb: [u8; 3]| pixels.chunks(3).any(|p| p == rgb);
    assert!(has([30, 30, 30]) && has([16, 16, 22]) && has([68, 1, 84]));
    // An empty spectrum renders too, and the writer refuses a missing folder with its path.
    let empty = Spectrum {
        counts: vec![0; 256 * 256],
        voxels: 0,
        max_count: 0,
        ..sp
    };
    spectrum::render_png(&empty, &dir.path().join("empty.png")).unwrap();
    if let Some(keep) = std::env::var_os("SEISOCC_SPECTRUM_PNG") {
        let flat = Spectrum {
            range: (2.0, 2.0),
            bins: 1024,
            counts: vec![1; 1024 * 1024],
            store: "a-very-long-store-name-that-goes-on-and-on-and-on-and-on.zarr".into(),
            ..empty.clone()
        };
        spectrum::render_png(
            &flat,
            &PathBuf::from(format!("{}.flat.png", keep.to_string_lossy())),
        )
        .unwrap();
        std::fs::copy(
            dir.path().join("empty.png"),
            format!("{}.empty.png", keep.to_string_lossy()),
        )
        .unwrap();
    }
    let bad = dir.path().join("no/such/dir.png");
    let e = spectrum::render_png(&empty, &bad).unwrap_err();
    assert!(
        !e.is_bad_input() && e.to_string().contains("no/such/dir.png"),
        "{e}"
    );
}
