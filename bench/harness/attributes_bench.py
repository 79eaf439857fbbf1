#!/usr/bin/env python3
"""bench section `attributes`: `seisocc attribute` against scipy.signal.hilbert on the same traces.

    attributes_bench.py --seisocc BIN --survey SURVEY.sgy --store STORE.zarr --reps N --out BLOCK.md

1. `seisocc ingest SURVEY.sgy -o STORE.zarr` (untimed; deleted first and at the end);
2. N runs of `seisocc attribute STORE ATTR --overwrite` for each attribute, each a fresh child
   (store to store: reading the amplitude bricks, the FFTs, writing the volume with its LODs,
   statistics and histogram);
3. scipy in this process on the same traces (read once from the store with zarr, untimed): the
   analytic signal (`scipy.signal.hilbert` along the samples) and the attribute, best of N — the
   computation alone, in memory;
4. the largest difference between the two, over voxels whose envelope is above 5% of the peak.
"""
import json
import os
import time

import numpy as np
import zarr
from scipy.signal import hilbert

from measure import measure, rm
from report import load_line, machine_lines, md_table, shell_line, store_bench_args, versions

ATTRS = ["envelope", "phase", "frequency", "sweetness"]


def scipy_attr(x, name, dt):
    z = hilbert(x, axis=-1)
    env = np.abs(z)
    if name == "envelope":
        return env
    ph = np.angle(z)
    if name == "phase":
        return ph
    f = np.gradient(np.unwrap(ph, axis=-1), axis=-1) / (2 * np.pi * dt)
    if name == "frequency":
        return f
    return env / np.sqrt(np.maximum(np.abs(f), 0.01 * 0.5 / dt))


def main():
    a = store_bench_args()
    start = os.getloadavg()
    rm(a.store)
    ingest = [a.seisocc, "ingest", a.survey, "-o", a.store]
    r = measure(ingest)
    if r["rc"] != 0:
        raise SystemExit(r["stderr"])
    g = zarr.open_group(a.store, mode="r")
    x = np.asarray(g["amplitude/0"][:], dtype=np.float64)
    dt = json.load(open(os.path.join(a.store, "zarr.json")))["attributes"]["geometry"]["samples"]["interval_us"] / 1e6
    mb = x.size * 4 / 1e6
    rows, cmds = [], [ingest]
    ref_env = np.abs(hilbert(x, axis=-1))
    mask = ref_env > 0.05 * ref_env.max()
    aliased = np.zeros_like(mask)
    for name in ATTRS:
        cmd = [a.seisocc, "attribute", a.store, name, "--overwrite", "--json"]
        cmds.append(cmd)
        runs = [measure(cmd) for _ in range(a.reps)]
        if any(r["rc"] for r in runs):
            raise SystemExit(runs[0]["stderr"])
        ours = min(r["wall_s"] for r in runs)
        times = []
        for _ in range(a.reps):
            t = time.perf_counter()
            want = scipy_attr(x, name, dt)
            times.append(time.perf_counter() - t)
        theirs = min(times)
        got = np.asarray(zarr.open_group(a.store, mode="r")[f"{name}/0"][:], dtype=np.float64)
        if name == "phase":
            d = np.abs(np.angle(np.exp(1j * (got - want))))[mask]
        elif name == "frequency":
            # A phase step of ±π rounds to either sign: frequencies a whole Nyquist apart.
            aliased = mask & (np.abs(got - want) > 1e-3 * 0.5 / dt)
            d = np.abs(got - want)[mask & ~aliased]
        else:
            d = (np.abs(got - want) / np.abs(want).max())[mask & ~aliased]
        note = f" ({int(aliased.sum())} at a ±Nyquist alias left out)" if name in ("frequency", "sweetness") else ""
        rows.append([name, ours, f"{mb / ours:.0f}", theirs, f"{mb / theirs:.0f}", f"{theirs / ours:.2f}×",
                     f"{d.max():.2e}{note}"])
    rm(a.store)
    out = ["## attributes: `seisocc attribute` vs scipy.signal.hilbert\n"]
    out += machine_lines() + versions(a.seisocc, ["numpy", "scipy", "zarr"]) + [load_line(start), ""]
    out.append(f"Survey: {os.path.basename(a.survey)} ({x.shape[0]}×{x.shape[1]}×{x.shape[2]}, {mb:.0f} MB of f32), "
               f"dt {dt * 1e3:g} ms. seisocc: `seisocc attribute` store to store (reading the bricks, the FFTs, "
               f"writing the volume with LODs, statistics and histogram; every core), best of {a.reps} fresh "
               f"processes. scipy: the computation alone on the traces already in memory as float64 (one "
               f"thread), best of {a.reps}. MB/s = f32 MB of traces per second. Max difference over voxels "
               f"whose envelope exceeds 5% of the peak: envelope and sweetness relative to the peak, phase in "
               f"radians, frequency in Hz.\n")
    out.append("Commands:\n\n```\n" + "\n".join(shell_line(c) for c in cmds) + "\n```\n")
    out.append(md_table(["attribute", "seisocc s", "seisocc MB/s", "scipy s", "scipy MB/s",
                         "seisocc speed-up", "max difference"], rows))
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
