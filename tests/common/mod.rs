//! Shared test plumbing: where the shared SEG-Y data and the Python oracles are, and the rule
//! for when they are missing (fail under SEISOCC_REQUIRE_TEST_DATA / SEISOCC_REQUIRE_ORACLES,
//! otherwise say the test was skipped).

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn required(var: &str) -> bool {
    std::env::var(var).is_ok_and(|v| !v.is_empty() && v != "0")
}

/// The shared data folder (`$SEISOCC_TEST_DATA`, or `../shared/data` beside the repository).
pub fn test_data(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("SEISOCC_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data"));
    if dir.join("segy").is_dir() {
        return Some(dir);
    }
    if required("SEISOCC_REQUIRE_TEST_DATA") {
        panic!(
            "{test}: test data folder {} is missing (SEISOCC_REQUIRE_TEST_DATA is set)",
            dir.display()
        );
    }
    eprintln!(
        "SKIPPED {test}: no test data at {} (set SEISOCC_TEST_DATA)",
        dir.display()
    );
    None
}

/// The Python that has the oracles (segyio, numpy, scipy): `$SEISOCC_PYTHON`, else the
/// repository's `.venv`. `None` (after printing that the test is skipped) when it is missing
/// or cannot import `module`; a panic instead under SEISOCC_REQUIRE_ORACLES.
pub fn oracle_python(test: &str, module: &str) -> Option<PathBuf> {
    let python = std::env::var_os("SEISOCC_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    let ok = python.exists()
        && Command::new(&python)
            .args(["-c", &format!("import {module}")])
            .output()
            .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    if required("SEISOCC_REQUIRE_ORACLES") {
        panic!("{test}: oracle '{module}' is not importable by {} (SEISOCC_REQUIRE_ORACLES is set; run scripts/test)", python.display());
    }
    eprintln!(
        "SKIPPED {test}: oracle '{module}' missing at {} (run scripts/test)",
        python.display()
    );
    None
}

/// The oracles' Python when it has `module` and Debian's Chromium is installed (a panic under
/// SEISOCC_REQUIRE_ORACLES when either is missing).
pub fn browser_oracle(test: &str, module: &str) -> Option<PathBuf> {
    let python = oracle_python(test, module)?;
    if !Path::new("/usr/bin/chromium").exists() {
        if required("SEISOCC_REQUIRE_ORACLES") {
            panic!(
                "/usr/bin/chromium is missing (SEISOCC_REQUIRE_ORACLES is set; run scripts/test)"
            );
        }
        eprintln!("SKIPPED {test}: no /usr/bin/chromium");
        return None;
    }
    Some(python)
}

/// Runs an oracle script from tests/oracles with arguments; panics with its stderr on failure.
pub fn run_oracle(python: &Path, script: &str, args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(python)
        .arg(repo_root().join("tests/oracles").join(script))
        .args(args)
        .output()
        .expect("run oracle");
    assert!(
        out.status.success(),
        "oracle {script} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every file below `dir`, sorted.
pub fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Reads a little-endian f32 file.
pub fn read_f32(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .expect("read f32 file")
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The seisocc binary built for the tests.
pub fn seisocc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_seisocc"))
}

/// An argument (for argument lists that mix strings and paths).
pub fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

/// Runs the seisocc binary with string arguments, whatever its exit.
pub fn run(args: &[&str]) -> std::process::Output {
    seisocc().args(args).output().expect("run seisocc")
}

/// The output's stdout; panics with its stderr unless the run succeeded.
pub fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The first index at which two sample sequences differ in their bits (NaNs compared as bits).
pub fn first_bit_difference<'a>(
    a: impl IntoIterator<Item = &'a f32>,
    b: impl IntoIterator<Item = &'a f32>,
) -> Option<usize> {
    a.into_iter()
        .zip(b)
        .position(|(x, y)| x.to_bits() != y.to_bits())
}

/// `/usr/bin/python3` when it imports Debian's pyopenvdb (the real OpenVDB library); `None`
/// (after saying the test is skipped) where it does not, a panic under SEISOCC_REQUIRE_ORACLES.
pub fn openvdb_python(test: &str) -> Option<PathBuf> {
    let python = PathBuf::from("/usr/bin/python3");
    let ok = Command::new(&python)
        .args(["-c", "import pyopenvdb, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    if required("SEISOCC_REQUIRE_ORACLES") {
        panic!("{test}: /usr/bin/python3 cannot import pyopenvdb (install python3-openvdb; scripts/test does)");
    }
    eprintln!("SKIPPED {test}: pyopenvdb missing (install python3-openvdb)");
    None
}

/// A program of OpenVDB's tools (`vdb_print`), or `None`/a panic as for the other oracles.
pub fn openvdb_tool(test: &str, tool: &str) -> Option<PathBuf> {
    let path = PathBuf::from("/usr/bin").join(tool);
    if path.exists() {
        return Some(path);
    }
    if required("SEISOCC_REQUIRE_ORACLES") {
        panic!("{test}: {tool} is missing (install libopenvdb-tools; scripts/test does)");
    }
    eprintln!("SKIPPED {test}: {tool} missing (install libopenvdb-tools)");
    None
}

/// Builds the C++ oracle `tests/oracles/NAME.cpp` against the OpenVDB library (once per test
/// binary build; under target/), or `None`/a panic when it cannot be built.
pub fn openvdb_cpp_oracle(test: &str, name: &str) -> Option<PathBuf> {
    static BUILD: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    let src = repo_root()
        .join("tests/oracles")
        .join(format!("{name}.cpp"));
    let dir = repo_root().join("target/oracles");
    std::fs::create_dir_all(&dir).expect("target/oracles");
    let exe = dir.join(name);
    let fresh = exe
        .metadata()
        .and_then(|m| m.modified())
        .ok()
        .zip(src.metadata().and_then(|m| m.modified()).ok())
        .is_some_and(|(e, s)| e >= s);
    if !fresh {
        let tmp = dir.join(format!("{name}.{}", std::process::id()));
        let out = Command::new("g++")
            .args(["-std=c++17", "-O2"])
            .arg(&src)
            .arg("-o")
            .arg(&tmp)
            .args(["-lopenvdb", "-ltbb", "-lImath"])
            .output();
        match out {
            Ok(o) if o.status.success() => std::fs::rename(&tmp, &exe).expect("place oracle"),
            other => {
                let why = match other {
                    Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                    Err(e) => e.to_string(),
                };
                if required("SEISOCC_REQUIRE_ORACLES") {
                    panic!("{test}: cannot build {} against OpenVDB (install libopenvdb-dev libboost-dev; scripts/test does):\n{why}", src.display());
                }
                eprintln!("SKIPPED {test}: cannot build the OpenVDB oracle: {why}");
                return None;
            }
        }
    }
    Some(exe)
}

/// Runs the seisocc binary; panics with its stderr unless it succeeds.
pub fn seisocc_ok(args: &[&std::ffi::OsStr]) -> String {
    let out = seisocc().args(args).output().expect("run seisocc");
    assert!(
        out.status.success(),
        "seisocc {:?} failed:\n{}",
        args,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `seisocc ingest SGY -o ZARR --brick BRICK`.
pub fn ingest(sgy: &Path, zarr: &Path, brick: &str) {
    use std::ffi::OsStr;
    seisocc_ok(&[
        OsStr::new("ingest"),
        sgy.as_os_str(),
        OsStr::new("-o"),
        zarr.as_os_str(),
        OsStr::new("--brick"),
        OsStr::new(brick),
    ]);
}

/// segyio's F3 cut (from the test data) ingested into `zarr` with 16³ bricks.
pub fn f3_store(data: &Path, zarr: &Path) {
    ingest(&data.join("segy/segyio/f3.sgy"), zarr, "16");
}

/// `seisocc synth KIND --dims DIMS -o SGY` then `seisocc ingest SGY -o ZARR --brick BRICK`
/// (the SEG-Y is written only when it is not there yet, so several stores can share it).
pub fn synth_store(kind: &str, dims: &str, sgy: &Path, zarr: &Path, brick: &str) -> PathBuf {
    use std::ffi::OsStr;
    if !sgy.exists() {
        seisocc_ok(&[
            OsStr::new("synth"),
            OsStr::new(kind),
            OsStr::new("--dims"),
            OsStr::new(dims),
            OsStr::new("-o"),
            sgy.as_os_str(),
        ]);
    }
    ingest(sgy, zarr, brick);
    zarr.to_path_buf()
}

/// Every file of volume `name` (path → bytes), the `zarr.json` files with the run's own
/// summary (its time, device, store path) and their checksums left out.
pub fn volume_files(store: &Path, name: &str) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut files = std::collections::BTreeMap::new();
    let root = store.join(name);
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let mut bytes = std::fs::read(&p).unwrap();
            if p.file_name().unwrap() == "zarr.json" {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                if let Some(a) = v["attributes"].as_object_mut() {
                    a.remove("summary");
                    a.remove("produced_by");
                    // The document's checksum covers the run's summary too.
                    a.remove(bricks::seal::ATTRIBUTE);
                }
                bytes = serde_json::to_vec(&v).unwrap();
            }
            let key = p.strip_prefix(&root).unwrap().display().to_string();
            files.insert(key, bytes);
        }
    }
    files
}

/// Copies the folder `from` (every file below it) to `to`.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let dst = to.join(e.file_name());
        if e.path().is_dir() {
            copy_tree(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// A small deterministic generator (xorshift64).
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    pub fn pick<'a>(&mut self, items: &[&'a str]) -> &'a str {
        items[self.below(items.len())]
    }
}

