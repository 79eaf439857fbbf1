#!/usr/bin/env python3
"""bench section `occlusion`: the Markdown block for RESULTS.md from the three measurements.

    occlusion_report.py --kernels KERNELS.json --peers PEERS.json --store STORE.json \
        --seisocc BIN --load-start "L1 L5 L15" --commands CMDS.txt --out BLOCK.md

KERNELS.json: `cargo bench --bench occlusion` (bench/occlusion.rs, parts a-e); PEERS.json:
occlusion_peers.py (scipy); STORE.json: occlusion_store.py (the CLI on a store, LOD levels).
Any of them may be missing or partial (a failed step): its tables then say so. Goals are
computed from the numbers here; nothing is asserted anywhere.
"""
import argparse
import json
import math
import os

import report
from report import md_table, rel

# The thesis's CPU timings (seconds) and texture sample counts, constant cubes, box mask.
# Source: the thesis text in ../shared/reference/000_8a9d69c8bcfc29f1.txt, §8.2: sizes 50 and 250
# from Table 8.1 and Table 8.2 (CPU / BF, CPU / Cached), sizes 100, 150, 200 from Figure 8.11's
# rows (its OCR garbles some radii, e.g. "60"/"00" for 8 and "9" for 6, and 50³ r=6 "2606060'0"
# = Table 8.1's 0,0909095; the row order fixes them). Sample counts are Figure 8.11's, which
# gives them in thousands (its 250³ r=10 row is illegible: Table 8.2's counts are used there);
# Table 8.1's sample columns disagree with Figure 8.11 (its "BF" column holds Figure 8.11's
# cached counts) and are not used. GPU / Cached 250³ r=10 = 7.59041 s (Table 8.4).
# (size, r): (CPU/BF s, CPU/Cached s, samples BF, samples cached)
THESIS = {
    (50, 2): (0.0250886, 0.0476705, 7530e3, 3726e3),
    (50, 4): (0.0848835, 0.0617294, 56623e3, 13713e3),
    (50, 6): (0.233118, 0.0909095, 179406e3, 28311e3),
    (50, 8): (0.478245, 0.123935, 398688e3, 46044e3),
    (50, 10): (0.832277, 0.174792, 729000e3, 65610e3),
    (100, 2): (0.199187, 0.367112, 62099e3, 30893e3),
    (100, 4): (0.686308, 0.495801, 481890e3, 118629e3),
    (100, 6): (2.04926, 0.704318, 1577099e3, 256075e3),
    (100, 8): (4.4538, 0.984265, 3623879e3, 436470e3),
    (100, 10): (7.86165, 1.44896, 6859000e3, 653410e3),
    (150, 2): (0.706857, 1.22167, 211709e3, 105499e3),
    (150, 4): (2.35204, 1.64474, 1659798e3, 410744e3),
    (150, 6): (6.95896, 2.39727, 5489032e3, 899280e3),
    (150, 8): (14.9997, 3.41311, 12747309e3, 1555215e3),
    (150, 10): (27.9165, 4.99203, 24389000e3, 2363210e3),
    (200, 2): (1.7201, 2.84292, 504358e3, 251546e3),
    (200, 4): (5.74894, 3.94194, 3974345e3, 986059e3),
    (200, 6): (16.6867, 5.71333, 13211205e3, 2173925e3),
    (200, 8): (35.8814, 8.08007, 30840979e3, 3786281e3),
    (200, 10): (67.7516, 12.0236, 59319000e3, 5795010e3),
    (250, 2): (3.22055, 5.59155, 988047936, 493031952),
    (250, 4): (11.6239, 7.80657, 7809531904, 1940574208),
    (250, 6): (32.2356, 10.9487, 26039617344, 4296009744),
    (250, 8): (71.4034, 15.8192, 60976889856, 7513666560),
    (250, 10): (135.211, 23.5962, 1.17649e11, 11548810000),
}
THESIS_GPU_CACHED_250_R10 = 7.59041

DASH = "—"


def load(path):
    if path and os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    return None


def sci(x):
    """A count as 1.23e9 (or — when absent)."""
    return DASH if x is None else f"{x:.3g}" if x < 1e4 else f"{x:.2e}".replace("e+0", "e").replace("e+", "e")


