#!/usr/bin/env python3
"""bench section `attributes` (its coherence part): `seisocc attribute coherence|semblance`.

    coherence_bench.py --seisocc BIN --survey LAYERS.sgy --store STORE.zarr --reps N --out BLOCK.md

1. `seisocc ingest` of a `layers` survey (untimed);
2. time per voxel of C2 (semblance) and C3 (coherence) against the window's size, and
   dip-steered (25 dips), each a fresh `seisocc attribute … --overwrite` store to store, best
   of N (of 1 for runs over 20 s);
3. occlusion (`--radius 4 --boundary normalized`, so the survey's faces keep their occlusion;
   the default mapping) of the amplitude, of sweetness and of coherence
   (1,1,5), each with its spectrum (`seisocc spectrum`) and a picture (`seisocc render`, a TF
   showing the 10% lowest occlusion) under bench/work/ (not committed), summarised: the
   occlusion's spread (standard deviation, 1–99% range, the spectrum's non-empty bins) and
   how well the fault separates: d′ = |μ_fault − μ_away| / √((σ²_fault + σ²_away)/2), the AUC
   (the chance a fault voxel has lower occlusion than a voxel away) and the fault zone's share
   of the 10% lowest voxels against its share of all voxels. The fault zone is the traces
   within 2 of the synthetic's fault plane (src/synth.rs), "away" those over 10 from it, in
   both samples 16 from the top and bottom.
"""
import json
import os

import numpy as np
import zarr

from measure import measure, rm
from report import load_line, machine_lines, md_table, shell_line, store_bench_args, versions

# (window, dip-steered) per measure: C3's cost grows as J³ (and 25× with the dips), so its
# largest windows are left to C2.
RUNS = {
    "semblance": [("1,1,2", False), ("1,1,5", False), ("1,1,10", False), ("2,2,5", False),
                  ("3,3,5", False), ("1,1,5", True), ("2,2,5", True)],
    "coherence": [("1,1,2", False), ("1,1,5", False), ("1,1,10", False), ("2,2,5", False),
                  ("3,3,5", False), ("1,1,5", True)],
}


def run(cmd):
    r = measure(cmd)
    if r["rc"] != 0:
        raise SystemExit(f"{shell_line(cmd)}: {r['stderr']}")
    return r


