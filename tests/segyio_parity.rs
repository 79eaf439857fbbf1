//! Every SEG-Y file in the shared data (segyio's and ObsPy's test files) read by seisocc and by
//! segyio 1.9.14 (and ObsPy's expected `.npy` samples): the same samples bit for bit, the same
//! header values, the same layout and geometry. Where segyio cannot open a file, or falls back to
//! IBM for a format it does not know, the table below says what seisocc does instead, and the test
//! checks it against a reference file or the files' sample pattern.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use seisocc::segy::header::field_size;
use seisocc::segy::{
    infer_geometry, GeometryOptions, ReadOptions, SampleFormat, SegyFile, Sorting,
};

/// What seisocc does with a file segyio 1.9.14 cannot open, or opens but misreads.
enum Expect {
    /// Reads it: traces, samples, and either a file whose segyio samples ours must equal, or
    /// (None) segyio's test pattern: within a trace, sample k = sample 0 + k·1e-5.
    Reads {
        traces: u64,
        samples: usize,
        same_data_as: Option<&'static str>,
    },
    /// Refuses it with an error containing this text.
    Refuses(&'static str),
}

const SEGYIO_CANNOT: &[(&str, Expect)] = &[
    ("obspy/1.su_first_trace", Expect::Refuses("Seismic Unix")),
    (
        "obspy/one_trace_year_11.su",
        Expect::Refuses("Seismic Unix"),
    ),
    (
        "obspy/one_trace_year_99.su",
        Expect::Refuses("Seismic Unix"),
    ),
    ("segyio/small.su", Expect::Refuses("Seismic Unix")),
    ("segyio/small-lsb.su", Expect::Refuses("Seismic Unix")),
    (
        "segyio/broken.sgy",
        Expect::Refuses("not a whole number of 256-byte traces"),
    ),
    ("segyio/text.sgy", Expect::Refuses("no trace")),
    (
        "segyio/mapping-empty.sgy",
        Expect::Refuses("not a whole number of 256-byte traces"),
    ),
    // segyio opens this one but ignores the variable count (-1) of extended textual headers and
    // reads them as 50 extra traces; seisocc finds the EndText stanza.
    (
        "segyio/stanzas-unknown-count.sgy",
        Expect::Reads {
            traces: 6,
            samples: 4,
            same_data_as: Some("segyio/stanzas-known-count.sgy"),
        },
    ),
    // Little-endian twins of files segyio reads big-endian.
    (
        "segyio/decrement-lsb.sgy",
        Expect::Reads {
            traces: 5,
            samples: 4,
            same_data_as: Some("segyio/decrement.sgy"),
        },
    ),
    (
        "segyio/increment-lsb.sgy",
        Expect::Reads {
            traces: 5,
            samples: 4,
            same_data_as: Some("segyio/increment.sgy"),
        },
    ),
    // Rev 2 files with additional 240-byte trace headers (bytes 3507-3510).
    (
        "segyio/rotated-small-rev2.sgy",
        Expect::Reads {
            traces: 25,
            samples: 50,
            same_data_as: Some("segyio/small.sgy"),
        },
    ),
    (
        "segyio/trace-header-extension1.sgy",
        Expect::Reads {
            traces: 6,
            samples: 4,
            same_data_as: Some("segyio/tiny.sgy"),
        },
    ),
    (
        "segyio/trace-header-extensions.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-all-types.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-all-types-lsb.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-encoding-ext1.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-encoding-private.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-mixed-order.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
    (
        "segyio/mapping-no-extension1.sgy",
        Expect::Reads {
            traces: 2,
            samples: 4,
            same_data_as: None,
        },
    ),
];

/// How seisocc reads a file segyio opens but decodes as IBM floats because it does not know the
/// format code (4, 7, 15): these are the F3 cube (segyio/f3.sgy, int16) in other formats.
enum Fallback {
    /// Ours equals segyio's reading of f3.sgy.
    SameAsF3,
    /// Unsigned 24-bit: ours equals f3's values modulo 2^24 (the converter wrapped negatives).
    SameAsF3Modulo24Bits,
    /// Format 4 is refused (with a hint); forced to format 5 it equals f3 (the converter wrote
    /// IEEE floats under code 4, so segyio's IBM fallback reads wrong values).
    RefusedThenIeee,
}

const SEGYIO_FALLS_BACK: &[(&str, Fallback)] = &[
    (
        "segyio/multiformats/Format4lsb.sgy",
        Fallback::RefusedThenIeee,
    ),
    (
        "segyio/multiformats/Format4msb.sgy",
        Fallback::RefusedThenIeee,
    ),
    ("segyio/multiformats/Format7lsb.sgy", Fallback::SameAsF3),
    ("segyio/multiformats/Format7msb.sgy", Fallback::SameAsF3),
    (
        "segyio/multiformats/Format15lsb.sgy",
        Fallback::SameAsF3Modulo24Bits,
    ),
    (
        "segyio/multiformats/Format15msb.sgy",
        Fallback::SameAsF3Modulo24Bits,
    ),
];

/// The value an IBM float denotes, exactly (24-bit mantissa, power-of-two scale).
fn ibm_exact(u: u32) -> f64 {
    let m = (u & 0x00FF_FFFF) as f64;
    let v = m / 16_777_216.0 * 16f64.powi(((u >> 24) & 0x7F) as i32 - 64);
    if u & 0x8000_0000 != 0 {
        -v
    } else {
        v
    }
}

/// Compares our samples with segyio's. Where they differ, the file must be IBM and the word
/// unnormalised (leading hex digit zero), which segyio converts wrongly; ours must then be the
/// exact value. Returns the number of such samples.
fn compare_samples(f: &SegyFile, ours: &[f32], theirs: &[f32]) -> Result<usize, String> {
    if ours.len() != theirs.len() {
        return Err(format!("{} samples vs {}", ours.len(), theirs.len()));
    }
    let ns = f.samples();
    let mut unnormalised = 0;
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        if a.to_bits() == b.to_bits() {
            continue;
        }
        let (t, k) = (i / ns, i % ns);
        let raw = f.trace_bytes(t as u64).unwrap();
        let word = f.layout.endian.u32(&raw[f.layout.header_bytes + 4 * k..]);
        let is_unnormalised = f.layout.format == SampleFormat::Ibm32 && word & 0x00F0_0000 == 0;
        if !is_unnormalised || *a as f64 != ibm_exact(word) {
            return Err(format!(
                "sample {i}: {a:e} ({:#010x}) vs {b:e} ({:#010x}), raw {word:#010x}",
                a.to_bits(),
                b.to_bits()
            ));
        }
        unnormalised += 1;
    }
    Ok(unnormalised)
}

struct Ours {
    file: SegyFile,
    data: Vec<f32>,
}

fn read_ours(path: &Path, format: Option<SampleFormat>) -> Result<Ours, seisocc::segy::SegyError> {
    let file = SegyFile::open(
        path,
        &ReadOptions {
            format,
            ..ReadOptions::default()
        },
    )?;
    let ns = file.samples();
    let mut data = vec![0f32; file.traces() as usize * ns];
    for (t, out) in data.chunks_mut(ns.max(1)).enumerate() {
        file.read_trace(t as u64, out)?;
    }
    Ok(Ours { file, data })
}

fn same_bits(a: &[f32], b: &[f32]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} samples vs {}", a.len(), b.len()));
    }
    match a
        .iter()
        .zip(b)
        .position(|(x, y)| x.to_bits() != y.to_bits())
    {
        None => Ok(()),
        Some(i) => Err(format!(
            "sample {i}: {:e} ({:#010x}) vs {:e} ({:#010x})",
            a[i],
            a[i].to_bits(),
            b[i],
            b[i].to_bits()
        )),
    }
}

