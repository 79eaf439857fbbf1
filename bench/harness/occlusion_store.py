#!/usr/bin/env python3
"""bench section `occlusion`, end to end: `seisocc occlusion` on an ingested store.

    occlusion_store.py --seisocc BIN --survey SURVEY.sgy --store STORE.zarr --reps N --out STORE.json

1. `seisocc ingest SURVEY.sgy -o STORE.zarr` (the store is deleted first and at the end);
2. N rounds, each running every variant once (so drift hits them alike), each run a fresh
   child measured by measure.py: `seisocc occlusion STORE --radius 2`, `--radius 16`, and
   `--radius 16 --level 1` and `--level 2` (box mask, linear mapping, zero boundary, the
   default range: the 0.1/99.9 percentiles; all cores);
3. the LOD error: level K of the level-0 r = 16 volume's pyramid (`occ_r16/K`, halved from the
   level-0 result) against the `--level K` result (`occ_r16_lK/K`), read with zarr-python: RMS
   and max abs over the voxels valid in both.
"""
import json
import os
import sys

import numpy as np

from measure import measure, rm
from report import shell_line, store_bench_args

VARIANTS = [  # key, radius, level
    ("occ_r2", 2, 0),
    ("occ_r16", 16, 0),
    ("occ_r16_l1", 16, 1),
    ("occ_r16_l2", 16, 2),
]


def last_json(text):
    try:
        return json.loads(text)
    except ValueError:
        lines = text.strip().splitlines()
        return json.loads(lines[-1]) if lines else None


def main():
    a = store_bench_args()
    out = {"commands": [], "variants": {}, "errors": []}

    def save():
        json.dump(out, open(a.out, "w"), indent=1)

    rm(a.store)
    ingest = [a.seisocc, "ingest", a.survey, "-o", a.store, "--json"]
    out["commands"].append(shell_line(ingest))
    m = measure(ingest)
    out["ingest"] = {"wall_s": m["wall_s"], "rc": m["rc"]}
    if m["rc"] != 0:
        out["errors"].append(f"ingest failed: {m['stderr'][-500:]}")
        save()
        sys.exit(1)
    cmds = {}
    for key, radius, level in VARIANTS:
        cmds[key] = [a.seisocc, "occlusion", a.store, "--radius", str(radius), "--level",
                     str(level), "--name", key, "--overwrite", "--json"]
        out["commands"].append(shell_line(cmds[key]))
        out["variants"][key] = {"radius": radius, "level": level, "walls": [], "seconds": []}
    failed = False
    for rep in range(a.reps):
        for key, _, _ in VARIANTS:
            v = out["variants"][key]
            if "error" in v:
                continue
            m = measure(cmds[key])
            if m["rc"] != 0:
                v["error"] = m["stderr"].strip().splitlines()[-1:] or ["rc %d" % m["rc"]]
                failed = True
                continue
            s = last_json(m["stdout"])
            v["walls"].append(m["wall_s"])
            v["seconds"].append(s["seconds"])
            v["max_rss_mb"] = max(v.get("max_rss_mb", 0), m["max_rss_mb"])
            v["summary"] = s
            print(f"occlusion store: {key} round {rep + 1}: {m['wall_s']:.3f} s wall",
                  file=sys.stderr, flush=True)
    for v in out["variants"].values():
        if v["walls"]:
            v["best_wall"] = min(v["walls"])
            v["best_seconds"] = min(v["seconds"])

    # LOD error: level K of the level-0 result's pyramid vs the level-K result.
    try:
        import zarr
        out["zarr"] = zarr.__version__
        group = zarr.open_group(a.store, mode="r")
        for key, _, level in VARIANTS:
            v = out["variants"][key]
            if level == 0 or "error" in v or "error" in out["variants"]["occ_r16"]:
                continue
            ref = np.asarray(group[f"occ_r16/{level}"][...], dtype=np.float64)
            got = np.asarray(group[f"{key}/{level}"][...], dtype=np.float64)
            both = np.isfinite(ref) & np.isfinite(got)
            d = np.abs(ref[both] - got[both])
            v["lod_error"] = {
                "shape": list(got.shape), "compared": int(both.sum()),
                "only_one_valid": int((np.isfinite(ref) ^ np.isfinite(got)).sum()),
                "rms": float(np.sqrt(np.mean(d * d))) if d.size else None,
                "max_abs": float(d.max()) if d.size else None,
                "ref_rms": float(np.sqrt(np.mean(ref[both] ** 2))) if d.size else None,
                "ref_std": float(np.std(ref[both])) if d.size else None,
            }
    except Exception as e:  # report, never lose the timings over the comparison
        out["errors"].append(f"LOD comparison failed: {type(e).__name__}: {e}")
        failed = True
    out["store_bytes"] = int(sum(os.path.getsize(os.path.join(d, f))
                                 for d, _, fs in os.walk(a.store) for f in fs))
    rm(a.store)
    save()
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
