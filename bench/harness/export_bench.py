#!/usr/bin/env python3
"""bench section `export`: `seisocc export` on the ≥1 GB synthetic store, and OpenVDB reading it.

    export_bench.py --seisocc BIN --survey SURVEY.sgy --store STORE.zarr --reps N --out BLOCK.md

1. `seisocc ingest SURVEY.sgy -o STORE.zarr` (deleted first and at the end);
2. N rounds of every export (VDB none, zlib, blosc, half; SEG-Y IEEE; SEG-Y IBM; RAW), each a fresh
   child measured by measure.py, the median wall time giving MB/s of f32 voxels exported;
3. pyopenvdb (Debian's, under /usr/bin/python3) reading our zlib and blosc files, against reading a file
   OpenVDB itself wrote from the same array (`copyFromArray` of the RAW export, then
   `pyopenvdb.write`), each read timed N times in a fresh process.
"""
import json
import os
import subprocess
import sys
import time

from measure import measure, rm, summarize
from report import load_line, machine_lines, md_table, shell_line, store_bench_args, versions

VARIANTS = [  # key, file, extra args
    ("vdb none", "amp-none.vdb", ["--format", "vdb", "--compression", "none"]),
    ("vdb zlib", "amp-zlib.vdb", ["--format", "vdb", "--compression", "zlib"]),
    ("vdb zlib --half", "amp-half.vdb", ["--format", "vdb", "--compression", "zlib", "--half"]),
    ("vdb blosc", "amp-blosc.vdb", ["--format", "vdb", "--compression", "blosc"]),
    ("vdb blosc --half", "amp-blosc-half.vdb", ["--format", "vdb", "--compression", "blosc", "--half"]),
    ("segy (IEEE)", "amp.sgy", ["--format", "segy"]),
    ("segy --ibm", "amp-ibm.sgy", ["--format", "segy", "--ibm"]),
    ("raw", "amp.raw", ["--format", "raw"]),
]

# evalMinMax visits every leaf's values, so delayed loading cannot skip reading them.
READ = """
import sys, time, pyopenvdb as vdb
t = time.perf_counter()
g = vdb.read(sys.argv[1], sys.argv[2])
lo, hi = g.evalMinMax()
print(time.perf_counter() - t, g.activeVoxelCount(), g.metadata.get("file_compression", "?"))
"""

WRITE = """
import json, sys, time, numpy as np, pyopenvdb as vdb
side = json.load(open(sys.argv[1] + ".json"))
a = np.fromfile(sys.argv[1], dtype="<f4").reshape(side["dims"])
g = vdb.FloatGrid()
g.name = "amplitude"
t = time.perf_counter()
g.copyFromArray(a)
vdb.write(sys.argv[2], grids=[g])
print(time.perf_counter() - t)
"""


