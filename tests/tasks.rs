//! Ingest as a plan of tasks (`seisocc plan ingest`, `task run`, `task finalize`): run by
//! separate processes in any order, killed part-way and rerun, it gives the store one
//! `seisocc ingest` gives, byte for byte; bad plans, indices and records are refused with
//! exit code 2 and nothing written.

mod common;

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};

use common::{seisocc, test_data};
use serde_json::Value;

fn refs(v: &[std::ffi::OsString]) -> Vec<&OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

/// Every file below `dir` (relative path → bytes).
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    common::files_below(dir)
        .into_iter()
        .map(|p| {
            let key = p.strip_prefix(dir).unwrap().display().to_string();
            (key, std::fs::read(&p).unwrap())
        })
        .collect()
}

fn run(args: &[&OsStr]) -> Output {
    seisocc().args(args).output().expect("run seisocc")
}

fn ok(args: &[&OsStr]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "seisocc {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Exit code 2 with `needle` in the message.
fn refused(args: &[&OsStr], needle: &str) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

fn status(store: &Path) -> Value {
    serde_json::from_str(&ok(&[
        os("task"),
        os("status"),
        store.as_os_str(),
        os("--json"),
    ]))
    .unwrap()
}

/// Runs `task run --next` until none is left; returns how many tasks it ran.
fn run_all(store: &Path) -> usize {
    run_all_summaries(store).len()
}

/// Runs `task run --next` until none is left; returns the summaries of the tasks it ran.
fn run_all_summaries(store: &Path) -> Vec<Value> {
    let mut ran = Vec::new();
    loop {
        let out = ok(&[
            os("task"),
            os("run"),
            store.as_os_str(),
            os("--next"),
            os("--json"),
        ]);
        let v: Value = serde_json::from_str(&out).unwrap();
        if v["ran"] != true {
            return ran;
        }
        ran.push(v);
    }
}

/// `seisocc ingest` of `sgy` (an absolute path: a plan records the survey's) with `extra`.
fn one_ingest(sgy: &Path, zarr: &Path, extra: &[&str]) {
    let mut args = vec![os("ingest"), sgy.as_os_str(), os("-o"), zarr.as_os_str()];
    args.extend(extra.iter().map(|s| os(s)));
    ok(&args);
}

fn plan(sgy: &Path, zarr: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        os("plan"),
        os("ingest"),
        sgy.as_os_str(),
        os("-o"),
        zarr.as_os_str(),
        os("--json"),
    ];
    args.extend(extra.iter().map(|s| os(s)));
    serde_json::from_str(&ok(&args)).unwrap()
}

fn synth(dir: &Path, kind: &str, dims: &str) -> PathBuf {
    let sgy = dir.join(format!("{kind}.sgy"));
    ok(&[
        os("synth"),
        os(kind),
        os("--dims"),
        os(dims),
        os("-o"),
        sgy.as_os_str(),
    ]);
    sgy
}

fn assert_same_store(one: &Path, tasks: &Path) {
    let (a, b) = (tree(one), tree(tasks));
    let names = |t: &BTreeMap<String, Vec<u8>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "the stores hold other files");
    for (k, v) in &a {
        assert!(
            &b[k] == v,
            "{k} differs between {} and {}",
            one.display(),
            tasks.display()
        );
    }
    assert!(
        a.keys().any(|k| k.starts_with("amplitude/1/c.")),
        "a coarse level built"
    );
}

#[test]
fn ingest_in_tasks_by_two_processes_is_one_ingest_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(PathBuf, Vec<&str>, Vec<&str>)> = vec![(
        synth(dir.path(), "layers", "150,170,200"),
        vec!["--brick", "16", "--quantize", "i16"],
        vec!["--task-columns", "2"],
    )];
    if let Some(data) = test_data("ingest_in_tasks") {
        let f3 = std::path::absolute(data.join("segy/segyio/f3.sgy")).unwrap();
        cases.push((f3, vec!["--brick", "16"], vec!["--task-columns", "1"]));
    }
    for (n, (sgy, options, size)) in cases.iter().enumerate() {
        let one = dir.path().join(format!("one{n}.zarr"));
        let many = dir.path().join(format!("tasks{n}.zarr"));
        one_ingest(sgy, &one, options);
        let p = plan(sgy, &many, &[options.as_slice(), size.as_slice()].concat());
        let tasks = p["tasks"].as_u64().unwrap() as usize;
        assert!(tasks >= 4, "{p}");
        assert_eq!(status(&many)["done"], 0);
        // Two runners at once, each taking the next task without a record.
        let runners: Vec<_> = (0..2)
            .map(|_| {
                let many = many.clone();
                std::thread::spawn(move || run_all(&many))
            })
            .collect();
        let ran: usize = runners.into_iter().map(|r| r.join().unwrap()).sum();
        assert_eq!(ran, tasks, "every task ran once");
        let s = status(&many);
        assert_eq!(s["done"], tasks as u64, "{s}");
        // A done task is not run again.
        let again = ok(&[
            os("task"),
            os("run"),
            many.as_os_str(),
            os("--task"),
            os("0"),
            os("--json"),
        ]);
        assert!(again.contains("\"ran\": false"), "{again}");
        let f: Value = serde_json::from_str(&ok(&[
            os("task"),
            os("finalize"),
            many.as_os_str(),
            os("--json"),
        ]))
        .unwrap();
        assert!(f["levels_built"].as_u64().unwrap() >= 1, "{f}");
        assert_same_store(&one, &many);
        ok(&[os("check"), many.as_os_str()]);
    }
}