struct Oracle {
    json: Value,
    data: Option<Vec<f32>>,
    npy: Option<Vec<f32>>,
}

fn compare_with_segyio(
    name: &str,
    path: &Path,
    o: &Oracle,
    references: &BTreeMap<String, Vec<f32>>,
) -> Vec<String> {
    let mut bad = Vec::new();
    let j = &o.json;
    let unstructured = j["unstructured"].as_bool().unwrap_or(true);
    let fallback = SEGYIO_FALLS_BACK
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, r)| r);
    let ours = match (read_ours(path, None), fallback) {
        (Err(e), Some(Fallback::RefusedThenIeee)) => {
            if !e.to_string().contains("--sample-format") {
                bad.push(format!("{name}: format 4 refused without the hint: {e}"));
            }
            match read_ours(path, Some(SampleFormat::Ieee32)) {
                Ok(x) => x,
                Err(e) => return vec![format!("{name}: forced to IEEE, seisocc fails: {e}")],
            }
        }
        (Ok(_), Some(Fallback::RefusedThenIeee)) => {
            return vec![format!("{name}: format 4 should be refused")]
        }
        (Ok(x), _) => x,
        (Err(e), _) => return vec![format!("{name}: segyio opens it, seisocc fails: {e}")],
    };
    let f = &ours.file;
    let check = |bad: &mut Vec<String>, what: &str, ours: String, theirs: String| {
        if ours != theirs {
            bad.push(format!("{name}: {what}: seisocc {ours}, segyio {theirs}"));
        }
    };
    check(
        &mut bad,
        "byte order",
        f.layout.endian.name().into(),
        j["endian"].as_str().unwrap_or("").into(),
    );
    check(
        &mut bad,
        "traces",
        f.traces().to_string(),
        j["tracecount"].to_string(),
    );
    let times: Vec<f64> = j["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    check(
        &mut bad,
        "samples",
        f.samples().to_string(),
        times.len().to_string(),
    );
    check(
        &mut bad,
        "extended textual headers",
        (f.text.len() - 1).to_string(),
        j["ext_headers"].to_string(),
    );
    let f3 = &references["segyio/f3.sgy"];
    let wrapped: Vec<f32> = f3
        .iter()
        .map(|&v| if v < 0.0 { v + 16_777_216.0 } else { v })
        .collect();
    let (theirs, source) = match fallback {
        None => {
            check(
                &mut bad,
                "format",
                f.layout.format.code().to_string(),
                j["format"].to_string(),
            );
            (o.data.as_ref().unwrap(), "segyio's")
        }
        Some(Fallback::SameAsF3 | Fallback::RefusedThenIeee) => (f3, "segyio's f3.sgy"),
        Some(Fallback::SameAsF3Modulo24Bits) => (&wrapped, "segyio's f3.sgy modulo 2^24"),
    };
    match compare_samples(f, &ours.data, theirs) {
        Ok(0) => {}
        Ok(n) => eprintln!(
            "{name}: {n} unnormalised IBM samples converted exactly (segyio converts them wrongly)"
        ),
        Err(e) => bad.push(format!("{name}: samples differ from {source}: {e}")),
    }
    // Sample times: segyio's t0 + k·dt in ms.
    if let Ok(g) = infer_geometry(
        f,
        &GeometryOptions {
            unstructured: true,
            ..Default::default()
        },
    ) {
        let s = g.samples;
        if times.len() > 1
            && times
                .iter()
                .enumerate()
                .any(|(k, t)| (s.start + k as f64 * s.interval_us / 1000.0 - t).abs() > 1e-6)
        {
            bad.push(format!(
                "{name}: sample times: seisocc start {} interval {} µs, segyio {:?}",
                s.start,
                s.interval_us,
                &times[..2]
            ));
        } else if times.len() == 1 && (s.start - times[0]).abs() > 1e-6 {
            bad.push(format!(
                "{name}: first sample time: seisocc {}, segyio {}",
                s.start, times[0]
            ));
        }
    }
    // Binary header fields.
    for (byte, value) in j["bin"].as_object().unwrap() {
        let b: usize = byte.parse().unwrap();
        if f.layout.endian == seisocc::segy::Endian::Little && (b == 3501 || b == 3502) {
            // segyio 1.9 byte-swaps the two one-byte revision fields of little-endian files;
            // the standard defines them as single bytes, which is how seisocc reads them.
            continue;
        }
        let size = seisocc::segy::binary::BINARY_FIELDS
            .iter()
            .find(|(fb, _, _)| *fb == b)
            .map(|x| x.2);
        match size {
            Some(size) => check(
                &mut bad,
                &format!("binary field {b}"),
                f.binary.field(b, size).to_string(),
                value.to_string(),
            ),
            None => bad.push(format!(
                "{name}: segyio reports binary field {b}, seisocc does not know it"
            )),
        }
    }
    // Every trace header field of every trace.
    for (byte, values) in j["headers"].as_object().unwrap() {
        let b: usize = byte.parse().unwrap();
        let Some(size) = field_size(b) else {
            bad.push(format!(
                "{name}: segyio reports trace field {b}, seisocc does not know it"
            ));
            continue;
        };
        for (t, v) in values.as_array().unwrap().iter().enumerate() {
            let raw = f.trace_bytes(t as u64).unwrap();
            let h = seisocc::segy::header::TraceHeader::new(&raw, f.layout.endian);
            if h.field(b, size) as i64 != v.as_i64().unwrap() {
                bad.push(format!(
                    "{name}: trace {t} field {b}: seisocc {}, segyio {v}",
                    h.field(b, size)
                ));
                break;
            }
        }
    }
    // Textual header: segyio always decodes EBCDIC; compare where seisocc detects EBCDIC too.
    let text0 = j["text"][0]
        .as_str()
        .expect("segyio's textual header")
        .chars()
        .map(|c| c as u32 as u8)
        .collect::<Vec<u8>>();
    match f.text[0].encoding {
        seisocc::segy::text::TextEncoding::Ebcdic => {
            if let Some(i) = f.text[0]
                .bytes
                .iter()
                .zip(&text0)
                .position(|(a, b)| a != b && (a.is_ascii_graphic() || b.is_ascii_graphic()))
            {
                bad.push(format!(
                    "{name}: textual header byte {i}: seisocc {:#04x}, segyio {:#04x}",
                    f.text[0].bytes[i], text0[i]
                ));
            }
        }
        seisocc::segy::text::TextEncoding::Ascii => {
            let raw = std::fs::read(path).unwrap();
            if f.text[0].bytes != raw[..3200] {
                bad.push(format!("{name}: ASCII textual header not kept as is"));
            }
        }
    }
    // Geometry, where segyio infers one: per offset.
    if !unstructured {
        let offsets: Vec<i32> = j["offsets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap() as i32)
            .collect();
        let axis_values = |a: &seisocc::segy::LineAxis| {
            (0..a.count).map(|i| a.value(i) as i64).collect::<Vec<_>>()
        };
        for &off in &offsets {
            let options = GeometryOptions {
                offset: (offsets.len() > 1).then_some(off),
                ..Default::default()
            };
            match infer_geometry(f, &options) {
                Err(e) => bad.push(format!(
                    "{name}: segyio infers a geometry, seisocc fails (offset {off}): {e}"
                )),
                Ok(g) => {
                    let ils: Vec<i64> = j["ilines"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_i64().unwrap())
                        .collect();
                    let xls: Vec<i64> = j["xlines"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_i64().unwrap())
                        .collect();
                    check(
                        &mut bad,
                        "inlines",
                        format!("{:?}", axis_values(&g.inlines)),
                        format!("{ils:?}"),
                    );
                    check(
                        &mut bad,
                        "crosslines",
                        format!("{:?}", axis_values(&g.crosslines)),
                        format!("{xls:?}"),
                    );
                    let sorting = match j["sorting"].as_i64() {
                        Some(1) => Sorting::Crossline,
                        Some(2) => Sorting::Inline,
                        other => panic!("{name}: segyio sorting {other:?}"),
                    };
                    check(
                        &mut bad,
                        "sorting",
                        format!("{:?}", g.sorting),
                        format!("{sorting:?}"),
                    );
                    check(
                        &mut bad,
                        "missing traces",
                        g.missing.to_string(),
                        "0".into(),
                    );
                    let mut ours_off = g.offsets.clone();
                    ours_off.sort();
                    let mut theirs = offsets.clone();
                    theirs.sort();
                    check(
                        &mut bad,
                        "offsets",
                        format!("{ours_off:?}"),
                        format!("{theirs:?}"),
                    );
                }
            }
        }
    } else if let Err(e) = infer_geometry(
        f,
        &GeometryOptions {
            unstructured: true,
            ..Default::default()
        },
    ) {
        bad.push(format!("{name}: unstructured reading fails: {e}"));
    }
    if let Some(npy) = &o.npy {
        if let Err(e) = same_bits(&ours.data[..npy.len().min(ours.data.len())], npy) {
            bad.push(format!(
                "{name}: first trace differs from ObsPy's .npy: {e}"
            ));
        }
    }
    bad
}