def sec(t):
    """A best-of time as a cell: 4 significant digits, runs in the notes."""
    if t is None:
        return DASH
    b = t["best"] if isinstance(t, dict) else t
    return f"{b:.4f}" if b < 1 else f"{b:.3f}" if b < 10 else f"{b:.1f}"


def ratio(x, digits=2):
    return DASH if x is None or not math.isfinite(x) else f"{x:.{digits}f}×"


def pretty(tiling):
    """'128x128x256' as 128×128×256, '64^3' as 64³."""
    return tiling.replace("^3", "³").replace("x", "×")


def met(ok):
    return "**met**" if ok else "**NOT met**"


def err(e):
    return DASH if e is None else "0" if e == 0 else f"{e:.2e}"


def runs_note(ks):
    """How many runs the best-of times took (the bench shortens long measurements)."""
    return (f"Times are the best of {ks.get('reps', '?')} wall-clock runs, except that a "
            "measurement whose first run took over 1 s ran twice and one over 5 s once "
            "(all runs are in bench/work/occlusion.kernels.json).")


# ---- a ------------------------------------------------------------------------------------

def section_a(ks, goals):
    out = ["### a. The thesis grid (Tables 8.1–8.4, Figure 8.11): constant cubes, box mask, "
           "zero boundary\n"]
    a = ks.get("a") if ks else None
    if not a:
        return out + ["(not measured: the kernels bench failed before part a finished)\n"], None
    out.append(
        "Brute force (f64) and the cached sweep (Accumulator::Integer) on **one thread**, as the "
        "thesis's CPU versions were sequential; fast = `Algorithm::Auto` (for a box: the exact "
        f"running-sum kernel, `{a['rows'][0].get('fast_algorithm')}`) on 1 and 2 threads. "
        "Samples: TileReport.samples (in-volume samples taken). The thesis's "
        "columns are its own figures (2012 CPU; see the notes). Brute force runs only where it "
        f"takes at most {a['brute_max_samples']:.0e} samples; "
        f"{DASH} = skipped as too slow (the count shown in parentheses is the number it would "
        "take, from the clipped box). speed-up = thesis CPU/Cached ÷ ours.\n")
    rows = []
    goal = None
    for r in a["rows"]:
        th = THESIS.get((r["n"], r["r"]))
        b = r.get("brute")
        fast2 = r["fast2"]["best"]
        rows.append([
            f"{r['n']}³", r["r"],
            sec(th[0]) if th else DASH, sec(th[1]) if th else DASH,
            sci(th[2]) if th else DASH, sci(th[3]) if th else DASH,
            sec(b["time"]) if b else DASH,
            sci(b["samples"]) if b else f"({sci(r['brute_samples_formula'])})",
            sec(r["cached"]["time"]), sci(r["cached"]["samples"]),
            sec(r["fast1"]), sec(r["fast2"]),
            ratio(th[1] / r["cached"]["time"]["best"], 1) if th else DASH,
            ratio(th[1] / fast2, 0) if th else DASH,
            f"{err(r['fast_vs_reference']['max_abs'])} / {err(r['cached_vs_reference']['max_abs'])}"
            f" ({r['reference']})",
        ])
        if r["n"] == 250 and r["r"] == 10:
            goal = r
    out.append(md_table(
        ["size", "r", "thesis CPU/BF s", "thesis CPU/Cached s", "thesis samples BF",
         "thesis samples cached", "brute s (1 thr)", "brute samples", "cached s (1 thr)",
         "cached samples", "fast s (1 thr)", "fast s (2 thr)", "cached speed-up vs thesis",
         "fast (2 thr) speed-up vs thesis cached", "max abs diff fast / cached vs reference"],
        rows))
    if goal:
        f2, f1 = goal["fast2"]["best"], goal["fast1"]["best"]
        goals.append(
            f"a. 250³ r = 10, fast path under 0.1 s (the thesis's cached GPU: "
            f"{THESIS_GPU_CACHED_250_R10} s): {f2:.4f} s on 2 threads ({f1:.4f} s on 1), "
            f"{THESIS_GPU_CACHED_250_R10 / f2:.0f}× the thesis's GPU → {met(f2 < 0.1)}")
    return out, goal


# ---- b ------------------------------------------------------------------------------------

