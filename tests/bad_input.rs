//! Bad input through the command line: every case gets a one-line error naming the file (and the
//! byte offset and field where there is one), exit code 2, no panic; and what is already on disk
//! is left alone.

mod common;

use std::path::{Path, PathBuf};

struct Run {
    code: i32,
    stderr: String,
    stdout: String,
}

fn seisocc(args: &[&std::ffi::OsStr]) -> Run {
    let out = common::seisocc().args(args).output().unwrap();
    Run {
        code: out.status.code().expect("exited, not killed by a signal"),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
    }
}

fn info(path: &Path, extra: &[&str]) -> Run {
    let mut args: Vec<&std::ffi::OsStr> = vec!["info".as_ref(), path.as_os_str()];
    args.extend(extra.iter().map(|s| s.as_ref() as &std::ffi::OsStr));
    seisocc(&args)
}

/// Expects exit code 2 and one error line that names the file and contains every `needle`.
fn assert_refused(run: &Run, path: &Path, needles: &[&str]) {
    assert_eq!(run.code, 2, "exit code; stderr: {}", run.stderr);
    assert!(!run.stderr.contains("panicked"), "panic: {}", run.stderr);
    let lines: Vec<&str> = run
        .stderr
        .lines()
        .filter(|l| !l.trim().is_empty())
        .collect();
    assert_eq!(lines.len(), 1, "one line: {:?}", run.stderr);
    assert!(
        lines[0].contains(&path.display().to_string()),
        "names the file: {}",
        lines[0]
    );
    for n in needles {
        assert!(lines[0].contains(n), "'{n}' in: {}", lines[0]);
    }
}

/// A valid survey (7 × 5 × 50 IBM) written by seisocc, as bytes.
fn survey_bytes(dir: &Path) -> Vec<u8> {
    let path = dir.join("base.sgy");
    let run = seisocc(&[
        "synth".as_ref(),
        "layers".as_ref(),
        "--dims".as_ref(),
        "7,5,50".as_ref(),
        "-o".as_ref(),
        path.as_os_str(),
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    std::fs::read(path).unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

const TRACE: usize = 240 + 50 * 4;

#[test]
fn truncated_file_names_the_byte_where_traces_stop() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = survey_bytes(dir.path());
    let cut = 3600 + 10 * TRACE + 100;
    let p = write(dir.path(), "truncated.sgy", &bytes[..cut]);
    assert_refused(
        &info(&p, &[]),
        &p,
        &[
            &format!("byte {}", 3600 + 10 * TRACE),
            "trace data",
            "10 whole traces, then 100 bytes",
            "truncated",
        ],
    );
}

#[test]
fn trailing_bytes_are_not_a_whole_trace() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    bytes.extend_from_slice(&[0; 7]);
    let p = write(dir.path(), "trailing.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["not a whole number of 440-byte traces", "then 7 bytes"],
    );
}

#[test]
fn zero_sample_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    bytes[3220..3222].copy_from_slice(&[0, 0]);
    bytes[3600 + 114..3600 + 116].copy_from_slice(&[0, 0]);
    let p = write(dir.path(), "zero.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["byte 3220", "samples per trace", "0 in the binary header"],
    );
}

#[test]
fn absurd_sample_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    bytes[3220..3222].copy_from_slice(&65000u16.to_be_bytes());
    bytes[3600 + 114..3600 + 116].copy_from_slice(&65000u16.to_be_bytes());
    let p = write(dir.path(), "absurd.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["byte 3220", "65000 samples", "only 15400 bytes follow"],
    );
}

#[test]
fn unknown_format_code() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    bytes[3224..3226].copy_from_slice(&13u16.to_be_bytes());
    let p = write(dir.path(), "format13.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["byte 3224", "sample format code", "13 read big-endian"],
    );
    assert_refused(
        &info(&p, &["--endian", "big"]),
        &p,
        &["byte 3224", "13 is not a known SEG-Y format"],
    );
}

#[test]
fn files_that_are_not_segy() {
    let dir = tempfile::tempdir().unwrap();
    let text = write(
        dir.path(),
        "notes.sgy",
        "seismic survey notes\n".repeat(400).as_bytes(),
    );
    assert_refused(&info(&text, &[]), &text, &["byte 3224", "not a SEG-Y file"]);
    let tiny = write(dir.path(), "tiny.sgy", b"GIF89a");
    assert_refused(
        &info(&tiny, &[]),
        &tiny,
        &["byte 6", "shorter than the 3600 bytes"],
    );
    let empty = write(dir.path(), "empty.sgy", b"");
    assert_refused(&info(&empty, &[]), &empty, &["byte 0"]);
    let missing = dir.path().join("missing.sgy");
    assert_refused(&info(&missing, &[]), &missing, &["cannot open"]);
    let headers_only = write(
        dir.path(),
        "headers-only.sgy",
        &survey_bytes(dir.path())[..3600],
    );
    assert_refused(
        &info(&headers_only, &[]),
        &headers_only,
        &["byte 3600", "no trace"],
    );
}

