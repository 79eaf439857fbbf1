//! Every writing command killed (SIGKILL) at seeded random moments spread over its run: ingest,
//! import-raw, occlusion (replacing an older volume), an attribute, export to RAW, VDB and SEG-Y,
//! and the server's occlusion job. After each kill: what was complete before is untouched, byte
//! for byte, and readable; a reader of what is unfinished is refused (exit 2) with a message
//! that says how to go on; and the resume (`--resume`; export: the same command again) writes
//! the bytes of an uninterrupted run and leaves no temporary file behind.
//!
//! Kill point i of N falls at (i + u)·T/N after the start, T the uninterrupted run's time and u
//! drawn from a seeded generator (`SEISOCC_KILL_SEED` picks another seed). The commands run on
//! one thread (`RAYON_NUM_THREADS=1`), so that a run is long enough to be cut anywhere.

mod common;
#[path = "common/http.rs"]
mod http;

use std::collections::BTreeMap;
use std::io::BufRead;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use common::volume_files;

/// Kill points per command.
const POINTS: usize = 20;

type Files = BTreeMap<String, Vec<u8>>;

/// What the kills of one command came to.
#[derive(Default, Debug)]
struct Tally {
    points: usize,
    /// Runs that had finished before their kill point.
    finished: usize,
    /// Resumes that kept columns the killed run had finished.
    kept: usize,
    /// Resumes (or reruns) that wrote the uninterrupted run's bytes.
    identical: usize,
}

impl Tally {
    fn report(&self, command: &str, seed: u64) {
        println!(
            "| {command} | {} | {} | {} | {} | {} |",
            self.points,
            self.points - self.finished,
            self.kept,
            self.identical,
            seed
        );
        assert_eq!(self.identical, self.points, "{command}: {self:?}");
    }
}

