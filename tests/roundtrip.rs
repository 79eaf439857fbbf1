//! Files seisocc writes, read back by segyio; files segyio writes, read by seisocc; IBM bit
//! patterns decoded by both; `info` statistics against numpy; mapped and unmapped reads alike.

mod common;

use std::path::Path;

use serde_json::Value;

use seisocc::segy::{
    infer_geometry, Endian, GeometryOptions, ReadOptions, SampleFormat, SegyFile, Sorting,
    SurveyKind,
};
use seisocc::synth::{write_survey, SynthKind, SynthSpec, FIRST_CROSSLINE, FIRST_INLINE};
use seisocc::util::stats::PERCENTILE_RELATIVE_ERROR;

fn read_all(path: &Path, options: &ReadOptions) -> Vec<f32> {
    let file = SegyFile::open(path, options).unwrap();
    let ns = file.samples();
    let mut data = vec![0f32; file.traces() as usize * ns];
    for (t, out) in data.chunks_mut(ns).enumerate() {
        file.read_trace(t as u64, out).unwrap();
    }
    data
}

fn dump(python: &Path, dir: &Path, files: &[&Path]) -> Vec<(Value, Vec<f32>)> {
    let mut args: Vec<&std::ffi::OsStr> = vec![dir.as_os_str()];
    args.extend(files.iter().map(|p| p.as_os_str()));
    common::run_oracle(python, "segyio_dump.py", &args);
    (0..files.len())
        .map(|i| {
            let stem = dir.join(i.to_string());
            let json: Value = serde_json::from_str(
                &std::fs::read_to_string(stem.with_extension("json")).unwrap(),
            )
            .unwrap();
            assert!(
                json["opened"].as_bool().unwrap(),
                "segyio cannot open {}: {}",
                files[i].display(),
                json["errors"]
            );
            (json, common::read_f32(&stem.with_extension("f32")))
        })
        .collect()
}

fn assert_same_bits(what: &str, a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len(), "{what}: sample counts");
    if let Some(i) = common::first_bit_difference(a, b) {
        panic!("{what}: sample {i}: {:e} vs {:e}", a[i], b[i]);
    }
}

