//! Stores on a real S3-compatible server (s3s-fs on 127.0.0.1, `common/s3.rs`): plans and tasks
//! of ingest and occlusion run on a dask.distributed LocalCluster of 2 worker processes write
//! the store one process writes on disk, bit for bit, within the stated bound of bytes read; a
//! worker killed mid-task and its driver leave only the unfinished tasks to rerun; a wrong
//! endpoint, wrong credentials, a missing bucket, a task outside the plan and a plan edited
//! after it was made are refused with clear errors, and nothing is written.

mod common;
#[path = "common/s3.rs"]
mod s3;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{oracle_python, os, repo_root, seisocc};
use s3::S3Server;
use serde_json::Value;

fn refs(v: &[std::ffi::OsString]) -> Vec<&OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

fn on(server: &S3Server, args: &[&OsStr], env: &[(&str, &str)]) -> Output {
    let mut c = seisocc();
    c.args(args).envs(server.env());
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run seisocc")
}

/// Exit code 2, `needle` in the message, and the server's objects as they were.
fn refused(server: &S3Server, args: &[&OsStr], env: &[(&str, &str)], needle: &str) {
    let before = server.objects();
    let out = on(server, args, env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(server.objects() == before, "{args:?} wrote to the bucket");
}

fn oracle(server: &S3Server, python: &Path, args: &[&OsStr], work: &Path) -> Value {
    let out = Command::new(python)
        .arg(repo_root().join("tests/oracles/dask_tasks.py"))
        .args(args)
        .envs(server.env())
        .env("SEISOCC_BIN", env!("CARGO_BIN_EXE_seisocc"))
        .env("SEISOCC_WORK_DIR", work)
        .output()
        .expect("run the Dask oracle");
    assert!(
        out.status.success(),
        "dask_tasks.py {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect("its JSON")
}

#[test]
fn tasks_on_s3_by_a_dask_cluster_write_the_store_one_process_writes() {
    let Some(server) = S3Server::start("s3 tasks") else {
        return;
    };
    let Some(python) = oracle_python("s3 tasks", "seisocc.dask, distributed") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    let work = dir.path().join("work");
    std::fs::create_dir_all(&work).unwrap();
    let url = format!("s3://{}/runs/many.zarr", s3::BUCKET);
    let on_server = server.bucket_dir().join("runs/many.zarr");
    let v = oracle(
        &server,
        &python,
        &[
            os("s3same"),
            sgy.as_os_str(),
            work.as_os_str(),
            os(&url),
            on_server.as_os_str(),
        ],
        &work,
    );
    for stage in ["ingest", "occlusion"] {
        let s = &v[stage];
        let tasks = s["tasks"].as_u64().unwrap();
        assert!(tasks >= 4, "{v}");
        assert_eq!(s["ran"].as_array().unwrap().len() as u64, tasks, "{v}");
        assert_eq!(s["identical"], true, "{stage}: {v}");
    }
    // Occlusion's tasks read their block and a ring of halo columns: at most (G+2)²/G² of
    // the input shards of their own columns, plus the metadata documents (and no more than
    // once each).
    let o = &v["occlusion"];
    let g = o["task_columns"].as_f64().unwrap();
    let bound = (g + 2.0).powi(2) / (g * g);
    let (read, own, headers) = (
        o["input_shard_bytes_read"].as_f64().unwrap(),
        o["own_input_shard_bytes"].as_f64().unwrap(),
        o["header_bytes_read"].as_f64().unwrap(),
    );
    assert!(read > 0.0 && own > 0.0, "{v}");
    assert!(
        read <= bound * own,
        "read {read} of {own} own bytes, bound {bound}: {v}"
    );
    let total = o["bytes_in"].as_f64().unwrap();
    assert!(total <= read + headers + 1.0, "{v}");
    assert!(o["bytes_in_per_voxel"].as_f64().unwrap() > 0.0, "{v}");
    // The read commands take the URL and see what they see on disk: the same pictures,
    // spectrum, export and report as of the single process's store.
    let one = work.join("one.zarr");
    let views = dir.path().join("views");
    std::fs::create_dir_all(&views).unwrap();
    // (the file compared, the command; the spectrum's picture names its store, its CSV not)
    let commands: [(&str, Vec<&str>); 4] = [
        (
            "slice.png",
            vec!["slice", "--inline", "140", "--array", "occlusion"],
        ),
        ("spectrum.csv", vec!["spectrum", "--csv", "{compared}"]),
        (
            "render.png",
            vec!["render", "--device", "cpu", "--size", "96x64"],
        ),
        ("cube.raw", vec!["export", "--format", "raw"]),
    ];
    for (file, args) in commands {
        let mut outputs = Vec::new();
        for (tag, store) in [("disk", one.as_os_str()), ("s3", OsStr::new(&url))] {
            let compared = views.join(format!("{tag}-{file}"));
            let output = if file.ends_with(".csv") {
                views.join(format!("{tag}-{file}.png"))
            } else {
                compared.clone()
            };
            let mut all: Vec<&OsStr> = vec![os(args[0]), store];
            all.extend(args[1..].iter().map(|a| match *a {
                "{compared}" => compared.as_os_str(),
                a => os(a),
            }));
            all.extend([os("-o"), output.as_os_str()]);
            let out = on(&server, &all, &[]);
            assert!(
                out.status.success(),
                "{all:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            outputs.push(std::fs::read(&compared).unwrap());
        }
        assert!(
            outputs[0].len() > 100 && outputs[0] == outputs[1],
            "{file} differs"
        );
    }
    let info = |store: &OsStr| -> Value {
        serde_json::from_slice(&on(&server, &[os("info"), store, os("--json")], &[]).stdout)
            .unwrap()
    };
    let (disk, remote) = (info(one.as_os_str()), info(OsStr::new(&url)));
    assert_eq!(disk["arrays"], remote["arrays"]);
    assert_eq!(remote["path"], url.as_str());
    let served: u64 = common::files_below(&on_server)
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    assert_eq!(remote["bytes_on_disk"], served, "the server's bytes");

    // Nothing of the plans is left on the server, and no working copy is left behind.
    assert!(!common::files_below(&on_server)
        .iter()
        .any(|p| p.to_string_lossy().contains("seisocc_tasks")
            || p.to_string_lossy().contains(".staging")));
    assert!(
        common::files_below(&work)
            .iter()
            .all(|p| !p.to_string_lossy().contains("seisocc-work-")),
        "working copies left"
    );
}

#[test]
fn a_killed_worker_and_driver_on_s3_leave_only_the_unfinished_tasks_to_rerun() {
    let Some(server) = S3Server::start("s3 killed") else {
        return;
    };
    let Some(python) = oracle_python("s3 killed", "seisocc.dask, distributed") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    let work = dir.path().join("work");
    std::fs::create_dir_all(&work).unwrap();
    let url = format!("s3://{}/killed.zarr", s3::BUCKET);
    let on_server = server.bucket_dir().join("killed.zarr");
    let v = oracle(
        &server,
        &python,
        &[
            os("s3killed"),
            sgy.as_os_str(),
            work.as_os_str(),
            os(&url),
            on_server.as_os_str(),
        ],
        &work,
    );
    common::assert_only_the_unfinished_reran(&v);
}

#[test]
fn bad_endpoints_credentials_buckets_tasks_and_plans_are_refused_and_nothing_is_written() {
    let Some(server) = S3Server::start("s3 bad inputs") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = {
        let sgy = dir.path().join("small.sgy");
        common::seisocc_ok(&[
            os("synth"),
            os("layers"),
            os("--dims"),
            os("40,30,32"),
            os("-o"),
            sgy.as_os_str(),
        ]);
        sgy
    };
    let url = format!("s3://{}/bad.zarr", s3::BUCKET);
    let plan = |target: &str| {
        vec![
            os("plan").to_owned(),
            os("ingest").to_owned(),
            sgy.as_os_str().to_owned(),
            os("-o").to_owned(),
            os(target).to_owned(),
            os("--brick").to_owned(),
            os("16").to_owned(),
            os("--task-columns").to_owned(),
            os("1").to_owned(),
        ]
    };
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://{}", l.local_addr().unwrap())
    };
    refused(
        &server,
        &refs(&plan(&url)),
        &[("AWS_ENDPOINT_URL", &closed)],
        "cannot reach the S3 server",
    );
    let mut with_flag = plan(&url);
    with_flag.extend([os("--endpoint").to_owned(), os(&closed).to_owned()]);
    refused(
        &server,
        &refs(&with_flag),
        &[],
        "cannot reach the S3 server",
    );
    refused(
        &server,
        &refs(&plan(&url)),
        &[("AWS_SECRET_ACCESS_KEY", "wrong")],
        "access denied",
    );
    refused(
        &server,
        &refs(&plan("s3://no-such-bucket/x.zarr")),
        &[],
        "does not exist",
    );
    refused(
        &server,
        &refs(&plan("s3://Bad_Bucket/x.zarr")),
        &[],
        "not a bucket name",
    );
    refused(
        &server,
        &refs(&plan("gs://bucket/x.zarr")),
        &[],
        "unknown scheme",
    );
    refused(
        &server,
        &[os("task"), os("status"), os(&url)],
        &[],
        "has no task plan",
    );

    // A plan, then a second plan over the first, a task outside it, finalize too early, and
    // the plan edited on the server.
    let out = on(&server, &refs(&plan(&url)), &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    refused(&server, &refs(&plan(&url)), &[], "already exists");
    let status: Value = serde_json::from_slice(
        &on(
            &server,
            &[os("task"), os("status"), os(&url), os("--json")],
            &[],
        )
        .stdout,
    )
    .unwrap();
    let tasks = status["tasks"].as_u64().unwrap();
    assert_eq!(status["done"], 0);
    let outside = tasks.to_string();
    refused(
        &server,
        &[os("task"), os("run"), os(&url), os("--task"), os(&outside)],
        &[],
        "outside the plan",
    );
    refused(
        &server,
        &[os("task"), os("finalize"), os(&url)],
        &[],
        "have no record yet",
    );
    let plan_file = server.bucket_dir().join("bad.zarr/seisocc_tasks/plan.json");
    let text = std::fs::read_to_string(&plan_file).unwrap();
    std::fs::write(
        &plan_file,
        text.replace("\"task_columns\": 1", "\"task_columns\": 2"),
    )
    .unwrap();
    refused(
        &server,
        &[os("task"), os("run"), os(&url), os("--task"), os("0")],
        &[],
        "changed after it was made",
    );
}

#[test]
fn next_claims_each_task_once_and_takes_over_a_stale_claim() {
    let Some(server) = S3Server::start("s3 next") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    let url = format!("s3://{}/next.zarr", s3::BUCKET);
    let run = |args: &[&str]| -> Value {
        let all: Vec<&OsStr> = args.iter().map(|a| os(a)).collect();
        let out = on(&server, &all, &[]);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let plan = run(&[
        "plan",
        "ingest",
        sgy.to_str().unwrap(),
        "-o",
        &url,
        "--brick",
        "16",
        "--task-columns",
        "2",
        "--json",
    ]);
    let tasks = plan["tasks"].as_u64().unwrap() as usize;
    assert!(tasks >= 4);
    // A runner that claimed task 0 a moment ago and still runs: --next leaves it alone.
    let claims = server.bucket_dir().join("next.zarr/seisocc_tasks/claims");
    std::fs::create_dir_all(&claims).unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    let claim = format!(r#"{{"task": 0, "host": "elsewhere", "pid": 1, "claimed_at": {now}}}"#);
    std::fs::write(claims.join("task-000000.json"), claim).unwrap();
    // Two runners, each a loop of --next, side by side.
    let runners: Vec<_> = (0..2)
        .map(|_| {
            let env = server.env();
            let url = url.clone();
            std::thread::spawn(move || {
                let mut ran = Vec::new();
                loop {
                    let out = seisocc()
                        .args(["task", "run", &url, "--next", "--json"])
                        .envs(env.clone())
                        .output()
                        .unwrap();
                    assert!(
                        out.status.success(),
                        "{}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
                    if v["ran"] != true {
                        return ran;
                    }
                    ran.push(v["task"].as_u64().unwrap() as usize);
                }
            })
        })
        .collect();
    let mut ran: Vec<usize> = runners
        .into_iter()
        .flat_map(|r| r.join().unwrap())
        .collect();
    ran.sort();
    assert_eq!(
        ran,
        (1..tasks).collect::<Vec<_>>(),
        "each task but the claimed one, once"
    );
    let status = run(&["task", "status", &url, "--json"]);
    assert_eq!(status["missing"], serde_json::json!([0]));
    // The claim is older than the lease now: taken to be a killed runner's, and taken over.
    let v = run(&["task", "run", &url, "--next", "--lease", "0", "--json"]);
    assert_eq!(
        (v["task"].as_u64(), v["ran"].as_bool()),
        (Some(0), Some(true)),
        "{v}"
    );
    assert!(!claims.join("task-000000.json").exists(), "released");
    let v = run(&["task", "finalize", &url, "--json"]);
    assert_eq!(v["tasks"].as_u64(), Some(tasks as u64));
}

#[test]
fn a_survey_on_s3_is_ingested_by_tasks_that_fetch_only_their_traces() {
    let Some(server) = S3Server::start("s3 survey") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    // The survey put on the server (s3s-fs serves the files under its bucket's folder).
    std::fs::create_dir_all(server.bucket_dir().join("raw")).unwrap();
    std::fs::copy(&sgy, server.bucket_dir().join("raw/layers.sgy")).unwrap();
    let survey = format!("s3://{}/raw/layers.sgy", s3::BUCKET);
    let url = format!("s3://{}/from_s3.zarr", s3::BUCKET);
    let run = |args: &[&str]| -> Value {
        let all: Vec<&OsStr> = args.iter().map(|a| os(a)).collect();
        let out = on(&server, &all, &[]);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let size = std::fs::metadata(&sgy).unwrap().len();
    let plan = run(&[
        "plan",
        "ingest",
        &survey,
        "-o",
        &url,
        "--brick",
        "16",
        "--task-columns",
        "1",
        "--json",
    ]);
    let tasks = plan["tasks"].as_u64().unwrap() as usize;
    assert!(tasks >= 20, "{plan}");
    let trace = (240 + 64 * 4) as u64;
    for i in 0..tasks {
        let s = run(&["task", "run", &url, "--task", &i.to_string(), "--json"]);
        let fetched = s["survey_requests"]["bytes_in"].as_u64().unwrap();
        // The headers, and at most the whole lines of its 16 inlines.
        assert!(fetched <= (1 << 20) + 16 * 100 * trace, "task {i}: {s}");
        assert!(fetched < size, "task {i} read the whole survey: {s}");
        assert!(s["traces"].as_u64().unwrap() <= 16 * 16, "{s}");
    }
    run(&["task", "finalize", &url, "--json"]);
    // The store one process writes from the file on disk, but the source's name.
    let one = dir.path().join("one.zarr");
    common::seisocc_ok(&[
        os("ingest"),
        sgy.as_os_str(),
        os("-o"),
        one.as_os_str(),
        os("--brick"),
        os("16"),
    ]);
    let served = server.bucket_dir().join("from_s3.zarr");
    let read = |root: &Path, p: &Path| -> Vec<u8> {
        let bytes = std::fs::read(root.join(p)).unwrap();
        if p.ends_with("zarr.json") {
            // Without the checksum, and the survey's name wherever it is recorded.
            fn unnamed(v: &mut Value) {
                match v {
                    Value::Object(m) => {
                        m.remove("metadata_crc32c");
                        for (k, x) in m.iter_mut() {
                            match x {
                                Value::String(s) if k == "path" && s.ends_with(".sgy") => {
                                    *x = Value::Null
                                }
                                _ => unnamed(x),
                            }
                        }
                    }
                    Value::Array(a) => a.iter_mut().for_each(unnamed),
                    _ => {}
                }
            }
            let mut doc: Value = serde_json::from_slice(&bytes).unwrap();
            unnamed(&mut doc);
            return serde_json::to_vec(&doc).unwrap();
        }
        bytes
    };
    let files: Vec<PathBuf> = common::files_below(&one)
        .into_iter()
        .map(|p| p.strip_prefix(&one).unwrap().to_path_buf())
        .filter(|p| !p.to_string_lossy().ends_with(".lock"))
        .collect();
    assert!(files.len() > 20);
    for p in &files {
        assert!(read(&one, p) == read(&served, p), "{} differs", p.display());
    }
    // A survey that is not there is refused, and nothing is written.
    refused(
        &server,
        &refs(&[
            os("plan").into(),
            os("ingest").into(),
            os(&format!("s3://{}/raw/none.sgy", s3::BUCKET)).into(),
            os("-o").into(),
            os(&format!("s3://{}/none.zarr", s3::BUCKET)).into(),
        ]),
        &[],
        "no such object",
    );
}