def section_b(ks, peers, goals):
    out = ["### b. Scaling: seeded uniform random volumes, box mask, fast path vs "
           "scipy.ndimage.uniform_filter\n"]
    b = ks.get("b") if ks else None
    if not b:
        return out + ["(not measured: the kernels bench failed before part b finished)\n"]
    psizes = {s["n"]: s for s in (peers or {}).get("sizes", [])}
    out.append(
        "Ours: `occlusion_of` with `Algorithm::Auto` (linear mapping of 0..1, zero boundary; "
        "all it does is timed: the mapping, the exact fixed-point running sums, the division, "
        "the f32 output) on 1 and 2 threads. scipy: `uniform_filter(S, size=2r+1, mode='constant')` on the mapped float32 "
        "volume S (the same bytes; mapping not timed), one thread. Plain copy: `copy_from_slice` of "
        "the volume's f32 bytes into memory already touched (1 thread; 2 threads in halves), the "
        "memory-bandwidth ceiling; \"× of 3 copies\" = our time ÷ 3 plain copies at the same "
        "thread count (a separable filter reads and writes the volume at least 3 times). "
        "Mvox/s = output voxels per second. ratio = scipy time ÷ our time.\n")
    rows = []
    ratios = []
    for size in b["sizes"]:
        n = size["n"]
        vox = size["voxels"]
        c1, c2 = size["copy1"]["best"], size["copy2"]["best"]
        prow = {r["r"]: r for r in psizes.get(n, {}).get("rows", [])}
        for r in size["rows"]:
            t1, t2 = r["fast1"]["best"], r["fast2"]["best"]
            sp = prow.get(r["r"], {}).get("scipy")
            s = sp["best"] if sp else None
            if s:
                ratios.append((n, r["r"], s / t2))
            rows.append([
                f"{n}³", r["r"], sec(t1), sec(t2), f"{vox / t2 / 1e6:.0f}",
                sec(s), f"{vox / s / 1e6:.0f}" if s else DASH,
                ratio(s / t1, 1) if s else DASH, ratio(s / t2, 1) if s else DASH,
                ratio(t1 / (3 * c1), 1), ratio(t2 / (3 * c2), 1), ratio(t1 / t2),
            ])
    out.append(md_table(
        ["size", "r", "ours s (1 thr)", "ours s (2 thr)", "ours Mvox/s (2 thr)", "scipy s",
         "scipy Mvox/s", "ratio (1 thr)", "ratio (2 thr)", "× of 3 copies (1 thr)",
         "× of 3 copies (2 thr)", "2 thr speed-up"], rows))
    lines = []
    for size in b["sizes"]:
        n = size["n"]
        r2 = next(r for r in size["rows"] if r["r"] == 2)
        r32 = next(r for r in size["rows"] if r["r"] == 32)
        gb = size["bytes_f32"] / 1e9
        lines.append(
            f"- {n}³: plain copy of {size['bytes_f32'] / 1e6:.0f} MB: {sec(size['copy1'])} s "
            f"(1 thr, {2 * gb / size['copy1']['best']:.1f} GB/s read+write), "
            f"{sec(size['copy2'])} s (2 thr, {2 * gb / size['copy2']['best']:.1f} GB/s); "
            f"time r=32 / r=2: {r32['fast1']['best'] / r2['fast1']['best']:.2f} (1 thr), "
            f"{r32['fast2']['best'] / r2['fast2']['best']:.2f} (2 thr)")
        ck = psizes.get(n, {}).get("check")
        if ck and ck.get("max_abs") is not None:
            lines.append(f"- {n}³ r = {ck['r']}: ours vs scipy, max abs difference "
                         f"{ck['max_abs']:.2e} over {ck['compared']} voxels (scipy output "
                         f"{ck['dtype']}; both give O ∈ [0, 1])")
    out.append("\n".join(lines) + "\n")
    if ratios:
        ok = [x for x in ratios if x[2] >= 8]
        worst = min(ratios, key=lambda x: x[2])
        best = max(ratios, key=lambda x: x[2])
        goals.append(
            f"b. fast path ≥ 8× scipy uniform_filter at 2 threads: {len(ok)} of {len(ratios)} "
            f"(size, r) rows; lowest {worst[2]:.1f}× ({worst[0]}³ r={worst[1]}), highest "
            f"{best[2]:.1f}× ({best[0]}³ r={best[1]}) → {met(len(ok) == len(ratios))}")
    else:
        goals.append("b. fast path ≥ 8× scipy: no scipy timings (occlusion_peers.py failed) → "
                     "**NOT met**")
    return out


