//! A disk that returns read errors: every command run with `tests/support/eio.c` preloaded,
//! which makes the read(2) family fail with EIO on the files named (a level's shards, the
//! metadata, the statistics arrays, the SEG-Y), from the first read or part-way through. Each
//! command exits 1 (an I/O failure, not bad input) naming the store or file and the cause,
//! never panics, leaves no output or temporary file, and the store is as it was.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{seisocc, seisocc_ok, volume_files};

/// Builds the preloaded library once per test process.
fn shim() -> PathBuf {
    static SHIM: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SHIM.get_or_init(|| {
        let out = std::env::temp_dir().join(format!("seisocc-eio-{}.so", std::process::id()));
        let source = common::repo_root().join("tests/support/eio.c");
        let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
        let built = Command::new(&cc)
            .args(["-shared", "-fPIC", "-O1", "-o"])
            .arg(&out)
            .arg(&source)
            .arg("-ldl")
            .status();
        assert!(
            built.is_ok_and(|s| s.success()),
            "{cc} could not build {} (a C compiler is needed, as for linking Rust)",
            source.display()
        );
        out
    })
    .clone()
}

/// `command` with reads of files whose path holds `pattern` failing from the `after`-th on.
fn failing(mut command: Command, pattern: &str, after: u32) -> (Option<i32>, String) {
    let o = command
        .env("LD_PRELOAD", shim())
        .env("SEISOCC_EIO_PATH", pattern)
        .env("SEISOCC_EIO_AFTER", after.to_string())
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn cmd(args: &[&str], paths: &[&Path]) -> Command {
    let mut c = seisocc();
    c.args(args);
    for p in paths {
        c.arg(p);
    }
    c
}

/// Every file under `dir` (path → bytes), locks left out.
fn files(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut f = volume_files(dir, "");
    f.retain(|k, _| bricks::lock::volume_of(k).is_none());
    f
}

#[test]
fn every_command_names_a_read_error_exits_1_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let store = common::channel_with_occlusion(dir.path());
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let before = files(&store);
    let s = store.as_path();
    let png = out.join("x.png");
    // (what, the command, the output it must not leave)
    let commands: Vec<(&str, Command, Option<PathBuf>)> = vec![
        ("info", cmd(&["info", "--json"], &[s]), None),
        (
            "slice",
            cmd(&["slice", "--inline", "120", "-o"], &[&png, s]),
            Some(png.clone()),
        ),
        (
            "render",
            cmd(&["render", "--size", "64x48", "-o"], &[&png, s]),
            Some(png.clone()),
        ),
        (
            "spectrum",
            cmd(&["spectrum", "-o"], &[&png, s]),
            Some(png.clone()),
        ),
        (
            "export raw",
            cmd(
                &["export", "--format", "raw", "-o"],
                &[&out.join("x.raw"), s],
            ),
            Some(out.join("x.raw")),
        ),
        (
            "export vdb",
            cmd(
                &["export", "--format", "vdb", "-o"],
                &[&out.join("x.vdb"), s],
            ),
            Some(out.join("x.vdb")),
        ),
        (
            "export segy",
            cmd(
                &["export", "--format", "segy", "-o"],
                &[&out.join("x.sgy"), s],
            ),
            Some(out.join("x.sgy")),
        ),
        (
            "occlusion",
            cmd(&["occlusion", "--radius", "3", "--overwrite"], &[s]),
            None,
        ),
        (
            "attribute",
            {
                let mut c = cmd(&["attribute"], &[s]);
                c.arg("envelope");
                c
            },
            None,
        ),
    ];
    let mut table = Vec::new();
    let mut failures = Vec::new();
    for (what, command, output) in commands {
        for (pattern, after) in [
            ("/amplitude/0/c.", 0),
            ("/amplitude/0/c.", 3),
            ("zarr.json", 0),
            ("zarr.json", 6),
        ] {
            // Commands clone poorly: rebuild from the program and arguments.
            let mut c = Command::new(command.get_program());
            c.args(command.get_args());
            let (code, stderr) = failing(c, pattern, after);
            let named = stderr.contains(&store.display().to_string()) || stderr.contains("c.zarr");
            let ok = code == Some(1)
                && stderr.contains("Input/output error")
                && named
                && !stderr.contains("panicked");
            if code == Some(0) {
                // The command never read such a file past `after` reads: harmless, and said so.
                table.push(format!("{what}: {pattern} after {after}: not read"));
            } else if !ok {
                failures.push(format!(
                    "{what} with EIO on {pattern} after {after}: exit {code:?}: {stderr}"
                ));
            } else {
                table.push(format!(
                    "{what}: {pattern} after {after}: exit 1, {}",
                    stderr.trim()
                ));
            }
            if code != Some(0) {
                if let Some(o) = &output {
                    if o.exists() {
                        failures.push(format!("{what}: {} was left", o.display()));
                    }
                }
            }
            let left: Vec<_> = std::fs::read_dir(&out)
                .unwrap()
                .flatten()
                .map(|e| e.file_name())
                .collect();
            if code != Some(0) && !left.is_empty() {
                failures.push(format!("{what}: left {left:?} in the output folder"));
            }
            for e in std::fs::read_dir(&out).unwrap().flatten() {
                std::fs::remove_file(e.path()).unwrap();
            }
            if code != Some(0) && files(&store) != before {
                failures.push(format!("{what} with EIO on {pattern}: the store changed"));
            }
        }
    }
    for line in &table {
        println!("{line}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let failed = table.iter().filter(|l| l.contains("exit 1")).count();
    assert!(
        failed >= 30,
        "most cases meet the error: {failed} of {}",
        table.len()
    );
}

#[test]
fn ingest_names_a_read_error_in_the_segy_and_leaves_no_store() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("c.sgy");
    seisocc_ok(&[
        "synth".as_ref(),
        "channel".as_ref(),
        "--dims".as_ref(),
        "48,40,64".as_ref(),
        "-o".as_ref(),
        sgy.as_os_str(),
    ]);
    let zarr = dir.path().join("c.zarr");
    for after in [0, 2, 40] {
        let mut c = seisocc();
        c.arg("ingest")
            .arg(&sgy)
            .arg("-o")
            .arg(&zarr)
            .args(["--brick", "16"]);
        // Positioned reads, not the map: a failed read of a mapped page is SIGBUS (the
        // `mapped_input_that_fails` test).
        c.env("SEISOCC_NO_MMAP", "1");
        let (code, stderr) = failing(c, "c.sgy", after);
        assert_eq!(code, Some(1), "after {after}: {stderr}");
        assert!(
            stderr.contains("c.sgy") && stderr.contains("Input/output error"),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!zarr.exists(), "after {after}: a store was left");
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(left.len(), 1, "after {after}: {left:?}");
    }
}

#[test]
fn a_mapped_input_that_fails_is_named_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("c.sgy");
    // 47 MB: more than one 32 MiB window of `info`'s scan, which prefetches the second one.
    seisocc_ok(&[
        "synth".as_ref(),
        "channel".as_ref(),
        "--dims".as_ref(),
        "160,160,400".as_ref(),
        "-o".as_ref(),
        sgy.as_os_str(),
    ]);
    let o = seisocc()
        .arg("info")
        .arg(&sgy)
        .env("LD_PRELOAD", shim())
        .env("SEISOCC_TRUNCATE_MAPPED", "c.sgy")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        std::fs::metadata(&sgy).unwrap().len(),
        3600,
        "the shim truncated the input"
    );
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("{}: cannot read", sgy.display())),
        "{stderr}"
    );
    assert!(
        stderr.contains("SIGBUS") && stderr.contains("SEISOCC_NO_MMAP=1"),
        "{stderr}"
    );
}