#[test]
fn a_killed_task_is_rerun_alone_and_the_store_is_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = synth(dir.path(), "channel", "140,150,120");
    let (one, many) = (dir.path().join("one.zarr"), dir.path().join("tasks.zarr"));
    one_ingest(&sgy, &one, &["--brick", "16"]);
    let p = plan(&sgy, &many, &["--brick", "16", "--task-columns", "2"]);
    let tasks = p["tasks"].as_u64().unwrap() as usize;
    for i in ["0", "1"] {
        ok(&[os("task"), os("run"), many.as_os_str(), os("--task"), os(i)]);
    }
    // Task 2 stops after its first column (the test hook) and is killed there.
    let mut child = seisocc()
        .args([
            os("task"),
            os("run"),
            many.as_os_str(),
            os("--task"),
            os("2"),
        ])
        .env("SEISOCC_TASK_PAUSE_AFTER_COLUMNS", "1")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    assert!(lines.any(|l| l.unwrap().contains("paused after 1 columns")));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        many.join("amplitude/0").read_dir().unwrap().count() > 1,
        "it wrote a column"
    );
    let s = status(&many);
    assert_eq!(s["done"], 2, "{s}");
    assert_eq!(s["missing"][0], 2, "{s}");
    // Finalize refuses while tasks are missing, and leaves the store unfinished.
    refused(
        &[os("task"), os("finalize"), many.as_os_str()],
        "have no record yet",
    );
    refused(&[os("info"), many.as_os_str()], "");
    // The rerun runs only the tasks without a record: the killed one and those never run.
    assert_eq!(run_all(&many), tasks - 2);
    ok(&[os("task"), os("finalize"), many.as_os_str()]);
    assert_same_store(&one, &many);
    refused(
        &[
            os("task"),
            os("run"),
            many.as_os_str(),
            os("--task"),
            os("0"),
        ],
        "",
    );
}

