#!/usr/bin/env python3
"""bench section `segy`: whole-survey read speed and memory, seisocc vs segyio.

Called by bench/run after the surveys exist (it generates nothing itself):

    segy_bench.py --seisocc BIN --reps N --out BLOCK.md IBM.sgy IEEE.sgy

For each survey (IBM float, IEEE float):
  1. warm-up: read the whole file once so every tool then reads from the page
     cache (page cache cannot be dropped here), and check residency;
  2. one untimed run of each statistics tool (also a warm-up), whose numbers
     cross-check seisocc's statistics against numpy's;
  3. N timed repetitions, alternating segyio / seisocc, each a fresh child
     measured by measure.py (wall time, ru_maxrss).
(Conversion into stores, seisocc ingest and its peers, is section `ingest`.)
Writes the Markdown block for RESULTS.md to --out; exit 1 if a statistics
tool (segyio or seisocc) failed, after writing the block.
"""
import argparse
import json
import os
import sys

import report
from measure import measure, residency, summarize, warm_read
from report import ROOT, mbps, rel, rss_split, shell_line

HERE = os.path.dirname(os.path.abspath(__file__))
PY = sys.executable  # the bench venv's python
GOAL = "seisocc ≥ segyio speed on IEEE, ≥ 2× on IBM; seisocc peak RSS < 100 MB"


def find_stats(obj):
    """seisocc's amplitude statistics: the object under a "stats" key if any,
    else the first object holding both "min" and "max" (depth-first)."""
    if isinstance(obj, dict):
        st = obj.get("stats")
        if isinstance(st, dict) and "min" in st and "max" in st:
            return st
        if "min" in obj and "max" in obj:
            return obj
        obj = list(obj.values())
    if isinstance(obj, list):
        for v in obj:
            hit = find_stats(v)
            if hit is not None:
                return hit
    return None


def cross_check(seisocc_out, segyio_out):
    """Compare seisocc's statistics with numpy's (float64) on the same cube."""
    try:
        mine = find_stats(json.loads(seisocc_out))
        ref = json.loads(segyio_out.strip().splitlines()[-1])["stats"]
    except (ValueError, KeyError, IndexError) as e:
        return f"not compared ({type(e).__name__}: unreadable output)"
    if mine is None:
        return "not compared: no object with min/max keys in seisocc's JSON"
    parts = []
    for k in ("min", "max", "mean", "rms"):
        if k in mine and isinstance(mine[k], (int, float)):
            a, b = float(mine[k]), ref[k]
            ok = abs(a - b) <= 1e-5 * max(1.0, abs(b))
            parts.append(f"{k} {a:.6g} vs {b:.6g} {'ok' if ok else 'MISMATCH'}")
    # Percentiles come from seisocc's histogram (a fast path): report how far they are from
    # numpy's, relative to the data's range, against the documented bound (2^-10 relative).
    worst = None
    for p in mine.get("percentiles", []):
        want = ref.get("percentiles", {}).get(str(float(p["percent"])))
        if want is not None:
            rel_err = abs(p["value"] - want) / max(abs(want), 1e-30)
            worst = rel_err if worst is None else max(worst, rel_err)
    if worst is not None:
        parts.append(f"percentiles 0.1/1/50/99/99.9: worst relative error {worst:.2e} "
                     f"{'ok' if worst <= 2 ** -10 else 'ABOVE the 2^-10 bound'}")
    return "; ".join(parts) or "not compared: no numeric min/max/mean/rms"


def bench_one(path, a, cmds):
    """All measurements for one survey file; returns a result dict."""
    size = os.path.getsize(path)
    res = {"path": path, "size": size, "warm_s": warm_read(path), "resident": residency(path)}
    seg_cmd = [PY, os.path.join(HERE, "segy_cube.py"), path]
    sei_cmd = [a.seisocc, "info", path, "--json"]
    cmds += [shell_line(seg_cmd), shell_line(sei_cmd)]

    # Untimed first runs: warm-up for both tools, and the statistics cross-check.
    chk_seg = measure(seg_cmd + ["--stats"], cwd=ROOT)
    chk_sei = measure(sei_cmd, cwd=ROOT)
    try:  # survey shape as segyio sees it, for the report
        res["shape"] = json.loads(chk_seg["stdout"].strip().splitlines()[-1])["shape"]
    except (ValueError, KeyError, IndexError):
        res["shape"] = None
    res["check"] = (cross_check(chk_sei["stdout"], chk_seg["stdout"])
                    if chk_seg["rc"] == chk_sei["rc"] == 0 else "not compared: a tool failed")

    # Timed repetitions, alternating the two tools so drift hits both alike.
    seg_runs, sei_runs = [], []
    for _ in range(a.reps):
        seg_runs.append(measure(seg_cmd, cwd=ROOT))
        sei_runs.append(measure(sei_cmd, cwd=ROOT))
    res["segyio"], res["seisocc"] = summarize(seg_runs), summarize(sei_runs)
    return res