fn check_segyio_cannot(
    name: &str,
    path: &Path,
    expect: &Expect,
    references: &BTreeMap<String, Vec<f32>>,
) -> Vec<String> {
    match (read_ours(path, None), expect) {
        (Err(e), Expect::Refuses(text)) => {
            let msg = e.to_string();
            let mut bad = Vec::new();
            if !msg.contains(text) {
                bad.push(format!("{name}: error '{msg}' does not say '{text}'"));
            }
            if !msg.contains(&path.display().to_string()) {
                bad.push(format!("{name}: error '{msg}' does not name the file"));
            }
            bad
        }
        (Ok(_), Expect::Refuses(text)) => vec![format!(
            "{name}: expected a refusal ('{text}'), seisocc read it"
        )],
        (Err(e), Expect::Reads { .. }) => vec![format!("{name}: expected seisocc to read it: {e}")],
        (
            Ok(ours),
            Expect::Reads {
                traces,
                samples,
                same_data_as,
            },
        ) => {
            let mut bad = Vec::new();
            if ours.file.traces() != *traces || ours.file.samples() != *samples {
                bad.push(format!(
                    "{name}: {} traces × {} samples, expected {traces} × {samples}",
                    ours.file.traces(),
                    ours.file.samples()
                ));
                return bad;
            }
            match same_data_as {
                Some(reference) => {
                    if let Err(e) = same_bits(&ours.data, &references[*reference]) {
                        bad.push(format!(
                            "{name}: samples differ from segyio's {reference}: {e}"
                        ));
                    }
                }
                None => {
                    for (t, trace) in ours.data.chunks(*samples).enumerate() {
                        if trace
                            .iter()
                            .enumerate()
                            .any(|(k, v)| ((v - trace[0]) as f64 - k as f64 * 1e-5).abs() > 2e-6)
                            || !(1.0..10.0).contains(&trace[0])
                        {
                            bad.push(format!("{name}: trace {t} does not follow segyio's test pattern: {trace:?}"));
                        }
                    }
                }
            }
            bad
        }
    }
}