#[test]
fn bad_plans_indices_and_records_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = synth(dir.path(), "layers", "70,60,64");
    let store = dir.path().join("a.zarr");
    let plan_args = |store: &Path, size: &str| {
        vec![
            os("plan").to_owned(),
            os("ingest").to_owned(),
            sgy.as_os_str().to_owned(),
            os("-o").to_owned(),
            store.as_os_str().to_owned(),
            os("--brick").to_owned(),
            os("16").to_owned(),
            os("--task-columns").to_owned(),
            os(size).to_owned(),
        ]
    };
    refused(&refs(&plan_args(&store, "3")), "not a power of two");
    assert!(!store.exists(), "nothing written");
    ok(&refs(&plan_args(&store, "1")));
    refused(&refs(&plan_args(&store, "1")), "already exists");
    let tasks = status(&store)["tasks"].as_u64().unwrap();
    assert!(tasks > 4);
    let outside = tasks.to_string();
    refused(
        &[
            os("task"),
            os("run"),
            store.as_os_str(),
            os("--task"),
            os(&outside),
        ],
        "outside the plan",
    );
    assert_eq!(status(&store)["done"], 0, "nothing recorded");
    refused(
        &[os("task"), os("run"), dir.path().as_os_str(), os("--next")],
        "",
    );

    // A record of another plan (other bricks) is refused by name.
    let other = dir.path().join("b.zarr");
    let mut args = plan_args(&other, "1");
    args[6] = os("32").to_owned();
    ok(&refs(&args));
    ok(&[
        os("task"),
        os("run"),
        other.as_os_str(),
        os("--task"),
        os("0"),
    ]);
    for i in 0..tasks {
        ok(&[
            os("task"),
            os("run"),
            store.as_os_str(),
            os("--task"),
            os(&i.to_string()),
        ]);
    }
    let record = "seisocc_tasks/task-000000.json.zst";
    let kept = std::fs::read(store.join(record)).unwrap();
    std::fs::copy(other.join(record), store.join(record)).unwrap();
    refused(
        &[os("task"), os("finalize"), store.as_os_str()],
        "not of task 0 of plan",
    );
    std::fs::write(store.join(record), b"not zstd").unwrap();
    refused(
        &[os("task"), os("finalize"), store.as_os_str()],
        "not a task record",
    );
    std::fs::write(store.join(record), &kept).unwrap();

    // A plan edited after it was made is refused, and so is a survey that changed.
    let plan_path = store.join("seisocc_tasks/plan.json");
    let text = std::fs::read_to_string(&plan_path).unwrap();
    std::fs::write(
        &plan_path,
        text.replace("\"task_columns\": 1", "\"task_columns\": 2"),
    )
    .unwrap();
    refused(
        &[os("task"), os("status"), store.as_os_str()],
        "changed after it was made",
    );
    std::fs::write(&plan_path, &text).unwrap();
    let grown = std::fs::read(&sgy).unwrap();
    std::fs::write(&sgy, [grown.as_slice(), &[0u8; 240]].concat()).unwrap();
    std::fs::remove_file(store.join("seisocc_tasks/task-000001.json.zst")).unwrap();
    refused(
        &[
            os("task"),
            os("run"),
            store.as_os_str(),
            os("--task"),
            os("1"),
        ],
        "",
    );
    std::fs::write(&sgy, &grown).unwrap();
    ok(&[
        os("task"),
        os("run"),
        store.as_os_str(),
        os("--task"),
        os("1"),
    ]);
    ok(&[os("task"), os("finalize"), store.as_os_str()]);
    refused(&[os("task"), os("finalize"), store.as_os_str()], "");
}

#[test]
fn occlusion_in_tasks_by_two_processes_is_one_occlusion_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = synth(dir.path(), "spheres", "100,90,80");
    let base = dir.path().join("base.zarr");
    one_ingest(&sgy, &base, &["--brick", "16"]);
    let cases: [(&[&str], &[&str]); 2] = [
        (
            &["--radius", "5", "--mapping", "seismic-ramp:0.05,0.3"],
            &["--task-columns", "2"],
        ),
        (
            &[
                "--mask", "sphere", "--radius", "6", "--level", "1", "--name", "occ1",
            ],
            &["--tasks", "4"],
        ),
    ];
    for (n, (options, size)) in cases.iter().enumerate() {
        let (one, many) = (
            dir.path().join(format!("one{n}.zarr")),
            dir.path().join(format!("many{n}.zarr")),
        );
        common::copy_tree(&base, &one);
        common::copy_tree(&base, &many);
        let mut args = vec![os("occlusion"), one.as_os_str()];
        args.extend(options.iter().map(|s| os(s)));
        ok(&args);
        let mut args = vec![os("plan"), os("occlusion"), many.as_os_str(), os("--json")];
        args.extend(options.iter().chain(size.iter()).map(|s| os(s)));
        let p: Value = serde_json::from_str(&ok(&args)).unwrap();
        let tasks = p["tasks"].as_u64().unwrap() as usize;
        assert!(tasks >= 2, "{p}");
        refused(&args, "has a plan already");
        let runners: Vec<_> = (0..2)
            .map(|_| {
                let many = many.clone();
                std::thread::spawn(move || run_all_summaries(&many))
            })
            .collect();
        let ran: Vec<Value> = runners
            .into_iter()
            .flat_map(|r| r.join().unwrap())
            .collect();
        assert_eq!(ran.len(), tasks);
        // Each task reads its block's input and a ring of one column around it, each brick
        // once: at most (G + 2)² columns' bricks.
        let g = p["task_columns"].as_u64().unwrap();
        for t in &ran {
            let (input, own) = (
                t["input_bricks"].as_u64().unwrap(),
                t["own_bricks"].as_u64().unwrap(),
            );
            let depth = own / t["columns"].as_u64().unwrap();
            assert!(input >= own && input <= (g + 2) * (g + 2) * depth, "{t}");
        }
        ok(&[os("task"), os("finalize"), many.as_os_str()]);
        let name = if n == 0 { "occlusion" } else { "occ1" };
        let (a, b) = (
            common::volume_files(&one, name),
            common::volume_files(&many, name),
        );
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
        for (k, v) in &a {
            assert!(&b[k] == v, "{name}/{k} differs");
        }
        assert!(!many.join("seisocc_tasks").exists(), "the plan is cleared");
        ok(&[os("check"), many.as_os_str()]);
    }
    // A region is a single run's.
    refused(
        &[
            os("plan"),
            os("occlusion"),
            base.as_os_str(),
            os("--radius"),
            os("3"),
            os("--region"),
            os("0:10,0:10,0:100"),
        ],
        "whole levels",
    );
    assert!(!base.join("seisocc_tasks").exists(), "nothing written");
}