#[test]
fn seismic_unix_files_are_recognised() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = survey_bytes(dir.path());
    let p = write(dir.path(), "line.su", &bytes[3600..]);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["Seismic Unix", "35 traces of 50 samples"],
    );
}

#[test]
fn extended_header_counts_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    bytes[3504..3506].copy_from_slice(&(-5i16).to_be_bytes());
    let p = write(dir.path(), "ext-negative.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["byte 3504", "extended textual headers", "-5"],
    );
    bytes[3504..3506].copy_from_slice(&1000i16.to_be_bytes());
    let p = write(dir.path(), "ext-huge.sgy", &bytes);
    assert_refused(&info(&p, &[]), &p, &["byte 3504", "1000 headers"]);
    bytes[3504..3506].copy_from_slice(&(-1i16).to_be_bytes());
    let p = write(dir.path(), "ext-no-end.sgy", &bytes);
    assert_refused(&info(&p, &[]), &p, &["byte 3504", "EndText"]);
}

#[test]
fn duplicate_traces_name_both_or_keep_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = survey_bytes(dir.path());
    // Give trace 3 the inline/crossline words of trace 1.
    let (t1, t3) = (3600 + TRACE, 3600 + 3 * TRACE);
    let words: Vec<u8> = bytes[t1 + 188..t1 + 196].to_vec();
    bytes[t3 + 188..t3 + 196].copy_from_slice(&words);
    let p = write(dir.path(), "duplicates.sgy", &bytes);
    assert_refused(
        &info(&p, &[]),
        &p,
        &["duplicate traces", "traces 1 and 3", "--duplicates"],
    );
    for policy in ["first", "last"] {
        let run = info(&p, &["--duplicates", policy, "--json"]);
        assert_eq!(run.code, 0, "{}", run.stderr);
        let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
        assert_eq!(
            (v["duplicate_traces"].as_u64(), v["missing_traces"].as_u64()),
            (Some(1), Some(1)),
            "{policy}"
        );
    }
}

#[test]
fn missing_traces_are_counted_not_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = survey_bytes(dir.path());
    // Drop traces 6 and 20 (an irregular footprint).
    let mut cut = bytes[..3600].to_vec();
    for t in (0..35).filter(|t| *t != 6 && *t != 20) {
        cut.extend_from_slice(&bytes[3600 + t * TRACE..3600 + (t + 1) * TRACE]);
    }
    let p = write(dir.path(), "holes.sgy", &cut);
    let run = info(&p, &["--json"]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(v["missing_traces"], 2);
    assert_eq!(v["traces"], 33);
    assert_eq!(v["inlines"]["count"], 7);
}

#[test]
fn prestack_files_say_how_to_pick_an_offset() {
    let Some(data) = common::test_data("prestack_files_say_how_to_pick_an_offset") else {
        return;
    };
    let p = data.join("segy/segyio/small-ps.sgy");
    assert_refused(
        &info(&p, &[]),
        &p,
        &["pre-stack", "2 offsets", "--offset VALUE", "--unstructured"],
    );
    let run = info(&p, &["--offset", "2", "--json"]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(
        (
            v["inlines"]["count"].as_u64(),
            v["crosslines"]["count"].as_u64(),
            v["selected_offset"].as_i64()
        ),
        (Some(4), Some(3), Some(2))
    );
    assert_refused(
        &info(&p, &["--offset", "9"]),
        &p,
        &["no trace has offset 9", "1, 2"],
    );
    assert_eq!(info(&p, &["--unstructured"]).code, 0);
}

#[test]
fn header_bytes_outside_the_trace_header() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "ok.sgy", &survey_bytes(dir.path()));
    assert_refused(
        &info(&p, &["--iline-byte", "239"]),
        &p,
        &["--iline-byte 239", "outside the trace header"],
    );
    // Wrong header bytes make an absurd grid: refused with a hint, not a huge allocation.
    assert_refused(
        &info(&p, &["--iline-byte", "181", "--xline-byte", "185"]),
        &p,
        &["cells for 35 traces", "--iline-byte"],
    );
}