# ---- c ------------------------------------------------------------------------------------

def section_c(ks, st, goals):
    out = ["### c. Halo overhead of bricking\n"]
    c = ks.get("c") if ks else None
    if c:
        out.append(
            f"The {c['n']}³ random volume of part b, box mask, fast path, {c['threads']} threads: "
            "whole (`occlusion_of`) vs cut into tiles, tiles in parallel (as the store driver runs "
            "them). *tiles*: each tile a view of the volume with the part of its halo inside the "
            "volume (outside it the kernel sees a virtual invalid halo), computed by "
            "`occlusion_into` straight into its part of the output — what the store driver does "
            "with each window it assembles. *copied*: each tile first copied out with a NaN halo "
            "and computed by `occlusion_tile`, its interior copied back (the driver before "
            "`occlusion_into`). read/output = input voxels read ÷ output voxels. identical = "
            "both bit-identical to the whole volume.\n")
        rows = []
        per = {}
        for r in c["rows"]:
            cells = [r["r"], sec(r["whole"])]
            for t in r["tiled"]:
                q = t["time"]["best"] / r["whole"]["best"]
                per.setdefault(pretty(t["tiling"]), []).append((r["r"], q))
                qc = t["copied"]["best"] / r["whole"]["best"] if t.get("copied") else None
                cells += [sec(t["time"]), ratio(q), ratio(qc) if qc else DASH,
                          f"{t['read_per_output']:.2f}", "yes" if t["identical"] else "**NO**"]
            rows.append(cells)
        heads = ["r", "whole s"]
        for t in c["rows"][0]["tiled"]:
            heads += [f"{pretty(t['tiling'])} tiles s", "tiles / whole", "copied / whole",
                      "read / output", "identical"]
        out.append(md_table(heads, rows))
        for tiling, qs in per.items():
            small = [q for q in qs if q[0] <= 16]
            worst = max(small, key=lambda x: x[1])
            if tiling == pretty("64^3"):
                goals.append(
                    f"(for reference, not a goal: compute tiles of one 64³ storage brick, worst "
                    f"{worst[1]:.2f} at r ≤ 16 (r = {worst[0]}); the driver's tiles are larger, "
                    f"as the issue suggests)")
                continue
            goals.append(
                f"c. bricked / whole ≤ 1.5 at r ≤ 16, {tiling} tiles: worst {worst[1]:.2f} "
                f"(r = {worst[0]}; r = 32: {qs[-1][1]:.2f}) → {met(worst[1] <= 1.5)}")
    else:
        out.append("(not measured: the kernels bench failed before part c finished)\n")
    out.append("\nEnd to end: `seisocc occlusion` (release binary, all cores) on the ingested "
               "store (see the commands).\n")
    if not st or not st.get("variants"):
        return out + ["(not measured: occlusion_store.py failed)\n"]
    vs = st["variants"]
    rows = []
    for key in ("occ_r2", "occ_r16"):
        v = vs.get(key, {})
        if "error" in v or not v.get("walls"):
            rows.append([v.get("radius", "?"), f"error: {v.get('error')}"] + [DASH] * 7)
            continue
        s = v["summary"]
        rows.append([v["radius"], sec(v["best_wall"]), sec(v["best_seconds"]),
                     ", ".join(f"{x:.2f}" for x in v["walls"]),
                     f"{s['voxels'] / v['best_seconds'] / 1e6:.0f}",
                     f"{s['read_per_output']:.3f}",
                     f"{s['tile_columns']}×{s['tile_columns']} columns × {s['slab_samples']} samples",
                     s["bricks_decoded"], f"{v.get('max_rss_mb', 0):.0f}"])
    out.append(md_table(["r", "wall s (best)", "compute s (summary, best)", "walls (s)",
                         "Mvox/s (compute)", "read_per_output", "tile", "bricks decoded",
                         "peak RSS MB"], rows))
    a, b = vs.get("occ_r2", {}), vs.get("occ_r16", {})
    if a.get("walls") and b.get("walls"):
        qw = b["best_wall"] / a["best_wall"]
        qs = b["best_seconds"] / a["best_seconds"]
        goals.append(f"c. end to end, r = 16 / r = 2 ≤ 1.3: {qw:.2f} on the wall time (compute "
                     f"time in the summary: {qs:.2f}); read_per_output {a['summary']['read_per_output']:.2f}"
                     f" at r = 2, {b['summary']['read_per_output']:.2f} at r = 16 → {met(qw <= 1.3)}")
    return out


