//! Plans of tasks on a real dask.distributed LocalCluster of 2 worker processes, through the
//! repository's Python package (`python/`: `seisocc.dask.run`): the stores equal those one
//! process writes, byte for byte; a worker killed by its PID in the middle of a task, then the
//! driver, and a second driver runs exactly the tasks without a record. Also the numpy API
//! against scipy's box filter.

mod common;

use std::path::Path;
use std::process::Command;

use common::{oracle_python, os, repo_root};
use serde_json::Value;

fn oracle(python: &Path, args: &[&std::ffi::OsStr]) -> Value {
    let out = Command::new(python)
        .arg(repo_root().join("tests/oracles/dask_tasks.py"))
        .args(args)
        .env("SEISOCC_BIN", env!("CARGO_BIN_EXE_seisocc"))
        .output()
        .expect("run the Dask oracle");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "dask_tasks.py {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect("its JSON")
}

#[test]
fn a_dask_cluster_writes_the_stores_one_process_writes() {
    let Some(python) = oracle_python("dask_tasks", "seisocc.dask, distributed") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    let work = dir.path().join("same");
    std::fs::create_dir_all(&work).unwrap();
    let v = oracle(&python, &[os("same"), sgy.as_os_str(), work.as_os_str()]);
    for stage in ["ingest", "occlusion"] {
        let s = &v[stage];
        let tasks = s["tasks"].as_u64().unwrap();
        assert!(tasks >= 4, "{v}");
        assert_eq!(s["ran"].as_array().unwrap().len() as u64, tasks, "{v}");
        assert_eq!(s["identical"], true, "{stage}: {v}");
    }
}

#[test]
fn a_killed_worker_and_driver_leave_only_the_unfinished_tasks_to_rerun() {
    let Some(python) = oracle_python("dask_tasks", "seisocc.dask, distributed") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let sgy = common::dask_survey(dir.path());
    let work = dir.path().join("killed");
    std::fs::create_dir_all(&work).unwrap();
    let v = oracle(&python, &[os("killed"), sgy.as_os_str(), work.as_os_str()]);
    common::assert_only_the_unfinished_reran(&v);
}

#[test]
fn the_numpy_api_is_the_binarys_box_occlusion() {
    let Some(python) = oracle_python("dask_tasks", "seisocc, scipy") else {
        return;
    };
    let script = "import json, numpy as np, seisocc\n\
        from scipy.ndimage import uniform_filter\n\
        a = np.random.default_rng(1).random((40, 30, 50)).astype(np.float32)\n\
        o = seisocc.occlusion(a, radius=2, range=(0, 1), boundary='normalized', brick=16)\n\
        ref = uniform_filter(a.astype(np.float64), size=5, mode='nearest')\n\
        inner = (slice(2, -2),) * 3\n\
        print(json.dumps({'shape': list(o.shape), 'dtype': str(o.dtype), 'err': float(np.abs(o[inner] - ref[inner]).max())}))";
    let out = Command::new(&python)
        .args(["-c", script])
        .env("SEISOCC_BIN", env!("CARGO_BIN_EXE_seisocc"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["shape"], serde_json::json!([40, 30, 50]));
    assert_eq!(v["dtype"], "float32");
    assert!(v["err"].as_f64().unwrap() < 1e-6, "{v}");
}
