#!/usr/bin/env python3
"""bench section `ingest`: SEG-Y -> brick store, seisocc ingest vs OpenVDS and MDIO.

Called by bench/run after the surveys exist (it generates nothing itself):

    ingest_bench.py --seisocc BIN --reps N --peer-reps M --out BLOCK.md IBM.sgy IEEE.sgy

For each survey (IBM float, IEEE float):
  1. warm-up: read the whole file once into the page cache, then one untimed
     `seisocc info --json` for the data's RMS amplitude (quantisation errors
     are also given relative to it);
  2. MDIO segy_to_mdio -> .mdio (mdio_ingest.py), M runs;
  3. rounds, each running OpenVDS SEGYImport -> .vds (64^3 bricks, its default
     LODs and compression, read back with VDSInfo; in the first M rounds) and
     then every seisocc ingest variant (VARIANTS below; in the first N rounds)
     once, so that drift hits the peer and the variants alike.
Every run is a fresh child measured by measure.py (wall, ru_maxrss, sampled
anon/file RSS); its output is sized with `du -sb` and deleted right after, so
at most one output (about 1 GB) exists at a time. Writes the Markdown block
for RESULTS.md to --out; exits 1 if a tool failed, after writing the block.
"""
import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys

import report
from measure import measure, residency, rm, summarize, warm_read
from report import ROOT, mbps, rel, rss_split, shell_line

HERE = os.path.dirname(os.path.abspath(__file__))
PY = sys.executable  # the bench venv's python
VENV_BIN = os.path.dirname(PY)

# seisocc ingest variants: key (also the output's suffix), label, extra arguments.
# The zstd level is passed as --zstd-level=L so that a negative level is not
# taken for an option. "default level" is the one `seisocc ingest --help` names
# (the block's header says which).
VARIANTS = [
    ("dflt", "defaults: none, shuffle, default level", ["--quantize", "none"]),
    ("z1", "none, shuffle, zstd 1", ["--quantize", "none", "--zstd-level=1"]),
    ("z3", "none, shuffle, zstd 3", ["--quantize", "none", "--zstd-level=3"]),
    ("z1n", "none, no shuffle, zstd 1 (the earlier default)",
     ["--quantize", "none", "--no-shuffle", "--zstd-level=1"]),
    ("i16", "i16, shuffle, default level", ["--quantize", "i16"]),
    ("i8", "i8, default level", ["--quantize", "i8"]),
    ("m256", "defaults, --memory 256MiB", ["--quantize", "none", "--memory", "256MiB"]),
]
BRICK = "64"  # brick edge for seisocc and OpenVDS alike
UNITS = {"B": 1, "KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40,
         "KB": 10**3, "MB": 10**6, "GB": 10**9, "TB": 10**12}


def parse_size(text):
    """Bytes in a size like '256MiB' or '1 GiB' (seisocc's --memory syntax), or None."""
    m = re.fullmatch(r"\s*([0-9.]+)\s*([KMGT]i?B|B)\s*", text or "")
    return int(float(m.group(1)) * UNITS[m.group(2)]) if m else None


def help_default(seisocc, option):
    """The default of `--option` as `seisocc ingest --help` states it, or None."""
    helptext = report.sh(f"'{seisocc}' ingest --help")
    m = re.search(rf"--{option}\b.*?\[default:\s*([^\]]+?)\s*\]", helptext, re.S)
    return m.group(1) if m else None


def default_budget(seisocc):
    """The --memory default as `seisocc ingest --help` states it: (text, bytes)."""
    text = help_default(seisocc, "memory")
    return (text, parse_size(text)) if text else (None, None)


def du(path):
    """Apparent size in bytes of a file or directory (du -sb), or None."""
    out = report.sh(f"du -sb '{path}' 2>/dev/null").split()
    return int(out[0]) if out and out[0].isdigit() else None


def last_json(text):
    """The JSON object a tool printed on stdout: all of it, else its last line."""
    for cand in (text, text.strip().splitlines()[-1] if text.strip() else ""):
        try:
            return json.loads(cand)
        except ValueError:
            pass
    return None


def vds_layout(path):
    """Brick size, LOD levels and compression of a .vds, read back with VDSInfo."""
    try:
        out = subprocess.run([os.path.join(VENV_BIN, "VDSInfo"), "--layout",
                              "--compression-info", path],
                             capture_output=True, text=True, timeout=60).stdout
        info = json.loads(out[out.index("{"):])
        lay = info["layoutDescriptor"]
        return (f"{lay['brickSize'].replace('BrickSize_', 'brick ')}, "
                f"{lay['lodLevels'].replace('LODLevels_', 'LOD levels ')}, "
                f"compression {info['compressionInfo']['compressionMethod']}")
    except (OSError, ValueError, KeyError, subprocess.SubprocessError) as e:
        return f"VDSInfo failed ({type(e).__name__})"