/// Seeded kill points spread over a run of `run`.
fn kill_points(command: &str, run: Duration) -> (u64, Vec<Duration>) {
    let seed = std::env::var("SEISOCC_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5e15_0cc)
        ^ command
            .bytes()
            .fold(0u64, |h, b| h.wrapping_mul(31) ^ b as u64);
    let mut x = seed | 1;
    let points = (0..POINTS)
        .map(|i| {
            // xorshift64*
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            let u = (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
            run.mul_f64((i as f64 + u) / POINTS as f64)
        })
        .collect();
    (seed, points)
}

fn seisocc() -> Command {
    let mut c = common::seisocc();
    c.env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    c
}

/// Runs `cmd` to its end; panics with its stderr unless it succeeded; returns its stdout.
fn ok(mut cmd: Command) -> String {
    let o = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Runs `cmd` uninterrupted: its time.
fn timed(cmd: Command) -> Duration {
    let t = Instant::now();
    ok(cmd);
    t.elapsed()
}

/// Starts `cmd` and kills it `at` after the start; whether it had finished by then.
fn killed(mut cmd: Command, at: Duration) -> bool {
    let mut child = cmd.spawn().unwrap();
    let start = Instant::now();
    kill_child(&mut child, start + at)
}

/// Kills `child` at `when`, unless it ends first (then: true).
fn kill_child(child: &mut Child, when: Instant) -> bool {
    loop {
        if child.try_wait().unwrap().is_some() {
            return true;
        }
        let now = Instant::now();
        if now >= when {
            break;
        }
        std::thread::sleep((when - now).min(Duration::from_millis(1)));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    false
}

/// Every file under `dir` (group summaries left out), and none a writer left half-written.
/// Lock files are left out too: a writer killed after its store was complete leaves its lock's
/// record behind (stale: the kernel released the lock; `info` reports it), which is not part
/// of what it wrote.
fn files(dir: &Path) -> Files {
    let mut f = volume_files(dir, "");
    f.retain(|k, _| bricks::lock::volume_of(k).is_none());
    let partial: Vec<&String> = f.keys().filter(|k| k.contains(".partial-")).collect();
    assert!(partial.is_empty(), "temporary files left: {partial:?}");
    f
}

/// A reader of volume `array` of `store` (a slice through it): its exit code and stderr.
fn read_slice(store: &Path, array: &str) -> (Option<i32>, String) {
    let png = store.with_extension("png");
    let o = common::seisocc()
        .arg("slice")
        .arg(store)
        .args(["--time", "40", "--array", array, "-o"])
        .arg(&png)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A reader of a whole store (`info`): its exit code and stderr.
fn read_store(store: &Path) -> (Option<i32>, String) {
    let o = common::seisocc().arg("info").arg(store).output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The resume's `resumed_at_column` (its `--json` summary).
fn kept(stdout: &str) -> bool {
    serde_json::from_str::<Value>(stdout)
        .ok()
        .and_then(|v| v["resumed_at_column"].as_u64())
        .is_some_and(|n| n > 0)
}

/// A store checks for a derived volume: untouched volumes are as before, `name` is either the
/// uninterrupted run's or (unless finished) refused with a way to go on (`old`: or the older
/// volume of that name, complete and readable).
fn check_derived(
    store: &Path,
    name: &str,
    untouched: &[(&str, &Files)],
    old: Option<&Files>,
    whole: &Files,
) {
    for (v, before) in untouched {
        assert!(&volume_files(store, v) == *before, "volume '{v}' changed");
    }
    let (code, msg) = read_slice(store, name);
    let now = store
        .join(name)
        .join("zarr.json")
        .exists()
        .then(|| volume_files(store, name));
    match (now, old) {
        (Some(now), _) if &now == whole => assert_eq!(code, Some(0), "{msg}"),
        (Some(now), Some(old)) => {
            assert!(
                &now == old,
                "'{name}' is neither the old volume nor the new one"
            );
            assert_eq!(code, Some(0), "the old '{name}' is readable: {msg}");
        }
        (Some(_), None) => panic!("'{name}' exists but is not the uninterrupted run's"),
        (None, _) => {
            assert_eq!(code, Some(2), "{msg}");
            let staged = store.join(format!("{name}.staging")).exists();
            assert!(
                if staged {
                    msg.contains("--resume")
                } else {
                    msg.contains("no volume")
                },
                "{msg}"
            );
        }
    }
}

/// A store being written whole (ingest, import-raw): absent, the uninterrupted run's, or
/// refused by readers with the command that continues it.
fn check_store(store: &Path, whole: &Files) {
    if !store.exists() {
        return;
    }
    let (code, msg) = read_store(store);
    if code == Some(0) {
        assert!(&files(store) == whole, "a complete store differs");
    } else {
        assert_eq!(code, Some(2), "{msg}");
        assert!(msg.contains("--resume"), "{msg}");
    }
}

struct Fixture {
    _dir: tempfile::TempDir,
    root: PathBuf,
    segy: PathBuf,
    /// A complete store: amplitude and an older `occlusion` (radius 2).
    store: PathBuf,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().to_path_buf();
    let segy = root.join("c.sgy");
    let mut synth = common::seisocc();
    synth
        .args(["synth", "channel", "--dims", "96,96,96", "-o"])
        .arg(&segy);
    ok(synth);
    let store = root.join("base").join("c.zarr");
    let mut ingest = seisocc();
    ingest
        .arg("ingest")
        .arg(&segy)
        .arg("-o")
        .arg(&store)
        .args(["--brick", "16"]);
    ok(ingest);
    let mut occ = seisocc();
    occ.arg("occlusion").arg(&store).args(["--radius", "2"]);
    ok(occ);
    Fixture {
        _dir: dir,
        root,
        segy,
        store,
    }
}

/// Kills `run` (a command on `work`) at every point, checks with `check`, resumes with
/// `resume` unless the output is `complete` already, and compares `result` with the
/// uninterrupted run's.
fn campaign(
    command: &str,
    fresh: &dyn Fn(&str) -> PathBuf,
    run: &dyn Fn(&Path) -> Command,
    resume: &dyn Fn(&Path) -> Command,
    result: &dyn Fn(&Path) -> Files,
    check: &dyn Fn(&Path, &Files),
    complete: &dyn Fn(&Path) -> bool,
) {
    let reference = fresh("reference");
    let took = timed(run(&reference));
    let whole = result(&reference);
    let (seed, points) = kill_points(command, took);
    let mut tally = Tally::default();
    for (i, at) in points.into_iter().enumerate() {
        let work = fresh(&format!("k{i}"));
        tally.points += 1;
        if killed(run(&work), at) {
            tally.finished += 1;
        }
        check(&work, &whole);
        if !complete(&work) {
            tally.kept += kept(&ok(resume(&work))) as usize;
        }
        if result(&work) == whole {
            tally.identical += 1;
        } else {
            eprintln!("{command}: kill {i} at {at:?}: the resumed output differs");
        }
    }
    tally.report(command, seed);
}

#[test]
fn a_killed_ingest_or_import_resumes_to_the_same_store() {
    let f = fixture();
    let segy = f.segy.clone();
    let fresh = |tag: &str| f.root.join(format!("ingest-{tag}.zarr"));
    let ingest = |out: &Path| {
        let mut c = seisocc();
        c.arg("ingest")
            .arg(&segy)
            .arg("-o")
            .arg(out)
            .args(["--brick", "16"]);
        c
    };
    campaign(
        "ingest",
        &fresh,
        &ingest,
        &|out| {
            let mut c = ingest(out);
            c.args(["--resume", "--json"]);
            c
        },
        &|out| files(out),
        &check_store,
        &|out| read_store(out).0 == Some(0),
    );

    let raw = f.root.join("c.raw");
    let mut export = seisocc();
    export
        .arg("export")
        .arg(&f.store)
        .args(["--format", "raw", "-o"])
        .arg(&raw);
    ok(export);
    let fresh = |tag: &str| f.root.join(format!("raw-{tag}.zarr"));
    let import = |out: &Path| {
        let mut c = seisocc();
        c.arg("import-raw")
            .arg(&raw)
            .arg("-o")
            .arg(out)
            .args(["--brick", "16"]);
        c
    };
    campaign(
        "import-raw",
        &fresh,
        &import,
        &|out| {
            let mut c = import(out);
            c.args(["--resume", "--json"]);
            c
        },
        &|out| files(out),
        &check_store,
        &|out| read_store(out).0 == Some(0),
    );
}

#[test]
fn a_killed_occlusion_or_attribute_leaves_the_store_whole_and_resumes() {
    let f = fixture();
    let amplitude = volume_files(&f.store, "amplitude");
    let old = volume_files(&f.store, "occlusion");
    let fresh = |tag: &str| {
        let work = f.root.join(tag).join("c.zarr");
        common::copy_tree(&f.store, &work);
        work
    };
    let occlusion = |store: &Path| {
        let mut c = seisocc();
        // A small budget: tiles of a few columns, so that kills fall between them too.
        c.arg("occlusion")
            .arg(store)
            .args(["--radius", "3", "--overwrite", "--memory", "4MiB"]);
        c
    };
    campaign(
        "occlusion --overwrite",
        &|tag| fresh(&format!("occ-{tag}")),
        &occlusion,
        &|store| {
            let mut c = occlusion(store);
            c.args(["--resume", "--json"]);
            c
        },
        &|store| volume_files(store, "occlusion"),
        &|store, whole| {
            check_derived(
                store,
                "occlusion",
                &[("amplitude", &amplitude)],
                Some(&old),
                whole,
            )
        },
        &|_| false,
    );

    let envelope = |store: &Path| {
        let mut c = seisocc();
        c.arg("attribute").arg(store).arg("envelope");
        c
    };
    campaign(
        "attribute envelope",
        &|tag| fresh(&format!("env-{tag}")),
        &envelope,
        &|store| {
            let mut c = envelope(store);
            c.args(["--resume", "--json"]);
            c
        },
        &|store| volume_files(store, "envelope"),
        &|store, whole| {
            check_derived(
                store,
                "envelope",
                &[("amplitude", &amplitude), ("occlusion", &old)],
                None,
                whole,
            )
        },
        &|store| store.join("envelope").join("zarr.json").exists(),
    );
}

#[test]
fn a_killed_export_leaves_no_partial_file_and_reruns_to_the_same_bytes() {
    let f = fixture();
    let before = files(&f.store);
    for (format, ext) in [("raw", "raw"), ("vdb", "vdb"), ("segy", "sgy")] {
        let fresh = |tag: &str| {
            let dir = f.root.join(format!("export-{format}-{tag}"));
            std::fs::create_dir_all(&dir).unwrap();
            dir.join(format!("out.{ext}"))
        };
        let export = |out: &Path| {
            let mut c = seisocc();
            c.arg("export")
                .arg(&f.store)
                .args(["--format", format, "--overwrite", "-o"])
                .arg(out);
            c
        };
        // Every file of the output's folder: the output (and RAW's sidecar), nothing else.
        let result = |out: &Path| files(out.parent().unwrap());
        campaign(
            &format!("export --format {format}"),
            &fresh,
            &export,
            &export,
            &result,
            &|out, whole| {
                // The output is absent or complete (a sidecar is written after its RAW file).
                let dir = out.parent().unwrap();
                let now = volume_files(dir, "");
                for (k, v) in &now {
                    if k.contains(".partial-") {
                        continue;
                    }
                    assert!(whole.get(k) == Some(v), "{k} is half-written");
                }
            },
            &|_| false,
        );
    }
    assert!(files(&f.store) == before, "an export changed its store");
}

/// A server on `store` (its own process), and its address.
fn serve(store: &Path) -> (Child, SocketAddr) {
    let mut child = common::seisocc()
        .env("RAYON_NUM_THREADS", "1")
        .arg("serve")
        .arg(store)
        .args(["--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let host = line
        .trim()
        .trim_start_matches("http://")
        .split('/')
        .next()
        .unwrap()
        .to_string();
    (child, host.parse().expect("the server prints its URL"))
}

fn start_job(addr: SocketAddr, body: &str) -> String {
    let r = http::request(
        addr,
        "POST",
        "/api/stores/c/occlusion",
        &[("Content-Type", "application/json")],
        body.as_bytes(),
    );
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    r.json()["events"].as_str().unwrap().to_string()
}

/// Follows a job's events to the end: its final snapshot.
fn job_end(addr: SocketAddr, events: &str) -> Value {
    let text = String::from_utf8(http::get(addr, events).body).unwrap();
    text.split("\n\n")
        .filter(|b| b.lines().any(|l| l == "event: end"))
        .find_map(|b| b.lines().find_map(|l| l.strip_prefix("data: ")))
        .map(|d| serde_json::from_str(d).unwrap())
        .expect("an end event")
}

#[test]
fn a_killed_server_job_resumes_to_the_same_volume() {
    let f = fixture();
    let amplitude = volume_files(&f.store, "amplitude");
    let old = volume_files(&f.store, "occlusion");
    let job = r#"{"radius": 3, "name": "occ", "device": "cpu", "memory": 4000000}"#;
    let resumed =
        r#"{"radius": 3, "name": "occ", "device": "cpu", "memory": 4000000, "resume": true}"#;
    let fresh = |tag: &str| {
        let work = f.root.join(format!("serve-{tag}")).join("c.zarr");
        common::copy_tree(&f.store, &work);
        work
    };
    let run_to_end = |store: &Path, body: &str| {
        let (mut server, addr) = serve(store);
        let end = job_end(addr, &start_job(addr, body));
        server.kill().unwrap();
        server.wait().unwrap();
        assert_eq!(end["state"], "complete", "{end}");
        end
    };
    let reference = fresh("reference");
    let t = Instant::now();
    run_to_end(&reference, job);
    let took = t.elapsed();
    let whole = volume_files(&reference, "occ");
    let (seed, points) = kill_points("serve occlusion job", took);
    let mut tally = Tally::default();
    for (i, at) in points.into_iter().enumerate() {
        let work = fresh(&format!("k{i}"));
        tally.points += 1;
        let start = Instant::now();
        let (mut server, addr) = serve(&work);
        start_job(addr, job);
        kill_child(&mut server, start + at);
        check_derived(
            &work,
            "occ",
            &[("amplitude", &amplitude), ("occlusion", &old)],
            None,
            &whole,
        );
        if work.join("occ").join("zarr.json").exists() {
            // The job had finished: nothing to resume.
            tally.finished += 1;
        } else {
            let end = run_to_end(&work, resumed);
            tally.kept += end["summary"]["resumed_at_column"]
                .as_u64()
                .is_some_and(|n| n > 0) as usize;
        }
        files(&work);
        tally.identical += (volume_files(&work, "occ") == whole) as usize;
    }
    tally.report("serve occlusion job", seed);
}
