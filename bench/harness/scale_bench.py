#!/usr/bin/env python3
"""bench section `scale`: plans of tasks on a dask.distributed LocalCluster of 1 and of 2
worker processes (1 thread each), through the seisocc Python package (python/).

    scale_bench.py --seisocc BIN --survey LAYERS.sgy --store STORE.zarr --reps N --out BLOCK.md

For ingest (`plan ingest --task-columns 2`) and then occlusion of that store (`plan occlusion
--radius 8 --task-columns 2`): runs with 1 and 2 workers alternated (N each; the cluster is
started before the clock and a fresh store planned for every run), the median wall time of
the tasks and of finalize, the speed-up of 2 workers over 1, and beside them one process of
the binary (`seisocc ingest` / `seisocc occlusion`, `--threads 1` and `--threads 2`) on the
same machine in the same run. Occlusion's reads: the input bricks the tasks decoded per
brick of their own output (the halo's cost; the bound is (G+2)²/G²).

Then the same plans with the store on a real S3 server (s3s-fs on 127.0.0.1, from
`$SEISOCC_S3S_FS` or ~/.cargo/bin; the section says so when it is missing) and 2 workers:
the tasks' and finalize's time beside the file system's, bytes and requests per output voxel,
and the input shard bytes the occlusion tasks fetched over the input level's.
"""
import glob
import json
import os
import shutil
import socket
import statistics
import subprocess
import time
import warnings

from report import load_line, machine_lines, md_table, shell_line, store_bench_args, versions

os.environ.setdefault("PYTHONWARNINGS", "ignore")
warnings.simplefilter("ignore")

G = 2
RADIUS = 8


def timed(cmd):
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{shell_line(cmd)}: {r.stderr}")
    return time.perf_counter() - t


def tasks_run(client, store, seisocc_dask):
    """(seconds of the tasks, seconds of finalize, the tasks' summaries): `seisocc.dask.run`
    without its finalize, then finalize timed apart."""
    from seisocc import call

    t = time.perf_counter()
    summaries = seisocc_dask.run(store, client, threads=1, finalize=False)["summaries"]
    tasks_s = time.perf_counter() - t
    t = time.perf_counter()
    call("task", "finalize", store)
    return tasks_s, time.perf_counter() - t, summaries


