#!/usr/bin/env python3
"""Run one command once in a fresh child process; report wall time and peak RSS.

    bench/measure.py CMD [ARGS...]
      -> {"wall_s": ..., "max_rss_mb": ..., "anon_mb": ..., "file_mb": ..., "rc": ...}

max_rss_mb is ru_maxrss from the rusage that wait4() returns for that one
child (KiB on Linux), so every run is measured on its own; it covers the child
and the descendants it waited for. Note ru_maxrss also counts file-backed
pages a process has resident, e.g. a memory-mapped input file it has touched.
To tell those apart, anon_mb and file_mb are the peaks of RssAnon and RssFile
in /proc/PID/status, sampled every 20 ms (the child process only; a spike
shorter than that can be missed). MB here means 10^6 bytes.

Also importable: measure(cmd) returns the same dict plus the child's stdout
and stderr, for the section scripts, and so are the helpers they share:
timed()/summarize() for repeated runs, warm_read()/residency() for the page
cache, rm() for tool outputs.
"""
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import report

SAMPLE_S = 0.02


def _sample_rss(pid, peak, done):
    """Track peak RssAnon/RssFile (kB) of pid in `peak` until `done` is set."""
    path = f"/proc/{pid}/status"
    while not done.is_set():
        try:
            with open(path) as f:
                for line in f:
                    key = line.split(":", 1)[0]
                    if key in peak:
                        peak[key] = max(peak[key], int(line.split()[1]))
        except (OSError, ValueError, IndexError):
            return  # the child is gone (or a zombie without memory fields)
        done.wait(SAMPLE_S)


def measure(cmd, cwd=None, env=None):
    """Run `cmd` (list of str) once; return the measurements plus stdout, stderr."""
    # Child output goes to temp files, not pipes, so nothing in this process
    # has to drain them while we block in wait4().
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        try:
            proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=cwd, env=env)
        except OSError as e:  # e.g. a peer tool that is not installed
            return {"wall_s": 0.0, "cpu_s": 0.0, "max_rss_mb": 0.0, "anon_mb": 0.0, "file_mb": 0.0,
                    "rc": 127, "stdout": "", "stderr": f"cannot run {cmd[0]}: {e.strerror or e}"}
        peak, done = {"RssAnon": 0, "RssFile": 0}, threading.Event()
        sampler = threading.Thread(target=_sample_rss, args=(proc.pid, peak, done), daemon=True)
        sampler.start()
        _, status, ru = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        done.set()
        sampler.join()
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return {
            "wall_s": wall,
            "cpu_s": ru.ru_utime + ru.ru_stime,
            "max_rss_mb": ru.ru_maxrss * 1024 / 1e6,
            "anon_mb": peak["RssAnon"] * 1024 / 1e6,
            "file_mb": peak["RssFile"] * 1024 / 1e6,
            "rc": proc.returncode,
            "stdout": out.read().decode(errors="replace"),
            "stderr": err.read().decode(errors="replace"),
        }


def summarize(runs):
    """Collapse repeated measure() results: median wall, peak memory over the
    runs, the last run (for its output); the first failure wins instead."""
    for r in runs:
        if r["rc"] != 0:
            return {"error": f"rc={r['rc']}: "
                             f"{report.error_summary(r['stderr'] + chr(10) + r['stdout'])}"}
    walls = [r["wall_s"] for r in runs]
    return {"walls": walls, "median": statistics.median(walls),
            "cpu": statistics.median(r["cpu_s"] for r in runs),
            "rss": max(r["max_rss_mb"] for r in runs),
            "anon": max(r["anon_mb"] for r in runs),
            "file": max(r["file_mb"] for r in runs), "last": runs[-1]}


def timed(cmd, reps, cleanup=None, cwd=None):
    """Run cmd reps times (stopping at a failure, calling cleanup() after each run)."""
    runs = []
    for _ in range(reps):
        runs.append(measure(cmd, cwd=cwd))
        if cleanup:
            cleanup()
        if runs[-1]["rc"] != 0:
            break
    return summarize(runs)


def warm_read(path):
    """Read the file once (16 MiB blocks) into the page cache; return seconds."""
    t0 = time.perf_counter()
    with open(path, "rb", buffering=0) as f:
        while f.read(16 << 20):
            pass
    return time.perf_counter() - t0


def residency(path):
    """fincore's resident fraction of the file, e.g. '100%', or '?'."""
    out = report.sh(f"fincore --bytes --noheadings --output RES,SIZE '{path}'").split()
    try:
        return f"{100 * int(out[0]) / int(out[1]):.0f}%"
    except (IndexError, ValueError):
        return "?"


def rm(path):
    """Delete a tool's output (a file or a directory store) if present."""
    if os.path.isdir(path):
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.exists(path):
        os.remove(path)


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: measure.py CMD [ARGS...]")
    r = measure(sys.argv[1:])
    # The child's own output is passed through on stderr so stdout stays JSON.
    sys.stderr.write(r.pop("stdout") + r.pop("stderr"))
    print(json.dumps(r))
    sys.exit(0 if r["rc"] == 0 else 1)


if __name__ == "__main__":
    main()