#[test]
fn every_shared_file_matches_segyio_or_is_handled() {
    let test = "every_shared_file_matches_segyio_or_is_handled";
    let Some(data) = common::test_data(test) else {
        return;
    };
    let Some(python) = common::oracle_python(test, "segyio") else {
        return;
    };
    let root = data.join("segy");
    let files: Vec<PathBuf> = common::files_below(&root)
        .into_iter()
        .filter(|p| {
            !matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("npy" | "md" | "txt")
            )
        })
        .collect();
    assert!(
        files.len() > 90,
        "expected the shared SEG-Y collection, found {} files",
        files.len()
    );
    let out = tempfile::tempdir().unwrap();
    let mut args: Vec<&std::ffi::OsStr> = vec![out.path().as_os_str()];
    args.extend(files.iter().map(|p| p.as_os_str()));
    common::run_oracle(&python, "segyio_dump.py", &args);

    let name_of = |p: &Path| {
        p.strip_prefix(&root)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/")
    };
    let mut oracles = BTreeMap::new();
    for (i, p) in files.iter().enumerate() {
        let stem = out.path().join(i.to_string());
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(stem.with_extension("json")).unwrap())
                .unwrap();
        let data = json["opened"]
            .as_bool()
            .unwrap()
            .then(|| common::read_f32(&stem.with_extension("f32")));
        let npy_path = out.path().join(format!("{i}.npy.f32"));
        let npy = npy_path.exists().then(|| common::read_f32(&npy_path));
        oracles.insert(name_of(p), Oracle { json, data, npy });
    }
    let references: BTreeMap<String, Vec<f32>> = oracles
        .iter()
        .filter_map(|(n, o)| Some((n.clone(), o.data.clone()?)))
        .collect();

    let mut bad = Vec::new();
    let mut table = Vec::new();
    for p in &files {
        let name = name_of(p);
        let o = &oracles[&name];
        let cannot = SEGYIO_CANNOT.iter().find(|(n, _)| *n == name);
        match (o.json["opened"].as_bool().unwrap(), cannot) {
            (true, None) => bad.extend(compare_with_segyio(&name, p, o, &references)),
            (_, Some((_, expect))) => {
                bad.extend(check_segyio_cannot(&name, p, expect, &references));
                table.push(name.clone());
            }
            (false, None) => bad.push(format!(
                "{name}: segyio cannot open it ({}) and the table says nothing",
                o.json["errors"]
            )),
        }
    }
    for (n, _) in SEGYIO_CANNOT {
        assert!(
            oracles.contains_key(*n),
            "table names {n}, which is not in the shared data"
        );
    }
    eprintln!(
        "compared {} files with segyio; {} handled by the table",
        files.len(),
        table.len()
    );
    assert!(
        bad.is_empty(),
        "{} mismatches:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