def run_once(cmd, out, inspect=None):
    """One measured run writing `out` (deleted before and after); adds the
    output's du size, and inspect(out)'s note when given, to measure()'s dict."""
    rm(out)
    r = measure(cmd, cwd=ROOT)
    r["out_bytes"] = du(out) if r["rc"] == 0 else None
    if inspect and r["rc"] == 0:
        r["note"] = inspect(out)
    rm(out)
    return r


def collect(runs):
    """summarize() plus the output sizes: the last run's, and every run's."""
    t = summarize(runs)
    if "error" not in t:
        sizes = [r["out_bytes"] for r in runs]
        t["bytes"] = sizes[-1]
        t["sizes"] = sizes
    return t


def bench_one(path, a, cmds):
    """All measurements for one survey file; returns a result dict."""
    res = {"path": path, "size": os.path.getsize(path), "warm_s": warm_read(path),
           "resident": residency(path), "rows": {}}
    info_cmd = [a.seisocc, "info", path, "--json"]
    info = measure(info_cmd, cwd=ROOT)
    try:
        res["data_rms"] = float(last_json(info["stdout"])["stats"]["rms"])
    except (TypeError, KeyError, ValueError):
        res["data_rms"] = None
    cmds.append(shell_line(info_cmd) + "    # untimed: data RMS amplitude")

    stem = os.path.splitext(path)[0]
    vds, mdio = stem + ".vds", stem + ".mdio"
    vds_cmd = [os.path.join(VENV_BIN, "SEGYImport"), "--vdsfile", vds, "--brick-size", BRICK,
               "-q", "--disable-print-text-header", path]
    mdio_cmd = [PY, os.path.join(HERE, "mdio_ingest.py"), path, mdio]
    cmds += [shell_line(vds_cmd), shell_line(mdio_cmd)]
    # MDIO (20-40 s a run) first; OpenVDS runs in the rounds below, next to the seisocc
    # variants, so that the machine's drift (a shared 2-vCPU VM) hits both alike.
    print(f"ingest:   mdio x{a.peer_reps}", file=sys.stderr, flush=True)
    runs = []
    for _ in range(a.peer_reps):
        runs.append(run_once(mdio_cmd, mdio))
        if runs[-1]["rc"] != 0:
            break
    res["rows"]["mdio"] = collect(runs)

    # Rounds: each runs OpenVDS (in its first --peer-reps rounds) and then every seisocc
    # variant (in its first --reps rounds) once.
    variants = {"vds": (vds_cmd, vds, [])}
    for key, _, extra in VARIANTS:
        out = f"{stem}.{key}.zarr"
        variants[key] = ([a.seisocc, "ingest", path, "-o", out, "--brick", BRICK]
                         + extra + ["--json"], out, [])
        cmds.append(shell_line(variants[key][0]))
    for i in range(max(a.reps, a.peer_reps)):
        print(f"ingest:   round {i + 1}/{max(a.reps, a.peer_reps)} (OpenVDS and seisocc)",
              file=sys.stderr, flush=True)
        for key, (cmd, out, runs) in variants.items():
            if i >= (a.peer_reps if key == "vds" else a.reps):
                continue
            if not runs or runs[-1]["rc"] == 0:  # stop a tool at its first failure
                runs.append(run_once(cmd, out, vds_layout if key == "vds" else None))
    res["rows"]["vds"] = collect(variants.pop("vds")[2])
    for key, (_, _, runs) in variants.items():
        res["rows"][key] = collect(runs)
        if "error" not in res["rows"][key]:
            res["rows"][key]["summary"] = last_json(runs[-1]["stdout"]) or {}
    return res


def quant_errors(summary, data_rms):
    """(max abs, rms) error cells from the ingest summary's quantisation object."""
    q = summary.get("quantisation")
    if not isinstance(q, dict):
        return "—", "—"
    try:
        mx, rms = float(q["max_abs"]), math.sqrt(float(q["sum_sq"]) / float(q["count"]))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return "? (bad summary)", "?"
    relf = (lambda v: f" ({v / data_rms:.2e})") if data_rms else (lambda v: " (? no data rms)")
    return f"{mx:.4g}{relf(mx)}", f"{rms:.4g}{relf(rms)}"