#[test]
fn synthetic_surveys_read_back_identically_by_segyio() {
    let Some(python) = common::oracle_python(
        "synthetic_surveys_read_back_identically_by_segyio",
        "segyio",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut cases = Vec::new();
    for kind in [SynthKind::Channel, SynthKind::Spheres, SynthKind::Layers] {
        for (format, endian) in [
            (SampleFormat::Ibm32, Endian::Big),
            (SampleFormat::Ieee32, Endian::Little),
            (SampleFormat::Ibm32, Endian::Little),
            (SampleFormat::Ieee32, Endian::Big),
        ] {
            let path = dir
                .path()
                .join(format!("{}-{}-{}.sgy", kind.name(), format.code(), endian));
            let spec = SynthSpec {
                kind,
                dims: [7, 5, 60],
                seed: 3,
                format,
                endian,
            };
            write_survey(&path, &spec, &|_| {}).unwrap();
            cases.push((path, spec));
        }
    }
    let paths: Vec<&Path> = cases.iter().map(|(p, _)| p.as_path()).collect();
    let out = dir.path().join("oracle");
    for ((path, spec), (json, theirs)) in cases.iter().zip(dump(&python, &out, &paths)) {
        let name = path.file_name().unwrap().to_string_lossy();
        assert_same_bits(&name, &read_all(path, &ReadOptions::default()), &theirs);
        assert_eq!(json["endian"], spec.endian.name(), "{name}");
        assert_eq!(json["format"], spec.format.code(), "{name}");
        assert_eq!(json["sorting"], 2, "{name}: inline sorted");
        let ils: Vec<i64> = (0..7).map(|i| (FIRST_INLINE + i) as i64).collect();
        let xls: Vec<i64> = (0..5).map(|i| (FIRST_CROSSLINE + i) as i64).collect();
        assert_eq!(json["ilines"], serde_json::json!(ils), "{name}");
        assert_eq!(json["xlines"], serde_json::json!(xls), "{name}");
        let times: Vec<f64> = (0..60).map(|k| k as f64 * 4.0).collect();
        assert_eq!(json["samples"], serde_json::json!(times), "{name}");
        // The world position segyio sees is the one the synthesiser meant (centimetre scalar).
        let xy = seisocc::synth::cdp_xy(6, 4);
        let last = 7 * 5 - 1;
        let x = json["headers"]["181"][last].as_f64().unwrap() / 100.0;
        let y = json["headers"]["185"][last].as_f64().unwrap() / 100.0;
        assert!(
            (x - xy[0]).abs() <= 0.005 && (y - xy[1]).abs() <= 0.005,
            "{name}: {x},{y} vs {xy:?}"
        );
    }
}

#[test]
fn segyio_written_files_read_identically() {
    let Some(python) = common::oracle_python("segyio_written_files_read_identically", "segyio")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for (fmt, endian) in [(1, "big"), (1, "little"), (5, "big"), (5, "little")] {
        let path = dir.path().join(format!("segyio-{fmt}-{endian}.sgy"));
        let p = path.to_str().unwrap();
        let printed = common::run_oracle(
            &python,
            "segyio_write.py",
            &[
                "write".as_ref(),
                p.as_ref(),
                fmt.to_string().as_ref(),
                endian.as_ref(),
                "6".as_ref(),
                "4".as_ref(),
                "33".as_ref(),
            ],
        );
        let axes: Value = serde_json::from_str(&printed).unwrap();
        let theirs = common::read_f32(&dir.path().join(format!("segyio-{fmt}-{endian}.sgy.f32")));
        let file = SegyFile::open(&path, &ReadOptions::default()).unwrap();
        assert_eq!(file.layout.endian.name(), endian);
        assert_eq!(file.layout.format.code(), fmt);
        assert_same_bits(p, &read_all(&path, &ReadOptions::default()), &theirs);
        let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
        assert_eq!(
            (g.kind, g.sorting, g.missing),
            (SurveyKind::Volume3d, Sorting::Inline, 0)
        );
        let ils: Vec<i64> = (0..g.inlines.count)
            .map(|i| g.inlines.value(i) as i64)
            .collect();
        let xls: Vec<i64> = (0..g.crosslines.count)
            .map(|i| g.crosslines.value(i) as i64)
            .collect();
        assert_eq!(serde_json::json!(ils), axes["ilines"]);
        assert_eq!(serde_json::json!(xls), axes["xlines"]);
        assert_eq!(g.samples.interval_us, 2000.0);
        let a = g.affine.expect("affine from CDP X/Y");
        assert!(
            a.max_residual < 1e-6
                && (a.per_inline[0] - 12.5).abs() < 1e-9
                && (a.per_crossline[1] - 12.0).abs() < 1e-9,
            "{a:?}"
        );
    }
}

/// Writes raw 32-bit words as samples of a format-1 file: an IEEE file written by seisocc with
/// the format code patched to 1, so the words reach the IBM decoders untouched.
fn write_ibm_words(path: &Path, words: &[u32], samples: usize) {
    let spec = seisocc::segy::WriterSpec {
        format: SampleFormat::Ieee32,
        endian: Endian::Big,
        samples,
        interval_us: 4000,
        text: vec!["C 1 IBM BIT PATTERNS".into()],
        text_encoding: seisocc::segy::text::TextEncoding::Ebcdic,
    };
    let mut w = seisocc::segy::SegyWriter::create(path, spec).unwrap();
    for (t, chunk) in words.chunks(samples).enumerate() {
        let h = seisocc::segy::TraceHeaderBuilder::post_stack(
            Endian::Big,
            t as u32 + 1,
            1,
            t as i32 + 1,
            [0.0, 0.0],
            samples,
            4000,
        );
        let values: Vec<f32> = chunk.iter().map(|&u| f32::from_bits(u)).collect();
        w.write_trace(h.bytes(), &values).unwrap();
    }
    w.finish().unwrap();
    let mut bytes = std::fs::read(path).unwrap();
    bytes[3224..3226].copy_from_slice(&1u16.to_be_bytes());
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn ibm_bit_patterns_decode_as_segyio_decodes_them() {
    let Some(python) =
        common::oracle_python("ibm_bit_patterns_decode_as_segyio_decodes_them", "segyio")
    else {
        return;
    };
    // Every exponent with mantissas at the edges of each leading hex digit, both signs, plus
    // a pseudo-random spread: normalised values, the range edges (0x21200000, 0x611FFFFF) and
    // beyond.
    let mut words = Vec::new();
    for exponent in 0u32..128 {
        for mantissa in [
            0x10_0000u32,
            0x1F_FFFF,
            0x20_0000,
            0x3F_FFFF,
            0x40_0000,
            0x7F_FFFF,
            0x80_0000,
            0xFF_FFFF,
            0x12_3456,
        ] {
            for sign in [0, 0x8000_0000] {
                words.push(sign | exponent << 24 | mantissa);
            }
        }
    }
    let mut state = 0x243F_6A88_85A3_08D3u64;
    while words.len() < 64 * 200 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        let w = (state >> 32) as u32;
        if w & 0x00F0_0000 != 0 {
            words.push(w);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ibm.sgy");
    write_ibm_words(&path, &words, 64);
    let (_, theirs) = dump(&python, &dir.path().join("oracle"), &[path.as_path()]).remove(0);
    let ours = read_all(&path, &ReadOptions::default());
    assert_eq!(ours.len(), words.len());
    assert_same_bits("IBM patterns", &ours, &theirs);
}

#[test]
fn info_statistics_match_numpy() {
    let Some(python) = common::oracle_python("info_statistics_match_numpy", "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("layers.sgy");
    let spec = SynthSpec {
        kind: SynthKind::Layers,
        dims: [20, 16, 120],
        seed: 5,
        format: SampleFormat::Ieee32,
        endian: Endian::Big,
    };
    write_survey(&path, &spec, &|_| {}).unwrap();
    let out = common::seisocc()
        .arg("info")
        .arg(&path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours: Value = serde_json::from_slice(&out.stdout).unwrap();
    let theirs: Value = serde_json::from_str(&common::run_oracle(
        &python,
        "segyio_write.py",
        &["stats".as_ref(), path.as_os_str(), "big".as_ref()],
    ))
    .unwrap();
    let s = &ours["stats"];
    for key in ["count", "nan", "inf"] {
        assert_eq!(s[key], theirs[key], "{key}");
    }
    for key in ["min", "max"] {
        assert_eq!(s[key].as_f64(), theirs[key].as_f64(), "{key}");
    }
    for key in ["mean", "rms"] {
        let (a, b) = (s[key].as_f64().unwrap(), theirs[key].as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{key}: {a} vs {b}"
        );
    }
    for (i, p) in s["percentiles"].as_array().unwrap().iter().enumerate() {
        let (a, b) = (
            p["value"].as_f64().unwrap(),
            theirs["percentiles"][i].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= 2.0 * PERCENTILE_RELATIVE_ERROR * b.abs() + 1e-3,
            "p{}: {a} vs numpy {b}",
            p["percent"]
        );
    }
    for key in [
        "format",
        "byte_order",
        "traces",
        "missing_traces",
        "sorting",
        "inlines",
        "crosslines",
        "samples",
    ] {
        assert!(!ours[key].is_null(), "info --json lacks {key}");
    }
    assert_eq!(
        ours["inlines"],
        serde_json::json!({"first": FIRST_INLINE, "last": FIRST_INLINE + 19, "step": 1, "count": 20})
    );
    assert_eq!(
        ours["samples"],
        serde_json::json!({"count": 120, "interval_us": 4000.0, "start": 0.0})
    );
}

#[test]
fn mapped_and_unmapped_reads_agree() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("spheres.sgy");
    let spec = SynthSpec {
        kind: SynthKind::Spheres,
        dims: [9, 11, 40],
        seed: 2,
        format: SampleFormat::Ibm32,
        endian: Endian::Little,
    };
    write_survey(&path, &spec, &|_| {}).unwrap();
    let mapped = ReadOptions {
        mmap: true,
        ..ReadOptions::default()
    };
    let read = ReadOptions {
        mmap: false,
        ..ReadOptions::default()
    };
    assert!(SegyFile::open(&path, &mapped).unwrap().is_mapped());
    assert!(!SegyFile::open(&path, &read).unwrap().is_mapped());
    assert_same_bits(
        "mmap vs read",
        &read_all(&path, &mapped),
        &read_all(&path, &read),
    );
    let bytes = std::fs::read(&path).unwrap();
    let in_memory = SegyFile::from_bytes("memory", bytes, &ReadOptions::default()).unwrap();
    assert_eq!(in_memory.traces(), 99);
    // The parallel scan visits every trace once, whatever the source.
    for options in [mapped, read] {
        let file = SegyFile::open(&path, &options).unwrap();
        let parts = file
            .scan(
                0..file.traces(),
                Vec::new,
                |seen: &mut Vec<u64>, t, _, _| seen.push(t),
                &|_| {},
            )
            .unwrap();
        let mut seen: Vec<u64> = parts.into_iter().flatten().collect();
        seen.sort();
        assert_eq!(seen, (0..99).collect::<Vec<_>>());
    }
}