/// A `seisocc serve STORE --port 0 ARGS…` process and the address it listens on (read from
/// the URL it prints), its stderr piped.
pub fn serve_process(store: &Path, args: &[&str]) -> (std::process::Child, std::net::SocketAddr) {
    use std::io::BufRead;
    let mut child = seisocc()
        .arg("serve")
        .arg(store)
        .args(["--port", "0"])
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut url = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut url)
        .unwrap();
    let port: u16 = url
        .trim()
        .trim_end_matches('/')
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in the server's URL '{url}'"));
    (child, format!("127.0.0.1:{port}").parse().unwrap())
}

/// A process's peak resident set (VmHWM), bytes.
pub fn peak_rss(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: u64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap();
    kb << 10
}

/// A 48 × 40 × 64 channel survey ingested under `dir` as `c.zarr` (16³ bricks), with an
/// occlusion volume of radius 2.
pub fn channel_with_occlusion(dir: &Path) -> PathBuf {
    let store = synth_store(
        "channel",
        "48,40,64",
        &dir.join("c.sgy"),
        &dir.join("c.zarr"),
        "16",
    );
    seisocc_ok(&[
        std::ffi::OsStr::new("occlusion"),
        store.as_os_str(),
        std::ffi::OsStr::new("--radius"),
        std::ffi::OsStr::new("2"),
    ]);
    store
}

/// The survey the Dask tests plan: `seisocc synth layers` of 90 × 100 × 64.
pub fn dask_survey(dir: &Path) -> PathBuf {
    let sgy = dir.join("layers.sgy");
    seisocc_ok(&[
        os("synth"),
        os("layers"),
        os("--dims"),
        os("90,100,64"),
        os("-o"),
        sgy.as_os_str(),
    ]);
    sgy
}

/// What `dask_tasks.py killed` reports after a worker and its driver were killed mid-task:
/// the stuck task (3) had no record, only the tasks without one reran, the store is the same.
pub fn assert_only_the_unfinished_reran(v: &serde_json::Value) {
    let missing = v["missing_after_kill"].as_array().unwrap();
    assert!(
        missing.contains(&serde_json::Value::from(3)),
        "the killed task has no record: {v}"
    );
    assert!(missing.len() < v["tasks"].as_u64().unwrap() as usize, "{v}");
    assert_eq!(
        &v["ran_on_rerun"], &v["missing_after_kill"],
        "only those rerun: {v}"
    );
    assert_eq!(v["identical"], true, "{v}");
}