def seisocc_note(t):
    """Notes for a seisocc row from its --json summary."""
    s = t.get("summary", {})
    cr = s.get("compression_ratio")
    note = (f"levels {s.get('levels', '?')}, bricks {s.get('bricks_stored', '?')} stored / "
            f"{s.get('bricks_empty', '?')} empty, compression_ratio "
            + (f"{cr:.3f}" if isinstance(cr, (int, float)) else "?"))
    if isinstance(s.get("store_bytes"), int) and t["bytes"]:
        if abs(s["store_bytes"] - t["bytes"]) > 0.01 * t["bytes"]:
            note += f"; JSON store_bytes {s['store_bytes'] / 1e6:.1f} MB"
    return note


def table_rows(res):
    labels = [("vds", "OpenVDS `SEGYImport` → .vds"), ("mdio", "MDIO `segy_to_mdio` → .mdio")]
    labels += [(k, f"seisocc ingest ({lab})") for k, lab, _ in VARIANTS]
    rows = []
    for key, label in labels:
        t = res["rows"][key]
        if "error" in t:
            rows.append([res["label"], label, t["error"]] + [""] * 10)
            continue
        if key == "vds":
            note = t["last"].get("note", "")
        elif key == "mdio":
            note = "; ".join((last_json(t["last"]["stdout"]) or {}).get("notes", []))
        else:
            note = seisocc_note(t)
        if len(set(t["sizes"])) > 1 and None not in t["sizes"]:
            note += (f"; output size varied between runs by up to "
                     f"{max(t['sizes']) - min(t['sizes'])} bytes (last shown)")
        size = (t["bytes"] / 1e6, f"{t['bytes'] / res['size']:.3f}") if t["bytes"] else ("?", "?")
        err = quant_errors(t.get("summary", {}), res["data_rms"])
        rows.append([res["label"], label, t["median"], ", ".join(f"{w:.2f}" for w in t["walls"]),
                     mbps(res["size"], t), t["cpu"], t["rss"], rss_split(t), *size, *err, note])
    return rows


def verdict(ok):
    return "met" if ok else "NOT met"


