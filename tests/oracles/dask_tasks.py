"""Plans of tasks run by a real dask.distributed LocalCluster (2 worker processes, 1 thread
each) through the seisocc Python package, against single-process runs of the binary.

Usage (SEISOCC_BIN names the binary):
  dask_tasks.py same SGY WORKDIR     ingest and occlusion in tasks on the cluster against one
      `seisocc ingest` / `seisocc occlusion`: prints {"ingest": {...}, "occlusion": {...}} with
      each one's task count, the tasks run and whether every file is the same.
  dask_tasks.py killed SGY WORKDIR   a worker process killed by its PID in the middle of a task,
      then the driver: a second driver runs only the tasks without a record; prints
      {"tasks", "missing_after_kill", "ran_on_rerun", "identical"}.
  dask_tasks.py s3same SGY WORKDIR URL DIR   as `same`, the tasks' store at URL on an S3 server
      (AWS_* in the environment) that keeps its objects as files under DIR (s3s-fs); adds the
      occlusion tasks' bytes and requests.
  dask_tasks.py s3killed SGY WORKDIR URL DIR as `killed`, on the S3 server; the stuck runner is
      found by its lock in its working copy (under SEISOCC_WORK_DIR).
  dask_tasks.py driver STORE         (internal) runs the plan of STORE on a new cluster and
      prints the worker PIDs first.
"""
import glob
import json
import os
import signal
import subprocess
import sys
import time

import seisocc
import seisocc.dask
from seisocc import call


def cluster():
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    return c, Client(c)


def tree(root, skip_summary=False):
    """Every file below root: relative path -> bytes (a volume's zarr.json without its run's
    summary and checksum, which hold times and paths)."""
    out = {}
    for d, _, files in os.walk(root):
        for f in files:
            p = os.path.join(d, f)
            with open(p, "rb") as fh:
                data = fh.read()
            if skip_summary and f == "zarr.json":
                doc = json.loads(data)
                for k in ("summary", "produced_by", "metadata_crc32c"):
                    doc.get("attributes", {}).pop(k, None)
                data = json.dumps(doc, sort_keys=True).encode()
            out[os.path.relpath(p, root)] = data
    return out


def same(a, b):
    return tree(a) == tree(b)


def same_ingest(sgy, work, client):
    one, many = os.path.join(work, "one.zarr"), os.path.join(work, "many.zarr")
    call("ingest", sgy, "-o", one, "--brick", 16)
    plan = call("plan", "ingest", sgy, "-o", many, "--brick", 16, "--task-columns", 2)
    result = seisocc.dask.run(many, client, threads=1, memory="256MiB")
    return one, many, {"tasks": plan["tasks"], "ran": result["ran"], "identical": same(one, many)}


def same_occlusion(one, many, client):
    args = ["--radius", 4, "--mapping", "seismic-ramp:0.05,0.3"]
    call("occlusion", one, *args)
    plan = call("plan", "occlusion", many, *args, "--task-columns", 2)
    result = seisocc.dask.run(many, client)
    a = tree(os.path.join(one, "occlusion"), skip_summary=True)
    b = tree(os.path.join(many, "occlusion"), skip_summary=True)
    return {"tasks": plan["tasks"], "ran": result["ran"], "identical": a == b and len(a) > 10}


def main_same(sgy, work):
    c, client = cluster()
    try:
        one, many, ingest = same_ingest(sgy, work, client)
        occlusion = same_occlusion(one, many, client)
    finally:
        client.close()
        c.close()
    print(json.dumps({"ingest": ingest, "occlusion": occlusion}))


def remote_counts(summaries, voxels):
    """The tasks' fetched bytes and requests, summed, and per output voxel."""
    r = [s["remote"] for s in summaries]
    total = lambda k: sum(x[k] for x in r)
    req = lambda k: sum(x["requests"][k] for x in r)
    return {
        "input_shard_bytes_read": total("fetched_data_bytes"),
        "header_bytes_read": total("fetched_document_bytes"),
        "bytes_in": req("bytes_in"),
        "bytes_out": req("bytes_out"),
        "gets": req("gets"),
        "puts": req("puts"),
        "lists": req("lists"),
        "bytes_in_per_voxel": req("bytes_in") / voxels,
        "requests_per_voxel": (req("gets") + req("puts") + req("lists")) / voxels,
    }