# ---- d ------------------------------------------------------------------------------------

def section_d(ks):
    out = ["### d. The sphere: speed against error\n"]
    d = ks.get("d") if ks else None
    if not d:
        return out + ["(not measured: the kernels bench failed before part d finished)\n"]
    out.append(
        f"{d['n']}³ volumes (seeded uniform random, range 0..1; synthetic folded layers + noise, "
        f"range −1.5..1.5), linear mapping, zero boundary, {d['threads']} threads. The reference "
        "is the exact sphere (ellipsoid with equal radii, `Algorithm::Columns`, exact fixed-point "
        "sums); errors are over all voxels, against it. Box of the same volume: radius "
        "round(r·(π/6)^(1/3)).\n")
    rows = []
    for r in d["rows"]:
        ref = r["variants"][0]["time"]["best"]
        for v in r["variants"]:
            e = v["error"]
            rows.append([r["volume"], r["r"], v["label"], v["algorithm"], v["mask_voxels"],
                         sec(v["time"]), ratio(v["time"]["best"] / ref),
                         err(e["rms"]), err(e["max_abs"])])
    out.append(md_table(["volume", "r", "mask", "kernel", "mask voxels", "time s",
                         "time ÷ exact sphere", "RMS error", "max abs error"], rows))
    return out


# ---- e ------------------------------------------------------------------------------------

def section_e(ks):
    out = ["### e. Accumulators on hard cases\n"]
    e = ks.get("e") if ks else None
    if not e:
        return out + ["(not measured: the kernels bench failed before part e finished)\n"]
    out.append(
        f"Box mask, linear mapping of the range given, zero boundary, {e['threads']} threads; "
        "error = max abs difference of O (∈ [0, 1], stored as f32) from the f64 brute force, "
        "over voxels valid in both (NaN positions matched in every row unless noted). The "
        "integer and fast kernels sum round(M·2^k) exactly, so they differ from the unquantised "
        "brute force by at most 2^-(k+1) per value and one f32 rounding of the output.\n")
    rows = []
    for c in e["rows"]:
        shape = "×".join(map(str, c["shape"]))
        radii = c["r"] if len(set(c["r"])) > 1 else c["r"][0]
        for k in c["kernels"]:
            er = k["error"]
            rows.append([c["case"], shape, radii, k["kernel"], sec(k["time"]),
                         err(er["max_abs"]) + (f" ({er['nan_mismatch']} NaN mismatches)"
                                               if er["nan_mismatch"] else "")])
    out.append(md_table(["case", "shape", "r", "kernel", "time s", "max abs error vs brute"],
                        rows))
    return out


# ---- f ------------------------------------------------------------------------------------