def goals(results, budget_text, budget):
    """The section goals, evaluated from the numbers; returns Markdown lines."""
    lines, all_ok = [], True

    def add(ok, text):
        nonlocal all_ok
        all_ok &= bool(ok)
        lines.append(f"- {text} → **{'not evaluated' if ok is None else verdict(ok)}**")

    for r in results:
        f, rows = r["label"], r["rows"]
        vds, z1, m256 = rows["vds"], rows["dflt"], rows["m256"]
        if "error" in vds or "error" in z1 or not (vds["bytes"] and z1["bytes"]):
            add(None, f"{f}: seisocc (defaults) ≥ 2× OpenVDS SEGYImport throughput "
                      "and output smaller: a tool failed")
        else:
            # Judged by the rounds' paired ratios: in each round OpenVDS runs and then, seconds
            # later, seisocc's defaults, so a pair shares the machine's state, while the medians
            # of the two rows can come from rounds minutes apart (this VM's speed drifts by a
            # third within minutes).
            ratio = vds["median"] / z1["median"]
            pairs = [v / s for v, s in zip(vds["walls"], z1["walls"])]
            paired = statistics.median(pairs)
            add(paired >= 2, f"{f}: seisocc (defaults) ≥ 2× OpenVDS SEGYImport throughput: "
                             f"median of the rounds' paired ratios {paired:.2f}× "
                             f"({', '.join(f'{p:.2f}' for p in pairs)}); medians' ratio "
                             f"{ratio:.2f}× ({mbps(r['size'], z1):.0f} vs "
                             f"{mbps(r['size'], vds):.0f} MB/s; CPU time, user + sys: "
                             f"{z1['cpu']:.2f} vs {vds['cpu']:.2f} s)")
            lossless = [(rows[k]["bytes"], lab) for k, lab, ex in VARIANTS
                        if "none" in ex and "error" not in rows[k] and rows[k]["bytes"]]
            best = min(lossless) if lossless else None
            add(z1["bytes"] < vds["bytes"],
                f"{f}: seisocc (defaults) output smaller than OpenVDS's: {z1['bytes'] / 1e6:.1f} vs "
                f"{vds['bytes'] / 1e6:.1f} MB ({z1['bytes'] / vds['bytes']:.3f}×; smallest "
                f"lossless seisocc: {best[1]}, {best[0] / 1e6:.1f} MB)")
        for t, text, limit in ((m256, "--memory 256MiB", parse_size("256MiB")),
                               (z1, f"default --memory {budget_text}", budget)):
            if "error" in t or not limit:
                add(None, f"{f}: peak RSS under the {text} budget: "
                          + ("run failed" if "error" in t else "budget unknown"))
                continue
            add(t["rss"] * 1e6 < limit,
                f"{f}: peak RSS under the {text} budget ({limit / 1e6:.1f} MB): {t['rss']:.1f} "
                f"MB ru_maxrss ({t['rss'] * 1e6 / limit:.0%} of it; sampled anon "
                f"{t['anon']:.1f} MB ({'under' if t['anon'] * 1e6 < limit else 'over'} on its "
                f"own), file-backed {t['file']:.1f} MB)")
    return [f"Goals, computed from the rows above. Overall: **{verdict(all_ok)}**."] + lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--reps", type=int, default=2, help="runs per seisocc variant (min 2)")
    ap.add_argument("--peer-reps", type=int, default=1, help="runs per peer (OpenVDS, MDIO)")
    ap.add_argument("--out", required=True)
    ap.add_argument("ibm")
    ap.add_argument("ieee")
    a = ap.parse_args()
    a.seisocc = os.path.abspath(a.seisocc)
    load_start = os.getloadavg()
    budget_text, budget = default_budget(a.seisocc)
    default_level = help_default(a.seisocc, "zstd-level") or "?"

    cmds, results = report.run_surveys("ingest", a, bench_one)

    sizes = ", ".join(f"{r['label']} {rel(r['path'])} {r['size'] / 1e6:.1f} MB "
                      f"(data rms {r['data_rms'] or float('nan'):.4g})" for r in results)
    hdr = ["format", "tool", "median wall s", "runs (s)", "MB/s", "median CPU s", "peak RSS MB",
           "anon / file MB", "output MB", "output / SEG-Y", "max abs err (÷ data rms)",
           "rms err (÷ data rms)", "notes"]
    out = ["## ingest: SEG-Y → brick store, seisocc vs OpenVDS and MDIO", ""]
    out += report.machine_lines() + [report.load_line(load_start)]
    out += report.versions(a.seisocc, ("openvds", "multidimio")) + [""]
    out += [f"Surveys (the `segy` section's): {sizes}.",
            "The machine is shared with other work (builds, tests), so timings are noisy: "
            "compare rows of one block, and see the load average above.",
            f"seisocc variants: {a.reps} rounds, each running OpenVDS (in the first "
            f"{a.peer_reps}) and then every variant once (median shown), the defaults first, "
            "so that the throughput goal is judged round by round: OpenVDS's wall over "
            "seisocc's in the same round, seconds apart (the median of those ratios; the "
            f"medians' ratio is given beside it). MDIO: {a.peer_reps} "
            f"run(s) before the rounds. Every run is a fresh child "
            "process, reading the SEG-Y from the page cache (resident after warm-up: "
            + ", ".join(f"{r['label']} {r['resident']}" for r in results) + "); its output "
            "goes next to the survey, does not exist beforehand, and is deleted after sizing. "
            "MB = 10^6 bytes; MB/s = SEG-Y file bytes / median wall; CPU s = the child's user + "
            "system time (wait4's rusage), median over the runs; peak RSS = ru_maxrss "
            "(also counts resident pages of a memory-mapped input); anon / file = sampled "
            "peaks of RssAnon / RssFile; output = `du -sb`. Errors of quantised stores come "
            "from seisocc's --json summary (rms = sqrt(sum_sq / count)), in parentheses "
            "relative to the data's RMS amplitude (`seisocc info --json` stats.rms). "
            f"\"default level\" is seisocc's default zstd level, {default_level} (from "
            "`seisocc ingest --help`). "
            f"Bricks are {BRICK}³ for both seisocc and OpenVDS; OpenVDS keeps its default "
            "LOD levels and compression (shown in notes, read back with VDSInfo).", ""]
    out += ["Commands (each output is `rm -rf`'d before and after every run):", "", "```"]
    out += list(dict.fromkeys(cmds)) + ["```", ""]
    out += [report.md_table(hdr, [row for r in results for row in table_rows(r)])]
    out += goals(results, budget_text or "?", budget)
    with open(a.out, "w") as f:
        f.write("\n".join(out))
    failed = any("error" in t for r in results for t in r["rows"].values())
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