#[test]
fn attributes_in_tasks_are_one_attribute_run_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = synth(dir.path(), "layers", "80,70,64");
    let base = dir.path().join("base.zarr");
    one_ingest(&sgy, &base, &["--brick", "16"]);
    let (one, many) = (dir.path().join("one.zarr"), dir.path().join("many.zarr"));
    common::copy_tree(&base, &one);
    common::copy_tree(&base, &many);
    let cases: [(&str, &[&str]); 2] = [
        ("sweetness", &[]),
        ("coherence", &["--window", "1,1,3", "--name", "c3"]),
    ];
    for (attribute, options) in cases {
        let mut args = vec![os("attribute"), one.as_os_str(), os(attribute)];
        args.extend(options.iter().map(|s| os(s)));
        ok(&args);
        let mut args = vec![os("plan"), os("attribute"), many.as_os_str(), os(attribute)];
        args.extend(options.iter().map(|s| os(s)));
        args.extend([os("--task-columns"), os("2"), os("--json")]);
        let p: Value = serde_json::from_str(&ok(&args)).unwrap();
        assert!(p["tasks"].as_u64().unwrap() >= 4, "{p}");
        let runners: Vec<_> = (0..2)
            .map(|_| {
                let many = many.clone();
                std::thread::spawn(move || run_all(&many))
            })
            .collect();
        let ran: usize = runners.into_iter().map(|r| r.join().unwrap()).sum();
        assert_eq!(ran as u64, p["tasks"].as_u64().unwrap());
        ok(&[os("task"), os("finalize"), many.as_os_str()]);
        let name = if attribute == "coherence" {
            "c3"
        } else {
            attribute
        };
        let (a, b) = (
            common::volume_files(&one, name),
            common::volume_files(&many, name),
        );
        assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
        for (k, v) in &a {
            assert!(&b[k] == v, "{name}/{k} differs");
        }
    }
    ok(&[os("check"), many.as_os_str()]);
}

#[test]
fn a_regular_surveys_tasks_take_its_geometry_from_the_plan_not_every_header() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = synth(dir.path(), "layers", "48,40,32");
    let store = dir.path().join("a.zarr");
    plan(&sgy, &store, &["--brick", "16", "--task-columns", "1"]);
    let text = std::fs::read_to_string(store.join("seisocc_tasks/plan.json")).unwrap();
    let recorded: Value = serde_json::from_str(&text).unwrap();
    let rule = &recorded["parameters"]["geometry"]["trace_rule"];
    assert_eq!(
        (
            rule["first"].as_u64(),
            rule["per_inline"].as_i64(),
            rule["per_crossline"].as_i64()
        ),
        (Some(0), Some(40), Some(1)),
        "{recorded}"
    );
    // The last trace's inline number made the first's: a survey with a duplicate trace, which
    // an ingest that reads every header refuses, but task 0 (far from that trace) does not
    // read it.
    let mut bytes = std::fs::read(&sgy).unwrap();
    let trace = 240 + 32 * 4;
    let last = 3600 + 47 * 40 * trace + 39 * trace;
    let first_inline = bytes[3600 + 188..3600 + 192].to_vec();
    bytes[last + 188..last + 192].copy_from_slice(&first_inline);
    std::fs::write(&sgy, &bytes).unwrap();
    let scanned = run(&[
        os("ingest"),
        sgy.as_os_str(),
        os("-o"),
        dir.path().join("b.zarr").as_os_str(),
    ]);
    assert_eq!(scanned.status.code(), Some(2), "a scan sees the duplicate");
    let done: Value = serde_json::from_str(&ok(&[
        os("task"),
        os("run"),
        store.as_os_str(),
        os("--task"),
        os("0"),
        os("--json"),
    ]))
    .unwrap();
    assert_eq!(done["ran"], true, "{done}");
    assert_eq!(done["traces"], 16 * 16, "{done}");
}