def s3_server(root):
    """s3s-fs on a free port with bucket `bench` under `root`: (process, endpoint) or None."""
    binary = os.environ.get("SEISOCC_S3S_FS") or os.path.expanduser("~/.cargo/bin/s3s-fs")
    if not os.path.exists(binary):
        return None
    os.makedirs(os.path.join(root, "bench"), exist_ok=True)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([binary, "--host", "127.0.0.1", "--port", str(port), "--access-key", "bench",
                             "--secret-key", "bench-secret", root],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
            break
        except OSError:
            time.sleep(0.05)
    os.environ.update(AWS_ACCESS_KEY_ID="bench", AWS_SECRET_ACCESS_KEY="bench-secret",
                      AWS_ENDPOINT_URL=f"http://127.0.0.1:{port}", AWS_REGION="us-east-1")
    return proc


def s3_rows(proc, root, client, survey, seisocc_dask, call, reps):
    """Per stage on S3 with the 2-worker client: median tasks s, finalize s, and the summed
    requests of the tasks and finalize per output voxel."""
    if proc is None:
        return None
    from seisocc import call as call_json
    out = {}
    try:
        for rep in range(reps):
            url = f"s3://bench/scale_{rep}.zarr"
            served = os.path.join(root, "bench", f"scale_{rep}.zarr")
            for stage, plan in (("ingest", ["plan", "ingest", survey, "-o", url, "--task-columns", G]),
                                ("occlusion", ["plan", "occlusion", url, "--radius", RADIUS, "--task-columns", G])):
                call(*plan)
                t = time.perf_counter()
                summaries = seisocc_dask.run(url, client, threads=1, finalize=False)["summaries"]
                tasks_s = time.perf_counter() - t
                t = time.perf_counter()
                fin = call_json("task", "finalize", url)
                fin_s = time.perf_counter() - t
                with open(os.path.join(served, "amplitude", "0", "zarr.json")) as f:
                    voxels = 1
                    for n in json.load(f)["shape"]:
                        voxels *= n
                remotes = [s["remote"] for s in summaries]
                req = lambda k, r=remotes: sum(x["requests"][k] for x in r)
                level0 = sum(os.path.getsize(p) for p in glob.glob(os.path.join(served, "amplitude", "0", "c*")))
                row = out.setdefault(stage, {"tasks": [], "finalize": [], "n": len(summaries)})
                row["tasks"].append(tasks_s)
                row["finalize"].append(fin_s)
                row.update(
                    bytes_in=req("bytes_in") / voxels, bytes_out=req("bytes_out") / voxels,
                    gets=req("gets"), puts=req("puts"), lists=req("lists"), voxels=voxels,
                    data_read=sum(x["fetched_data_bytes"] for x in remotes) / max(1, level0),
                    fin_requests=sum(fin["remote"]["requests"][k] for k in ("gets", "puts", "lists", "copies", "deletes")),
                )
            shutil.rmtree(served, ignore_errors=True)
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(root, ignore_errors=True)
    return out


def main():
    a = store_bench_args()
    os.environ["SEISOCC_BIN"] = a.seisocc
    from distributed import Client, LocalCluster

    import seisocc.dask as seisocc_dask
    from seisocc import call

    start = os.getloadavg()
    work = os.path.dirname(os.path.abspath(a.out))
    base = a.store
    occ_args = ["--radius", RADIUS]

    # One process of the binary, as the peer of each cluster size.
    single = {}
    for threads in (1, 2):
        ingest_t, occ_t = [], []
        for _ in range(a.reps):
            shutil.rmtree(base, ignore_errors=True)
            ingest_t.append(timed([a.seisocc, "ingest", a.survey, "-o", base, "--threads", str(threads)]))
            occ_t.append(timed([a.seisocc, "occlusion", base, *map(str, occ_args), "--threads", str(threads)]))
        single[threads] = (statistics.median(ingest_t), statistics.median(occ_t))

    # The S3 server first: the workers take its settings from the environment they start with.
    s3root = os.path.join(work, "s3root")
    shutil.rmtree(s3root, ignore_errors=True)
    s3proc = s3_server(s3root)
    clusters = {}
    for w in (1, 2):
        c = LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None)
        clusters[w] = (c, Client(c))
    runs = {(stage, w): [] for stage in ("ingest", "occlusion") for w in (1, 2)}
    reads = []
    tasks = {}
    try:
        for rep in range(a.reps):
            for w in ((1, 2) if rep % 2 == 0 else (2, 1)):
                client = clusters[w][1]
                store = os.path.join(work, f"scale_{w}.zarr")
                shutil.rmtree(store, ignore_errors=True)
                t = time.perf_counter()
                p = call("plan", "ingest", a.survey, "-o", store, "--task-columns", G)
                plan_s = time.perf_counter() - t
                tasks_s, fin_s, _ = tasks_run(client, store, seisocc_dask)
                runs[("ingest", w)].append((plan_s, tasks_s, fin_s))
                tasks["ingest"] = p["tasks"]
                t = time.perf_counter()
                p = call("plan", "occlusion", store, *occ_args, "--task-columns", G)
                plan_s = time.perf_counter() - t
                tasks_s, fin_s, summaries = tasks_run(client, store, seisocc_dask)
                runs[("occlusion", w)].append((plan_s, tasks_s, fin_s))
                tasks["occlusion"] = p["tasks"]
                reads.append(sum(s["input_bricks"] for s in summaries) / max(1, sum(s["own_bricks"] for s in summaries)))
                shutil.rmtree(store, ignore_errors=True)
        s3 = s3_rows(s3proc, s3root, clusters[2][1], a.survey, seisocc_dask, call, a.reps)
    finally:
        for c, client in clusters.values():
            client.close()
            c.close()
    shutil.rmtree(base, ignore_errors=True)

    rows = []
    for stage, k in (("ingest", 0), ("occlusion", 1)):
        med = {w: [statistics.median(x[i] for x in runs[(stage, w)]) for i in range(3)] for w in (1, 2)}
        for w in (1, 2):
            plan_s, tasks_s, fin_s = med[w]
            total = plan_s + tasks_s + fin_s
            one = single[w][k]
            rows.append([
                stage, tasks[stage], w, f"{plan_s:.2f}", f"{tasks_s:.2f}", f"{fin_s:.2f}", f"{total:.2f}",
                f"{med[1][1] / tasks_s:.2f}×", f"{one:.2f}", f"{one / total:.2f}×",
            ])
    lines = [
        "## scale: plans of tasks on a Dask cluster of 1 and 2 worker processes",
        "",
        *machine_lines(),
        *versions(a.seisocc, ["dask", "distributed"]),
        load_line(start),
        "",
        f"`seisocc synth layers` survey `{os.path.basename(a.survey)}`; tasks of {G}² columns of 64³ bricks "
        f"(`seisocc plan ingest … --task-columns {G}`, then `seisocc plan occlusion STORE --radius {RADIUS} "
        f"--task-columns {G}`), run by `seisocc.dask` on a `LocalCluster` of W worker processes of 1 thread "
        f"(each task `seisocc task run --threads 1`), finalized by `seisocc task finalize`; medians of "
        f"{a.reps} runs per W, the two sizes alternated, every run from a fresh plan. *speed-up*: the "
        "tasks' time with 1 worker over this one's. *one process*: `seisocc ingest` / `seisocc occlusion` "
        "with `--threads W`, in the same run; *its time / total*: above 1× the cluster is faster.",
        "",
        md_table(["stage", "tasks", "workers", "plan s", "tasks s", "finalize s", "total s",
                  "speed-up (tasks)", "one process s", "one process / total"], rows),
        "",
        f"- occlusion's input read per output brick (bricks decoded by the tasks over their own): "
        f"{statistics.median(reads):.2f} (bound (G+2)²/G² = {(G + 2) ** 2 / G ** 2:.2f}; the survey's "
        "faces need no halo)",
        *[f"- {stage}: each task's cost beyond one process's share (its process, the survey opened, "
          f"its syncs and halo): "
          f"{(statistics.median(x[1] for x in runs[(stage, 1)]) - single[1][k]) / tasks[stage]:.3f} s"
          for stage, k in (("ingest", 0), ("occlusion", 1))],
        "- the stores the cluster wrote are the single process's byte for byte (tests/tasks.rs, "
        "tests/dask.rs, tests/s3.rs)",
    ]
    if s3 is None:
        lines += ["", "S3: not measured (s3s-fs is not installed: scripts/test installs it)"]
    else:
        fs_med = {stage: [statistics.median(x[i] for x in runs[(stage, 2)]) for i in (1, 2)]
                  for stage in ("ingest", "occlusion")}
        s3_table = []
        for stage in ("ingest", "occlusion"):
            r = s3[stage]
            t, fin = statistics.median(r["tasks"]), statistics.median(r["finalize"])
            s3_table.append([
                stage, r["n"], f"{t:.2f}", f"{t / fs_med[stage][0]:.2f}×", f"{fin:.2f}",
                f"{fin / fs_med[stage][1]:.2f}×", f"{r['bytes_in']:.2f}", f"{r['bytes_out']:.2f}",
                f"{(r['gets'] + r['puts'] + r['lists']) * 1e6 / r['voxels']:.1f}",
                f"{r['data_read']:.2f}" if stage == "occlusion" else "—", r["fin_requests"],
            ])
        lines += [
            "",
            "The same plans with the store on S3 (s3s-fs on 127.0.0.1, its objects on this machine's disk), "
            f"2 workers, medians of {a.reps} runs. *bytes in/out per voxel*: what the tasks fetched and "
            "uploaded over the level-0 voxels (4 bytes each as f32); *requests per 10⁶ voxels*: the tasks' GETs, "
            "PUTs and listings; *input fetched / level 0*: occlusion's input shard bytes fetched over the "
            f"input level's (the bound (G+2)²/G² = {(G + 2) ** 2 / G ** 2:.2f}); finalize's requests include "
            "the server-side copies of the volume from its staging name. s3s-fs answers each request's body "
            "about 40 ms after its head (seen with strace: its two writes meet the client's delayed "
            "acknowledgement), so the times here are bound by requests one after the other, not bytes; the "
            "bytes and requests are what carry over to S3.",
            "",
            md_table(["stage", "tasks", "tasks s", "vs file system", "finalize s", "vs file system",
                      "bytes in / voxel", "bytes out / voxel", "requests / 10⁶ voxels",
                      "input fetched / level 0", "finalize requests"], s3_table),
        ]
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(json.dumps({"single": single, "runs": {f"{k[0]}/{k[1]}": v for k, v in runs.items()}}))


if __name__ == "__main__":
    main()