def section_f(st):
    out = ["### f. `--level K`: a preview on a coarser LOD level\n"]
    if not st or not st.get("variants"):
        return out + ["(not measured: occlusion_store.py failed)\n"]
    vs = st["variants"]
    out.append(
        "`seisocc occlusion STORE --radius 16 --level K` (the radius scaled to 16 / 2^K on level "
        "K). Error: the level-0 result's own pyramid at level K (`occ_r16/K`, halved from the "
        "level-0 volume) against the level-K result (`occ_r16_lK/K`), over voxels valid in both, "
        "read back with zarr-python; the level-0 r = 16 run is the one of part c.\n")
    rows = []
    base = vs.get("occ_r16", {})
    for key in ("occ_r16", "occ_r16_l1", "occ_r16_l2"):
        v = vs.get(key, {})
        if "error" in v or not v.get("walls"):
            rows.append([v.get("level", "?"), f"error: {v.get('error')}"] + [DASH] * 6)
            continue
        s = v["summary"]
        le = v.get("lod_error")
        rows.append([
            v["level"], s["radii"][0], "×".join(map(str, s["shape"])), sec(v["best_wall"]),
            sec(v["best_seconds"]),
            ratio(base["best_seconds"] / v["best_seconds"], 1) if base.get("walls") else DASH,
            err(le["rms"]) if le else ("0 (the reference)" if v["level"] == 0 else DASH),
            err(le["max_abs"]) if le else ("0" if v["level"] == 0 else DASH),
            f"{le['ref_std']:.3f}" if le else DASH,
        ])
    out.append(md_table(["K", "radius at K", "shape at K", "wall s (best)", "compute s (best)",
                         "compute speed-up vs K=0", "RMS error vs level-0 pyramid",
                         "max abs error", "std of O at K (for scale)"], rows))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kernels")
    ap.add_argument("--peers")
    ap.add_argument("--store")
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--load-start", default="")
    ap.add_argument("--commands", help="file with the commands bench/run ran, one a line")
    ap.add_argument("--survey-cmd", help="the .cmd file of the synthetic survey")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    ks, peers, st = load(a.kernels), load(a.peers), load(a.store)
    try:
        start = tuple(float(x) for x in a.load_start.split()[:3])
    except ValueError:
        start = os.getloadavg()
    if len(start) != 3:
        start = os.getloadavg()
    goals = []
    out = ["## occlusion: the occlusion kernels, thesis grid, scaling vs scipy, bricking, "
           "sphere, accumulators, LOD\n"]
    out += report.machine_lines()
    out.append(report.load_line(start))
    out += report.versions(a.seisocc, ["numpy", "scipy", "zarr"])
    secs = []
    if ks:
        secs.append(f"kernels bench {ks.get('seconds', 0):.0f} s")
    out.append("- run: " + (", ".join(secs) or "kernels bench missing")
               + "; in-memory parts via `cargo bench --bench occlusion` (bench profile = release),"
               " thread counts set with rayon ThreadPoolBuilder")
    out.append("")
    out.append("The machine is shared with other work (builds, tests): compare numbers within "
               "this block, and see the load average above. " + (runs_note(ks) if ks else ""))
    out.append("")
    cmds = []
    if a.survey_cmd and os.path.exists(a.survey_cmd):
        cmds.append(open(a.survey_cmd).read().strip())
    if a.commands and os.path.exists(a.commands):
        cmds += [l.rstrip() for l in open(a.commands) if l.strip()]
    if st:
        cmds += st.get("commands", [])
    if cmds:
        out.append("Commands:\n\n```\n" + "\n".join(cmds) + "\n```\n")
    sa, _ = section_a(ks, goals)
    out += sa
    out += section_b(ks, peers, goals)
    out += section_c(ks, st, goals)
    out += section_d(ks)
    out += section_e(ks)
    out += section_f(st)
    errors = (st or {}).get("errors", [])
    overall = all("**met**" in g for g in goals if not g.startswith("(for reference")) and goals
    out.append(f"### Goals, computed from the tables above. Overall: {met(overall)}\n")
    out += [f"- {g}" for g in goals]
    if errors:
        out.append("- **errors**: " + "; ".join(errors))
    out.append("")
    out.append("### Notes\n")
    out += notes(ks, peers, st)
    with open(a.out, "w") as f:
        f.write("\n".join(out).rstrip() + "\n")