def main():
    a = store_bench_args()
    start = os.getloadavg()
    work = os.path.dirname(os.path.abspath(a.store))
    errors, commands = [], []
    rm(a.store)
    ingest = [a.seisocc, "ingest", a.survey, "-o", a.store]
    commands.append(shell_line(ingest))
    m = measure(ingest)
    if m["rc"] != 0:
        errors.append(f"ingest failed: {m['stderr'][-300:]}")
    voxel_bytes = None
    runs = {k: [] for k, _, _ in VARIANTS}
    for _ in range(max(a.reps, 1)):
        for key, name, extra in VARIANTS:
            out = os.path.join(work, name)
            cmd = [a.seisocc, "export", a.store, "-o", out, "--overwrite", "--json"] + extra
            if len(runs[key]) == 0 and _ == 0:
                commands.append(shell_line(cmd))
            r = measure(cmd)
            runs[key].append(r)
            if r["rc"] == 0 and voxel_bytes is None:
                s = json.loads(r["stdout"])
                n = 1
                for lo, hi in zip(s["region"]["lo"], s["region"]["hi"]):
                    n *= hi - lo
                voxel_bytes = 4 * n
    rows = []
    for key, name, _ in VARIANTS:
        t = summarize(runs[key])
        if "error" in t:
            rows.append([key, t["error"], "", "", "", "", ""])
            continue
        size = os.path.getsize(os.path.join(work, name))
        s = json.loads(t["last"]["stdout"])
        half = ""
        if s.get("grids") and s["grids"][0].get("half_max_rel_error") is not None:
            g = s["grids"][0]
            half = f"max abs {g['half_max_abs_error']:.3g}, max rel {g['half_max_rel_error']:.2e} (normal range)"
        rows.append([key, voxel_bytes / 1e6 / t["median"], t["median"], size / 1e6, size / voxel_bytes,
                     t["rss"], half])

    # pyopenvdb: our zlib file against one OpenVDB writes from the same array.
    py = "/usr/bin/python3"
    ours = os.path.join(work, "amp-zlib.vdb")
    theirs = os.path.join(work, "amp-openvdb.vdb")
    raw = os.path.join(work, "amp.raw")
    read_rows = []
    w = subprocess.run([py, "-c", WRITE, raw, theirs], capture_output=True, text=True)
    if w.returncode != 0:
        errors.append(f"pyopenvdb write failed: {w.stderr[-300:]}")
    else:
        commands.append(f"/usr/bin/python3 -c <copyFromArray of bench/work/amp.raw; pyopenvdb.write> ({float(w.stdout):.1f} s)")
        ours_blosc = os.path.join(work, "amp-blosc.vdb")
        for label, path in [("seisocc export (zlib)", ours), ("seisocc export (blosc)", ours_blosc),
                            ("pyopenvdb.write (OpenVDB's default)", theirs)]:
            times, compression = [], "?"
            for _ in range(max(a.reps, 1)):
                r = subprocess.run([py, "-c", READ, path, "amplitude"], capture_output=True, text=True)
                if r.returncode != 0:
                    errors.append(f"pyopenvdb read of {path} failed: {r.stderr[-300:]}")
                    break
                f = r.stdout.split(maxsplit=2)
                times.append(float(f[0]))
                compression = f[2].strip() if len(f) > 2 else "?"
            if times:
                times.sort()
                read_rows.append([label, compression, times[len(times) // 2], os.path.getsize(path) / 1e6])
        if len(read_rows) == 3:
            for n in (0, 1):
                read_rows.append([f"{read_rows[n][0]} / OpenVDB's", "", read_rows[n][2] / read_rows[2][2],
                                  read_rows[n][3] / read_rows[2][3]])

    lines = ["## export: `seisocc export` on the 1 GB synthetic store, and OpenVDB reading it", ""]
    lines += machine_lines() + versions(a.seisocc, ["numpy"]) + [load_line(start), ""]
    lines += [f"Store: `{shell_line([a.store])}`, ingested from `{shell_line([a.survey])}` "
              f"({voxel_bytes / 1e6 if voxel_bytes else 0:.0f} MB of f32 voxels); median of {a.reps} runs, each a fresh process, all cores.", ""]
    lines.append(md_table(["export", "MB/s (f32 voxels)", "wall s", "file MB", "file / f32", "peak RSS MB",
                           "half-float error"], rows))
    lines += ["", "pyopenvdb (the real OpenVDB library) reading the amplitude grid and visiting every value "
              "(`read` + `evalMinMax`), median of the runs; `file_compression` as OpenVDB reports it:", ""]
    lines.append(md_table(["file", "file_compression", "read s", "file MB"], read_rows))
    speed = {r[0]: r[1] for r in rows if isinstance(r[1], float)}
    size = {r[0]: r[3] for r in rows if isinstance(r[1], float)}
    ratios = []
    if "vdb blosc" in speed and "vdb zlib" in speed:
        ratios.append(f"- blosc writes {speed['vdb blosc'] / speed['vdb zlib']:.2f}× as fast as zlib, for a file "
                      f"{size['vdb blosc'] / size['vdb zlib']:.3f}× the size (zlib is OpenVDB's ZIP at zlib's default level).")
    if "vdb none" in speed and "raw" in speed:
        ratios.append(f"- VDB (none) runs at {speed['vdb none'] / speed['raw']:.2f}× the RAW export's speed: it reads the "
                      "store twice (the tree's plan, then the leaves' values).")
    if len(read_rows) == 5:
        ratios.append(f"- OpenVDB reads our blosc file in {read_rows[4][2]:.2f}× the time of its own, which is "
                      f"{1 / read_rows[4][3]:.3f}× ours in size (c-blosc splits each block into byte streams; we write one).")
    if ratios:
        lines += ["", "Ratios:", ""] + ratios
    lines += ["", "Commands:", ""] + [f"- `{c}`" for c in commands]
    if errors:
        lines += ["", "**Errors:**", ""] + [f"- {e}" for e in errors]
    lines += [""]
    open(a.out, "w").write("\n".join(lines))
    for _, name, _ in VARIANTS:
        rm(os.path.join(work, name))
    rm(raw + ".json")
    rm(theirs)
    rm(a.store)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
