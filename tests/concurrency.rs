//! One writer per volume (`bricks::lock`): a second writer of a volume is refused while the
//! first runs, whatever command each is; readers and writers of other volumes of the same store
//! go on meanwhile; a killed writer's stale lock is named and taken over only with
//! `--break-lock` (or by `ingest --resume`); a killed overwrite leaves the old volume as it was.

mod common;
#[path = "common/http.rs"]
mod http;

use std::path::{Path, PathBuf};
use std::process::{Child, Output};
use std::time::{Duration, Instant};

use bricks::Store;
use common::{run, synth_store, volume_files};
use seisocc::serve::{ServeOptions, Server};

fn store(dir: &Path) -> PathBuf {
    synth_store(
        "channel",
        "64,64,64",
        &dir.join("c.sgy"),
        &dir.join("c.zarr"),
        "16",
    )
}

/// A writer that holds its lock for seconds: occlusion by the brute kernel on one thread.
fn slow_occlusion(store: &Path, name: &str) -> Child {
    common::seisocc()
        .arg("occlusion")
        .arg(store)
        .args(["--radius", "10", "--algorithm", "brute", "--threads", "1"])
        .args(["--name", name])
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn seisocc occlusion")
}

/// Waits until `child` holds the lock of volume `name` (its file names it).
fn holds_lock(store: &Path, name: &str, child: &mut Child) {
    let path = store.join(format!(".{name}.lock"));
    let start = Instant::now();
    loop {
        let record = std::fs::read_to_string(&path).unwrap_or_default();
        if record.contains(&format!("\"pid\":{}", child.id())) {
            return;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the writer ended before it was seen holding its lock"
        );
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no lock at {path:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `seisocc slice STORE --inline 120 --array ARRAY -o PNG`.
fn slice(store: &str, array: &str, png: &Path) -> Output {
    run(&[
        "slice",
        store,
        "--inline",
        "120",
        "--array",
        array,
        "-o",
        s(png),
    ])
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every level of volume `name`, as bits.
fn level_bits(store: &Path, name: &str) -> Vec<Vec<u32>> {
    let v = Store::open_any(store).unwrap().volume(name).unwrap();
    (0..v.levels().len())
        .map(|k| {
            let a = v.read_region(k, [0, 0, 0], v.levels()[k].shape).unwrap();
            a.iter().map(|x| x.to_bits()).collect()
        })
        .collect()
}

#[test]
fn a_second_writer_is_refused_while_other_volumes_are_read_and_written() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = store(dir.path());
    let z = s(&zarr);
    common::ok(&run(&["occlusion", z, "--radius", "2"]));
    let mut first = slow_occlusion(&zarr, "slow");
    holds_lock(&zarr, "slow", &mut first);
    let pid = first.id().to_string();

    // The same volume, by the same command, by another command, and with --break-lock: refused,
    // naming the writer, and nothing of the first's touched.
    for args in [
        vec!["occlusion", z, "--radius", "2", "--name", "slow"],
        vec![
            "occlusion",
            z,
            "--radius",
            "2",
            "--name",
            "slow",
            "--break-lock",
        ],
        vec!["attribute", z, "sweetness", "--name", "slow"],
    ] {
        let o = run(&args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("is being written by PID") && e.contains(&pid) && e.contains("occlusion"),
            "{args:?}: {e}"
        );
    }
    assert!(
        zarr.join("slow.staging").exists(),
        "the first writer's output is left alone"
    );
    let info = common::ok(&run(&["info", z]));
    assert!(
        info.contains(&format!("Volume slow is being written by PID {pid}")),
        "{info}"
    );

    // Meanwhile: readers of the other volumes (a server's, the CLI's), and a writer of another.
    let mut options = ServeOptions::new(vec![zarr.clone()]);
    options.port = 0;
    let server = Server::start(options).expect("the server starts");
    let tile = |array: &str| {
        let url = format!("/api/stores/c/slice/{array}/inline/120/0/0/0?size=64&format=f32");
        http::get(server.address, &url).status
    };
    assert_eq!((tile("amplitude"), tile("occlusion")), (200, 200));
    assert_ne!(tile("slow"), 200, "the unfinished volume is not served");
    let png = dir.path().join("s.png");
    for array in ["amplitude", "occlusion"] {
        common::ok(&slice(z, array, &png));
    }
    common::ok(&run(&["render", z, "--size", "64x48", "-o", s(&png)]));
    common::ok(&run(&["attribute", z, "sweetness"]));
    common::ok(&run(&["occlusion", z, "--radius", "3", "--name", "other"]));
    let o = slice(z, "slow", &png);
    assert_ne!(
        o.status.code(),
        Some(0),
        "the unfinished volume is not there to read"
    );

    assert!(
        first.try_wait().unwrap().is_none(),
        "the writer ran all along (make it slower if this fails)"
    );
    let status = first.wait().unwrap();
    assert!(status.success());
    assert!(!zarr.join(".slow.lock").exists(), "released");
    assert!(!zarr.join(".other.lock").exists() && !zarr.join(".sweetness.lock").exists());
    common::ok(&slice(z, "slow", &png));
}

#[test]
fn a_killed_writers_lock_is_stale_and_taken_over_only_with_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = store(dir.path());
    let z = s(&zarr);
    let mut killed = slow_occlusion(&zarr, "occ");
    holds_lock(&zarr, "occ", &mut killed);
    // Killed once its staging volume exists (it is made after the lock is taken).
    let start = Instant::now();
    while !zarr.join("occ.staging").join("zarr.json").exists() {
        assert!(
            killed.try_wait().unwrap().is_none(),
            "the writer ended early"
        );
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no staging volume"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let pid = killed.id();
    killed.kill().unwrap(); // SIGKILL
    killed.wait().unwrap();
    assert!(zarr.join(".occ.lock").exists() && !zarr.join("occ").exists());
    let info = common::ok(&run(&["info", z]));
    assert!(
        info.contains("Volume occ has a stale lock") && info.contains(&format!("PID {pid}")),
        "{info}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&common::ok(&run(&["info", z, "--json"]))).unwrap();
    assert_eq!(
        (&json["locks"][0]["volume"], &json["locks"][0]["running"]),
        (&serde_json::json!("occ"), &serde_json::json!(false))
    );

    let args = ["occlusion", z, "--radius", "3", "--name", "occ"];
    let o = run(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("stale lock")
            && e.contains(&format!("PID {pid}"))
            && e.contains("--break-lock")
            && e.contains(".occ.lock"),
        "{e}"
    );
    assert!(
        zarr.join("occ.staging").exists(),
        "a refusal removes nothing"
    );

    let o = run(&[&args[..], &["--break-lock"]].concat());
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains(&format!("took over the stale lock of PID {pid}")),
        "{e}"
    );
    assert!(!zarr.join(".occ.lock").exists() && !zarr.join("occ.staging").exists());
    // The same bits as a run that nobody interrupted.
    common::ok(&run(&["occlusion", z, "--radius", "3", "--name", "fresh"]));
    assert_eq!(level_bits(&zarr, "occ"), level_bits(&zarr, "fresh"));
}

#[test]
fn a_killed_overwrite_leaves_the_old_volume_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = store(dir.path());
    let z = s(&zarr);
    common::ok(&run(&["attribute", z, "sweetness", "--name", "attr"]));
    let before = volume_files(&zarr, "attr");
    let mut killed = common::seisocc()
        .args([
            "attribute",
            z,
            "coherence",
            "--window",
            "2,2,5",
            "--name",
            "attr",
        ])
        .arg("--overwrite")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    holds_lock(&zarr, "attr", &mut killed);
    killed.kill().unwrap();
    killed.wait().unwrap();
    assert_eq!(
        volume_files(&zarr, "attr"),
        before,
        "the old volume is untouched"
    );
    let png = dir.path().join("a.png");
    common::ok(&run(&[
        "slice",
        z,
        "--time",
        "40",
        "--array",
        "attr",
        "-o",
        s(&png),
    ]));

    let args = ["attribute", z, "semblance", "--name", "attr", "--overwrite"];
    let o = run(&args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("stale lock"), "{}", stderr(&o));
    common::ok(&run(&[&args[..], &["--break-lock"]].concat()));
    let v = Store::open_any(&zarr).unwrap().volume("attr").unwrap();
    assert_eq!(v.attributes()["attribute"]["kind"], "semblance");
    assert!(!zarr.join("attr.staging").exists() && !zarr.join(".attr.lock").exists());
}

#[test]
fn a_running_ingest_is_not_resumed_by_another() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("c.sgy");
    common::ok(&run(&[
        "synth",
        "channel",
        "--dims",
        "70,60,40",
        "-o",
        s(&sgy),
    ]));
    let zarr = dir.path().join("c.zarr");
    let args = [
        "ingest",
        s(&sgy),
        "-o",
        s(&zarr),
        "--brick",
        "16",
        "--memory",
        "1MiB",
    ];
    // Paused after five columns, holding its lock.
    let mut first = common::seisocc()
        .args(args)
        .env("SEISOCC_INGEST_PAUSE_AFTER_COLUMNS", "5")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    holds_lock(&zarr, "amplitude", &mut first);
    let o = run(&[&args[..], &["--resume"]].concat());
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(&format!("PID {}", first.id())), "{e}");
    first.kill().unwrap();
    first.wait().unwrap();
    // Killed: --resume takes its lock over.
    common::ok(&run(&[&args[..], &["--resume"]].concat()));
    assert!(!zarr.join(".amplitude.lock").exists());
    assert_eq!(Store::open_any(&zarr).unwrap().state().unwrap(), "complete");
}
