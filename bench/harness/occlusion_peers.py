#!/usr/bin/env python3
"""bench section `occlusion`, the peer: scipy.ndimage.uniform_filter on the same volumes.

    occlusion_peers.py --kernels KERNELS.json --reps N --out PEERS.json

KERNELS.json is what `cargo bench --bench occlusion -- --work DIR` wrote: its part `b` names the
raw little-endian f32 volumes it generated (seeded uniform [0, 1), so a linear mapping of the
range 0..1 leaves them as they are) and our 256^3 r = 2 result. For each volume and radius this
times `uniform_filter(S, size=2r+1, mode='constant')` (cval 0: outside counts as 0 and the divisor
is the full box, our `zero` boundary) on the mapped float32 volume S, best of N runs (two when
the first took over 1 s, one over 5 s, as the Rust bench does). scipy.ndimage runs on one
thread. Mapping S is not timed (ours includes it: it is part of occlusion_of).

It also compares scipy's 256^3 r = 2 result with ours (max abs difference), a check that both
compute the same thing.
"""
import argparse
import json
import sys
import time

import numpy as np
import scipy
from scipy import ndimage


def best_of(reps, f):
    runs, out = [], None
    while True:
        out = None  # drop the previous result before the next run
        t0 = time.perf_counter()
        out = f()
        runs.append(time.perf_counter() - t0)
        want = 1 if runs[0] > 5 else min(reps, 2) if runs[0] > 1 else reps
        if len(runs) >= want:
            return {"best": min(runs), "runs": runs}, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kernels", required=True)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    kernels = json.load(open(a.kernels))
    sizes = []
    for size in kernels["b"]["sizes"]:
        n = size["n"]
        path = size.get("volume_file")
        if not path:
            sys.exit("occlusion_peers: the kernels bench ran without --work: no volumes to read")
        raw = np.fromfile(path, dtype="<f4").reshape(n, n, n)
        lo, hi = 0.0, 1.0  # the range the Rust bench maps (Normalisation {lo: 0, hi: 1})
        s = np.clip((raw - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)
        del raw
        rows, check = [], None
        for row in size["rows"]:
            r = row["r"]
            t, out = best_of(a.reps, lambda: ndimage.uniform_filter(
                s, size=2 * r + 1, mode="constant", cval=0.0))
            print(f"occlusion peers: scipy uniform_filter {n}^3 r={r}: {t['best']:.3f} s",
                  file=sys.stderr, flush=True)
            if r == 2 and size.get("ours_r2_file"):
                ours = np.fromfile(size["ours_r2_file"], dtype="<f4").reshape(n, n, n)
                both = np.isfinite(ours) & np.isfinite(out)
                d = np.abs(ours[both].astype(np.float64) - out[both].astype(np.float64))
                check = {"r": r, "max_abs": float(d.max()) if d.size else None,
                         "compared": int(both.sum()), "voxels": int(ours.size),
                         "dtype": str(out.dtype)}
                del ours
            rows.append({"r": r, "scipy": t})
            del out
        sizes.append({"n": n, "rows": rows, "check": check})
        del s
    json.dump({"scipy": scipy.__version__, "numpy": np.__version__, "sizes": sizes},
              open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()