def notes(ks, peers, st):
    """Short notes; the numbers in them come from this run."""
    out = [
        "- The thesis's timing tables say seconds (DESIGN.md §4 reads them so); its text says "
        "milliseconds for the same numbers (\"135 ms\" for 250³ r = 10 brute force). 1.2·10¹¹ "
        "samples in 135 ms is not possible on a 2012 CPU, so seconds it is. Its sample counts "
        "are not ours: its brute-force counts are below the clipped-box count (50³ r = 10: "
        "7.29·10⁸ vs 8.31·10⁸ in-volume samples), so its loops sampled a slightly different "
        "region; compare the times, and the counts only for their growth (cubic vs quadratic "
        "in r).",
    ]
    a = (ks or {}).get("a")
    if a:
        bf = [(r["brute"]["time"]["best"], r["brute"]["samples"], r) for r in a["rows"]
              if r.get("brute")]
        ca = [(r["cached"]["time"]["best"], r["cached"]["samples"]) for r in a["rows"]]
        skipped = sum(1 for r in a["rows"] if not r.get("brute"))
        if bf:
            ns = sorted(1e9 * t / s for t, s, _ in bf)
            slow = [r for t, s, r in bf if (r["n"], r["r"]) in THESIS
                    and t > THESIS[(r["n"], r["r"])][0]]
            out.append(
                f"- Brute force ran on {len(bf)} of {len(a['rows'])} grid points and was skipped on "
                f"{skipped} (over {a['brute_max_samples']:.0e} samples; 250³ r = 10 would take "
                "1.36·10¹¹). Its cost here is "
                f"{ns[0]:.1f}–{ns[-1]:.1f} ns per sample on one thread; it is slower than the "
                f"thesis's 2012 CPU brute force on {len(slow)} of the {len(bf)} points it ran. "
                "`brute.rs` clips each mask row to the volume and sums it along the samples into "
                "four f64 accumulators chosen by the offset (so tiles and the whole volume give "
                "the same bits); the sum order is fixed, so it does not vectorise. It is the "
                "reference, not a fast path.")
        cns = sorted(1e9 * t / s for t, s in ca if s)
        if cns:
            out.append(
                f"- The cached sweep (Integer) runs at {cns[0]:.1f}–{cns[-1]:.1f} ns per sample on "
                "one thread: its border sums are a dependent f64 add chain per voxel (fixed order, "
                "so no vectorisation). It is single-threaded here to compare with the thesis's "
                "sequential CPU version; with more threads its border sums run one rayon task per "
                "row.")
    b = (ks or {}).get("b")
    if b:
        sp = [r["fast1"]["best"] / r["fast2"]["best"] for s in b["sizes"] for r in s["rows"]]
        c = [s["copy1"]["best"] / s["copy2"]["best"] for s in b["sizes"]]
        out.append(
            f"- Two threads gave {min(sp):.2f}–{max(sp):.2f}× the one-thread speed of the fast "
            f"path (and {min(c):.2f}–{max(c):.2f}× for the plain copy): on this shared 2-core "
            "machine other work can slow either run (see the load average; above 2× means the "
            "one-thread run was slowed), so single ratios are noisy. Part b's ratio compares "
            "our whole `occlusion_of` (mapping, exact fixed-point sums, the division, the f32 "
            "output) with uniform_filter alone on a float32 volume already mapped.")
    c = (ks or {}).get("c")
    if c:
        out.append(
            "- Part c: a tile costs about its input size, the part of its haloed box inside the "
            "volume (the box kernel maps and sums every input voxel along the samples and every "
            "input plane along the crosslines; only the last running sum is per output voxel). "
            "The halo outside the volume costs nothing to store: the kernel reads rows in place "
            "from any view whose samples are contiguous and treats what lies outside as a virtual "
            "invalid halo, so tiles that span whole axes pay only their inner halos. Copying each "
            "tile out with a NaN halo (the *copied* column) cost up to twice the whole volume's "
            "time in page faults and copies alone. The store driver's tiles are 4×4 columns of "
            "64² bricks × slabs of whole bricks here, the 256×256×128 row.")
    e = (ks or {}).get("e")
    if e:
        f32 = [k["error"]["max_abs"] for row in e["rows"] for k in row["kernels"]
               if k["kernel"].startswith("cached, F32")]
        if f32:
            out.append(
                f"- The thesis's f32 running average (Cached F32) stays within {max(f32):.1e} of "
                "the brute force on these cases, including the 6000-step sweep: its increments "
                "(add − subt)/N are small next to O ≤ 1. The exact kernels (Integer, fast) match "
                "the brute force to one f32 rounding of the output.")
    vs = (st or {}).get("variants", {})
    lod = [(v["level"], v["lod_error"]) for v in vs.values() if v.get("lod_error")]
    if lod:
        out.append("- --level K: " + "; ".join(
            f"K = {k}: RMS error {e['rms']:.1e} = {e['rms'] / e['ref_std']:.0%} of the spread "
            f"(std) of O at that level" for k, e in sorted(lod))
            + ". The level-K result uses the radius rounded to 16 / 2^K on the halved amplitudes, "
            "so it is a preview, not the halved level-0 volume.")
    return out


if __name__ == "__main__":
    main()