def main_s3same(sgy, work, url, served):
    one = os.path.join(work, "one.zarr")
    c, client = cluster()
    try:
        call("ingest", sgy, "-o", one, "--brick", 16)
        plan = call("plan", "ingest", sgy, "-o", url, "--brick", 16, "--task-columns", 2)
        result = seisocc.dask.run(url, client, threads=1, memory="256MiB")
        ingest = {"tasks": plan["tasks"], "ran": result["ran"], "identical": same(one, served)}
        args = ["--radius", 4, "--mapping", "seismic-ramp:0.05,0.3"]
        call("occlusion", one, *args)
        plan = call("plan", "occlusion", url, *args, "--task-columns", 2)
        result = seisocc.dask.run(url, client)
    finally:
        client.close()
        c.close()
    a = tree(os.path.join(one, "occlusion"), skip_summary=True)
    b = tree(os.path.join(served, "occlusion"), skip_summary=True)
    level0 = os.path.join(served, "amplitude", "0")
    own = sum(os.path.getsize(p) for p in glob.glob(os.path.join(level0, "c*")))
    with open(os.path.join(served, "amplitude", "0", "zarr.json")) as f:
        voxels = 1
        for n in json.load(f)["shape"]:
            voxels *= n
    occlusion = {
        "tasks": plan["tasks"], "task_columns": plan["task_columns"], "ran": result["ran"],
        "identical": a == b and len(a) > 10, "own_input_shard_bytes": own,
        **remote_counts(result["summaries"], voxels),
    }
    print(json.dumps({"ingest": ingest, "occlusion": occlusion}))


def main_driver(store):
    c, client = cluster()
    pids = list(client.run(os.getpid).values())
    print(json.dumps({"workers": pids}), flush=True)
    seisocc.dask.run(store, client, retries=5, finalize=False)


def lock_pid(store, task):
    name = f".seisocc_tasks-{task:06d}.lock"
    if "://" in store:
        # The runner's lock is in its working copy.
        found = glob.glob(os.path.join(os.environ["SEISOCC_WORK_DIR"], "seisocc-work-*", "*", name))
        path = found[0] if found else ""
    else:
        path = os.path.join(store, name)
    try:
        with open(path) as f:
            return json.load(f)["pid"]
    except (OSError, ValueError, KeyError):
        return None


def parent_of(pid):
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


def main_killed(sgy, work, url=None, served=None):
    one = os.path.join(work, "one.zarr")
    many = url or os.path.join(work, "many.zarr")
    call("ingest", sgy, "-o", one, "--brick", 16)
    plan = call("plan", "ingest", sgy, "-o", many, "--brick", 16, "--task-columns", 1)
    tasks, stuck = plan["tasks"], 3
    env = dict(os.environ, SEISOCC_TASK_PAUSE_AFTER_COLUMNS="0", SEISOCC_TASK_PAUSE_TASK=str(stuck))
    driver = subprocess.Popen(
        [sys.executable, __file__, "driver", many],
        env=env, stdout=subprocess.PIPE, text=True, start_new_session=True,
    )
    workers = json.loads(driver.stdout.readline())["workers"]
    # Task 3 stops in its first column; its runner holds the task's lock.
    deadline = time.time() + 120
    pid = None
    while time.time() < deadline and pid is None:
        pid = lock_pid(many, stuck)
        time.sleep(0.1)
    assert pid is not None, "the stuck task never started"
    worker = parent_of(pid)
    assert worker in workers, (worker, workers)
    os.kill(worker, signal.SIGKILL)
    time.sleep(1.0)
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait()
    missing = seisocc.dask.missing(many)
    c, client = cluster()
    try:
        result = seisocc.dask.run(many, client)
    finally:
        client.close()
        c.close()
    print(json.dumps({
        "tasks": tasks,
        "missing_after_kill": missing,
        "ran_on_rerun": result["ran"],
        "identical": same(one, served or many),
    }))


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "same":
        main_same(sys.argv[2], sys.argv[3])
    elif mode == "killed":
        main_killed(sys.argv[2], sys.argv[3])
    elif mode == "s3same":
        main_s3same(*sys.argv[2:6])
    elif mode == "s3killed":
        main_killed(*sys.argv[2:6])
    elif mode == "driver":
        main_driver(sys.argv[2])
    else:
        sys.exit(f"unknown mode {mode}")