def main():
    a = store_bench_args()
    start = os.getloadavg()
    work = os.path.dirname(os.path.abspath(a.out))
    rm(a.store)
    cmds = [[a.seisocc, "ingest", a.survey, "-o", a.store]]
    run(cmds[0])
    g = zarr.open_group(a.store, mode="r")
    shape = g["amplitude/0"].shape
    voxels = int(np.prod(shape))
    rows = []
    for measure_name, runs_of in RUNS.items():
        for window, dip in runs_of:
            cmd = [a.seisocc, "attribute", a.store, measure_name, "--window", window,
                   "--name", "timed", "--overwrite", "--json"] + (["--dip-steered"] if dip else [])
            cmds.append(cmd)
            runs = [run(cmd)]
            if runs[0]["wall_s"] < 20:
                runs += [run(cmd) for _ in range(a.reps - 1)]
            best = min(r["wall_s"] for r in runs)
            il, xl, t = map(int, window.split(","))
            traces = (2 * il + 1) * (2 * xl + 1)
            rows.append([measure_name, window, traces, 2 * t + 1, "25" if dip else "1", best,
                         f"{best / voxels * 1e9 / (25 if dip else 1):.0f}" if dip else "",
                         f"{best / voxels * 1e9:.0f}", len(runs)])
    # Occlusion of the amplitude, sweetness and coherence.
    for c in [[a.seisocc, "attribute", a.store, "coherence"], [a.seisocc, "attribute", a.store, "sweetness"]]:
        cmds.append(c)
        run(c)
    ni, nx, ns = shape
    il, xl = np.meshgrid(np.arange(ni), np.arange(nx), indexing="ij")
    d = il - 0.7 * ni + 0.25 * (xl - 0.5 * nx)      # src/synth.rs: the fault plane
    fault2d, away2d = np.abs(d) <= 2, np.abs(d) > 10
    t = slice(16, ns - 16)
    occ_rows = []
    for inp in ["amplitude", "sweetness", "coherence"]:
        name = f"occ_{inp}"
        c = [a.seisocc, "occlusion", a.store, "--input", inp, "--radius", "4", "--boundary", "normalized",
             "--name", name, "--overwrite"]
        cmds.append(c)
        r = run(c)
        png, csv = os.path.join(work, f"coherence_spectrum_{inp}.png"), os.path.join(work, f"coherence_spectrum_{inp}.csv")
        c = [a.seisocc, "spectrum", a.store, "--name", name, "-o", png, "--csv", csv, "--json"]
        cmds.append(c)
        spec = json.loads(run(c)["stdout"])
        o = np.asarray(zarr.open_group(a.store, mode="r")[f"{name}/0"][:], dtype=np.float64)
        fin = o[np.isfinite(o)]
        q10 = float(np.quantile(fin, 0.10))
        tf = os.path.join(work, f"coherence_tf_{inp}.json")
        json.dump({"polygons": [{"points": [[0, 0], [1, 0], [1, q10], [0, q10]],
                                 "color": [1.0, 0.3, 0.1], "opacity": 0.6}]}, open(tf, "w"))
        pic = os.path.join(work, f"coherence_render_{inp}.png")
        c = [a.seisocc, "render", a.store, "--occlusion", name, "--tf", tf, "--size", "512x384",
             "--device", "cpu", "-o", pic]
        cmds.append(c)
        run(c)
        f, w = o[:, :, t][fault2d].ravel(), o[:, :, t][away2d].ravel()
        dprime = abs(f.mean() - w.mean()) / np.sqrt((f.var() + w.var()) / 2)
        rng = np.random.default_rng(0)
        fs, ws = rng.choice(f, 20000), rng.choice(w, 20000)
        # Mann–Whitney: U = pairs with the fault voxel higher, from 0-based ranks.
        ranks = np.argsort(np.argsort(np.concatenate([fs, ws])))
        auc = 1 - (ranks[:len(fs)].sum() - len(fs) * (len(fs) - 1) / 2) / (len(fs) * len(ws))
        low = o[:, :, t] <= q10
        share = (low & fault2d[:, :, None]).sum() / low.sum()
        occ_rows.append([inp, r["wall_s"], f"{fin.std():.4f}",
                         f"{np.quantile(fin, 0.01):.3f}..{np.quantile(fin, 0.99):.3f}",
                         spec.get("nonzero_bins", ""), f"{f.mean():.3f} / {w.mean():.3f}",
                         f"{dprime:.2f}", f"{auc:.3f}", f"{share:.1%} (of all: {fault2d.mean():.1%})"])
    rm(a.store)
    out = ["## coherence: `seisocc attribute coherence|semblance`, and coherence as occlusion's input\n"]
    out += machine_lines() + versions(a.seisocc, ["numpy", "zarr"]) + [load_line(start), ""]
    out.append(f"Survey: {os.path.basename(a.survey)} ({ni}×{nx}×{ns}, {voxels / 1e6:.1f} M voxels), the layers "
               f"scene (its fault a plane across the survey, thrown by ns/30). Each run a fresh process, store to "
               f"store (reading the bricks with their halo, computing, writing the volume with LODs, statistics "
               f"and histogram; every core), best of N (runs over 20 s once). ns/voxel: wall time per voxel; "
               f"dip-steered rows also per voxel and dip.\n")
    out.append("Commands:\n\n```\n" + "\n".join(shell_line(c) for c in cmds) + "\n```\n")
    out.append(md_table(["measure", "window IL,XL,T", "traces J", "samples", "dips", "s",
                         "ns/voxel/dip", "ns/voxel", "runs"], rows))
    out.append("\nOcclusion (`--radius 4 --boundary normalized`) of each input; its spectrum and a picture (TF: the 10% lowest "
               "occlusion, every intensity) were written under bench/work/ (not committed). Spread: the "
               "occlusion's standard deviation, its 1–99% range and the spectrum's non-empty bins (of 256²). "
               "Fault: mean occlusion in the fault zone / away from it, d′, the AUC of 'a fault voxel is lower', "
               "and the fault zone's share of the 10% lowest-occlusion voxels.\n")
    out.append(md_table(["input", "occlusion s", "σ", "1–99%", "non-empty bins", "mean fault / away",
                         "d′", "AUC", "fault share of lowest 10%"], occ_rows))
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