#[test]
fn usage_errors_exit_2_and_leave_existing_files_alone() {
    let dir = tempfile::tempdir().unwrap();
    let keep = write(dir.path(), "keep.sgy", b"precious");
    for dims in ["0,5,5", "5,5", "a,b,c"] {
        let run = seisocc(&[
            "synth".as_ref(),
            "channel".as_ref(),
            "--dims".as_ref(),
            dims.as_ref(),
            "-o".as_ref(),
            keep.as_os_str(),
        ]);
        assert_eq!(run.code, 2, "{dims}: {}", run.stderr);
        assert!(run.stderr.contains("IL,XL,NS"), "{}", run.stderr);
    }
    assert_eq!(std::fs::read(&keep).unwrap(), b"precious");
    assert_eq!(seisocc(&["info".as_ref()]).code, 2);
    assert_eq!(seisocc(&["frobnicate".as_ref()]).code, 2);
    // A write that fails leaves no partial file and keeps the old one.
    let in_missing_dir = dir.path().join("no/such/dir/out.sgy");
    let run = seisocc(&[
        "synth".as_ref(),
        "channel".as_ref(),
        "--dims".as_ref(),
        "3,3,3".as_ref(),
        "-o".as_ref(),
        in_missing_dir.as_os_str(),
    ]);
    assert_eq!(run.code, 1, "a system error, not bad input: {}", run.stderr);
    assert!(run.stderr.contains("cannot create"), "{}", run.stderr);
}

#[test]
fn ingest_refuses_bad_options_and_existing_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "ok.sgy", &survey_bytes(dir.path()));
    let out = dir.path().join("ok.zarr");
    let ingest = |extra: &[&str]| {
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "ingest".as_ref(),
            p.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
        ];
        args.extend(extra.iter().map(|s| s.as_ref() as &std::ffi::OsStr));
        seisocc(&args)
    };
    let run = ingest(&["--brick", "48"]);
    assert_eq!(run.code, 2, "{}", run.stderr);
    assert!(
        run.stderr.contains("--brick 48 is not a power of two"),
        "{}",
        run.stderr
    );
    assert!(!out.exists(), "nothing written for a refused ingest");
    for memory in ["lots", "12XB"] {
        assert_eq!(ingest(&["--memory", memory]).code, 2);
    }
    assert_eq!(ingest(&["--memory", "64MiB"]).code, 0);
    let again = ingest(&[]);
    assert_eq!(again.code, 2);
    assert!(
        again.stderr.contains("already exists") && again.stderr.contains("--resume"),
        "{}",
        again.stderr
    );
    let resume_complete = ingest(&["--resume"]);
    assert_eq!(resume_complete.code, 2);
    assert!(
        resume_complete.stderr.contains("nothing to resume"),
        "{}",
        resume_complete.stderr
    );
    // A store that is not one is refused by info with a clear message.
    std::fs::write(out.join("zarr.json"), b"{ not json").unwrap();
    let info = seisocc(&["info".as_ref(), out.as_os_str()]);
    assert_eq!(info.code, 2, "{}", info.stderr);
    assert!(!info.stderr.contains("panicked"));
}

#[test]
fn a_mapping_selection_radius_past_the_bound_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::synth_store(
        "channel",
        "24,24,32",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "16",
    );
    for radius in ["129", "9999999999999999999"] {
        let run = seisocc(&[
            "select-mapping".as_ref(),
            store.as_os_str(),
            "--radius".as_ref(),
            radius.as_ref(),
        ]);
        assert_eq!(run.code, 2, "{}", run.stderr);
        assert!(
            run.stderr.contains("--radius") && run.stderr.contains("at most 128"),
            "{}",
            run.stderr
        );
    }
}

#[test]
fn a_device_or_endless_file_given_as_a_small_file_is_refused() {
    // A LUT, a TF or a RAW sidecar that is a device (endless, or never ending its read) is
    // refused before it is read: no unbounded allocation, no hang.
    let dir = tempfile::tempdir().unwrap();
    let store = common::synth_store(
        "channel",
        "24,24,32",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "16",
    );
    let s = store.as_os_str();
    let run = seisocc(&[
        "occlusion".as_ref(),
        s,
        "--radius".as_ref(),
        "2".as_ref(),
        "--mapping".as_ref(),
        "lut:/dev/zero".as_ref(),
    ]);
    assert_eq!(run.code, 2, "{}", run.stderr);
    assert!(
        run.stderr.contains("/dev/zero") && run.stderr.contains("not a regular file"),
        "{}",
        run.stderr
    );
    let png = dir.path().join("v.png");
    let run = seisocc(&[
        "render".as_ref(),
        s,
        "--tf".as_ref(),
        "/dev/zero".as_ref(),
        "-o".as_ref(),
        png.as_os_str(),
    ]);
    assert_eq!(run.code, 2, "{}", run.stderr);
    assert!(run.stderr.contains("not a regular file"), "{}", run.stderr);
    assert!(!png.exists());
}