def stat_rows(res):
    """Rows of the statistics table for one survey."""
    size, rows = res["size"], []
    fmt = res["label"]
    rows.append([fmt, "plain read (warm-up, reference)", res["warm_s"], "1 run",
                 res["size"] / 1e6 / res["warm_s"], "—", "—", "—"])
    for tool, label in (("segyio", "segyio `tools.cube` → numpy"),
                        ("seisocc", "seisocc `info --json` (full stats)")):
        t = res[tool]
        if "error" in t:
            rows.append([fmt, label, t["error"], "", "", "", "", ""])
            continue
        ratio = "—"
        if tool == "seisocc" and "error" not in res["segyio"]:
            ratio = f"{res['segyio']['median'] / t['median']:.2f}×"
        rows.append([fmt, label, t["median"], ", ".join(f"{w:.2f}" for w in t["walls"]),
                     mbps(size, t), t["rss"], rss_split(t), ratio])
    return rows


def goals(results):
    """Evaluate the section goal from the numbers; returns Markdown lines."""
    by = {r["label"]: r for r in results}
    lines, all_ok = [], True
    for label, need in (("IEEE", 1.0), ("IBM", 2.0)):
        r = by[label]
        if "error" in r["segyio"] or "error" in r["seisocc"]:
            lines.append(f"- {label} speed ≥ {need:g}× segyio: **not evaluated** (a tool failed)")
            all_ok = False
            continue
        ratio = r["segyio"]["median"] / r["seisocc"]["median"]
        ok = ratio >= need
        all_ok &= ok
        lines.append(f"- {label} speed ≥ {need:g}× segyio: {ratio:.2f}× → "
                     f"**{'met' if ok else 'NOT met'}**")
    rss = [r["seisocc"]["rss"] for r in results if "error" not in r["seisocc"]]
    if len(rss) == len(results):
        ok = max(rss) < 100
        all_ok &= ok
        worst = max((r["seisocc"] for r in results), key=lambda t: t["rss"])
        lines.append(f"- seisocc peak RSS < 100 MB: max {max(rss):.1f} MB (ru_maxrss; sampled "
                     f"anon {worst['anon']:.1f} MB, file-backed {worst['file']:.1f} MB) → "
                     f"**{'met' if ok else 'NOT met'}**")
    else:
        lines.append("- seisocc peak RSS < 100 MB: **not evaluated** (seisocc failed)")
        all_ok = False
    return [f"Goal: {GOAL}. Overall: **{'met' if all_ok else 'NOT met'}**."] + lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", required=True)
    ap.add_argument("ibm")
    ap.add_argument("ieee")
    a = ap.parse_args()
    a.seisocc = os.path.abspath(a.seisocc)
    load_start = os.getloadavg()

    cmds, results = report.run_surveys("segy", a, bench_one)

    sizes = ", ".join(f"{r['label']} {rel(r['path'])} {r['size'] / 1e6:.1f} MB" for r in results)
    shape = next((r["shape"] for r in results if r["shape"]), None)
    dims = (f"{shape[0]} inlines × {shape[1]} crosslines × {shape[2]} samples"
            if shape else "shape unknown (segyio failed)")
    hdr = ["format", "tool", "median wall s", "runs (s)", "MB/s", "peak RSS MB",
           "anon / file MB", "seisocc/segyio speed"]
    out = ["## segy: whole-survey read, seisocc vs segyio", ""]
    out += report.machine_lines() + [report.load_line(load_start)]
    out += report.versions(a.seisocc, ("segyio", "numpy")) + [""]
    out += [f"Survey: synthetic `layers`, {dims}; {sizes}.",
            f"Each tool: one untimed warm-up run, then {a.reps} timed runs (median shown), "
            "each in a fresh child process; wall time is the whole process "
            "(includes Python start-up and imports for segyio). Page cache cannot be "
            "dropped here, so the file is read once first and every run reads from the "
            "page cache (resident after warm-up: "
            + ", ".join(f"{r['label']} {r['resident']}" for r in results) + "). "
            "MB = 10^6 bytes; MB/s = file bytes / median wall; peak RSS = ru_maxrss of the "
            "child, which also counts resident pages of memory-mapped files; anon / file = "
            "peaks of RssAnon / RssFile sampled every 20 ms from /proc (child process only). "
            "Note segyio only decodes into memory (RSS ≈ cube size by design), while seisocc "
            "also computes amplitude statistics over every sample.", ""]
    out += ["Commands (besides these, per file: the warm-up read and one untimed "
            "`segy_cube.py PATH --stats` for the cross-check):", "", "```"]
    out += list(dict.fromkeys(cmds)) + ["```", ""]
    out += [report.md_table(hdr, [row for r in results for row in stat_rows(r)])]
    out += ["Statistics cross-check (seisocc vs numpy float64 on segyio's cube):", ""]
    out += [f"- {r['label']}: {r['check']}" for r in results] + [""]
    out += goals(results) + [""]
    out += ["Conversion into stores (seisocc ingest, OpenVDS, MDIO) is section `ingest`."]
    with open(a.out, "w") as f:
        f.write("\n".join(out))
    failed = any("error" in r[t] for r in results for t in ("segyio", "seisocc"))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
