#!/usr/bin/env python3
"""bench section `render`: the CPU raycaster, and the GPU one with its brick pool, on a ≥1 GB
synthetic survey.

    render_bench.py --seisocc BIN --survey SPHERES.sgy --store STORE.zarr --reps N --out BLOCK.md

1. `seisocc ingest` the survey (two cubes in noise, thesis Fig. 1.2) and `seisocc occlusion
   --radius 4` (linear mapping; both untimed here, deleted first and at the end);
2. frames at full resolution (`--level 0`) with skipping and `--no-skip`, for a sparse 2D TF
   (the high cube: high intensity and high occlusion) and the dense default 1D TF: best wall
   time of N runs, samples taken and skipped, bricks visible and loaded, whether the two PNGs
   are the same bytes; and the bricks holding a voxel the sparse TF selects (`--count-selected`,
   one untimed run), the floor that bricks loaded are measured against;
3. speed against error across `--quality` 1, 2, 4, 8 (automatic level of detail) against the
   `--level 0` frame: PSNR of the RGB pixels;
4. the sparse frame under `--memory` of 1/8 of the survey's f32 bytes: completes, bricks
   loaded, peak RSS;
5. the sparse frame on the GPU (`--device gpu`: here lavapipe, whose times are a software
   renderer's; a real GPU's come from bench/gpu_device) under `--vram` budgets of 1 GiB, 1/8 of
   the survey and 1/25 of it (fewer slots than the bricks the picture needs): passes, bricks
   loaded and uploaded, the pool's slots, the image against the CPU's (mean, max /255) and
   against the largest budget's (the same bytes expected).
Every run is a fresh child measured by measure.py.
"""
import json
import os
import subprocess
import zlib

import numpy as np

from measure import measure, rm
from report import load_line, machine_lines, md_table, shell_line, store_bench_args, versions

SIZE = "480x360"
CAMERA = "35,30,2.2"
SPARSE_TF = {
    "colormap": "seismic",
    "polygons": [{"points": [[0.7, 0.6], [1.0, 0.6], [1.0, 1.0], [0.7, 1.0]],
                  "color": [1.0, 0.5, 0.1], "opacity": 0.3}],
}


def png_rgb(path):
    """The RGB pixels of an 8-bit RGB PNG (all five filter types)."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    i, idat, w, h = 8, b"", 0, 0
    while i < len(data):
        n = int.from_bytes(data[i:i + 4], "big")
        kind, body = data[i + 4:i + 8], data[i + 8:i + 8 + n]
        if kind == b"IHDR":
            w, h = int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big")
            assert body[8] == 8 and body[9] == 2, "8-bit RGB expected"
        elif kind == b"IDAT":
            idat += body
        i += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 3 * w + 1)
    out = np.zeros((h, 3 * w), dtype=np.int32)
    for y in range(h):
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        prev = out[y - 1] if y else np.zeros(3 * w, dtype=np.int32)
        if f == 0:
            out[y] = line
        elif f == 2:
            out[y] = (line + prev) & 255
        else:  # 1 (sub), 3 (average), 4 (Paeth): sequential along the row
            row = np.zeros(3 * w, dtype=np.int32)
            for x in range(3 * w):
                a = row[x - 3] if x >= 3 else 0
                b = prev[x]
                c = prev[x - 3] if x >= 3 else 0
                if f == 1:
                    pred = a
                elif f == 3:
                    pred = (a + b) // 2
                else:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                row[x] = (line[x] + pred) & 255
            out[y] = row
    return out.reshape(h, w, 3)


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def run(cmd):
    r = measure(cmd)
    if r["rc"] != 0:
        raise SystemExit(f"{shell_line(cmd)} failed: {r['stderr'][-500:]}")
    return r


def main():
    a = store_bench_args(reps=2)
    start = os.getloadavg()
    work = os.path.dirname(os.path.abspath(a.store))
    tf = os.path.join(work, "render_sparse_tf.json")
    json.dump(SPARSE_TF, open(tf, "w"))
    rm(a.store)
    commands = [[a.seisocc, "ingest", a.survey, "-o", a.store],
                [a.seisocc, "occlusion", a.store, "--radius", "4"]]
    for c in commands:
        run(c)
    voxels = 400 * 400 * 1500

    def frame(name, extra, reps=None):
        png = os.path.join(work, f"render_{name}.png")
        stats = os.path.join(work, f"render_{name}.json")
        cmd = [a.seisocc, "render", a.store, "-o", png, "--size", SIZE, "--camera", CAMERA,
               "--stats", stats] + (extra if "--device" in extra else extra + ["--device", "cpu"])
        runs = [run(cmd) for _ in range(max(1, reps or a.reps))]
        best = min(r["wall_s"] for r in runs)
        s = json.load(open(stats))
        return {"cmd": cmd, "png": png, "best_s": best, "stats": s,
                "rss_mb": max(r["max_rss_mb"] for r in runs)}

    rows, pairs = [], {}
    for tf_name, tf_args in [("sparse 2D TF (the high cube)", ["--tf", tf]),
                             ("dense 1D TF (default)", [])]:
        on = frame(f"{len(pairs)}_skip", tf_args + ["--level", "0"])
        off = frame(f"{len(pairs)}_noskip", tf_args + ["--level", "0", "--no-skip"])
        same = open(on["png"], "rb").read() == open(off["png"], "rb").read()
        pairs[tf_name] = (on, off, same)
        for label, r in [("skipping", on), ("--no-skip", off)]:
            s = r["stats"]
            rows.append([tf_name, label, r["best_s"], s["seconds"],
                         f"{s['samples_taken'] / s['seconds'] / 1e6:.1f}",
                         f"{s['samples_taken']:.3g}", f"{s['samples_skipped']:.3g}",
                         f"{s['bricks_visible']} / {s['bricks_total']}",
                         f"{s['bricks_loaded']} ({100 * s['bricks_loaded'] / s['bricks_total']:.0f}%)",
                         f"{r['rss_mb']:.0f}"])
        commands += [on["cmd"], off["cmd"]]

    # The floor for skipping: bricks holding a voxel the sparse TF selects (decodes them all).
    counted = frame("selected", ["--tf", tf, "--level", "0", "--count-selected"], reps=1)
    commands.append(counted["cmd"])
    selected = counted["stats"]["bricks_selected"]

    # Speed against error across quality levels (automatic LOD), dense TF.
    ref = pairs["dense 1D TF (default)"][0]
    ref_px = png_rgb(ref["png"])
    def cut(stats):
        return ", ".join(f"{k}: {n}" for k, n in stats["cells_per_level"].items())

    qrows = [["level 0 (reference)", cut(ref["stats"]), ref["best_s"], "∞",
              ref["stats"]["bricks_loaded"]]]
    for q in [1, 2, 4, 8]:
        r = frame(f"q{q}", ["--quality", str(q)])
        qrows.append([f"--quality {q}", cut(r["stats"]), r["best_s"],
                      f"{psnr(png_rgb(r['png']), ref_px):.1f}", r["stats"]["bricks_loaded"]])
        commands.append(r["cmd"])

    # A memory budget of 1/8 of the survey's f32 bytes.
    budget = voxels * 4 // 8
    small = frame("budget", ["--tf", tf, "--level", "0", "--memory", str(budget)])
    commands.append(small["cmd"])
    sparse_on, sparse_off, sparse_same = pairs["sparse 2D TF (the high cube)"]
    same_budget = open(small["png"], "rb").read() == open(sparse_on["png"], "rb").read()

    # The GPU brick pool under --vram budgets.
    cpu_px = png_rgb(sparse_on["png"])
    grows, gpu = [], []
    for label, vram in [("1 GiB", 1 << 30), ("1/8 of the survey", voxels * 4 // 8),
                        ("1/25 of the survey", voxels * 4 // 25)]:
        r = frame(f"gpu_{len(gpu)}", ["--tf", tf, "--level", "0", "--device", "gpu",
                                      "--vram", str(vram)])
        commands.append(r["cmd"])
        s = r["stats"]
        d = np.abs(png_rgb(r["png"]) - cpu_px)
        same = not gpu or open(r["png"], "rb").read() == open(gpu[0]["png"], "rb").read()
        gpu.append(r)
        grows.append([f"{label} ({vram >> 20} MiB)", s.get("pool_slots"), r["best_s"], s["frames"],
                      s["bricks_loaded"], s["bricks_uploaded"], f"{d.mean():.4f}", int(d.max()),
                      "—" if len(gpu) == 1 else ("yes" if same else "**NO**")])
    gpu_device = gpu[0]["stats"]["device"]
    gpu_ok = all(int(g[7]) <= 8 and float(g[6]) <= 1 for g in grows) and all(g[8] != "**NO**" for g in grows)
    gpu_loaded = gpu[1]["stats"]["bricks_loaded"] <= sparse_on["stats"]["bricks_loaded"] * 1.02
    rm(a.store)

    out = ["## render: the CPU and GPU raycasters on a 1 GB survey\n"]
    out += machine_lines() + versions(a.seisocc, ["numpy"]) + [load_line(start), ""]
    out.append(f"Survey: `seisocc synth spheres --dims 400,400,1500` (1 GB IEEE; two cubes in noise, "
               f"thesis Fig. 1.2), ingested (64³ bricks), occlusion box r = 4, linear mapping. "
               f"Frames {SIZE}, camera {CAMERA}, CPU renderer on every core; best wall time of "
               f"{a.reps} fresh processes (opening the store and reading brick statistics included); "
               f"frame s = the renderer's own time. Sparse TF: {json.dumps(SPARSE_TF)}.\n")
    out.append("Commands:\n\n```\n" + "\n".join(shell_line(c) for c in commands) + "\n```\n")
    out.append(md_table(["TF", "skipping", "wall s (best)", "frame s (last run)", "M samples/s", "samples taken",
                         "samples skipped", "bricks visible", "bricks loaded", "peak RSS MB"], rows))
    out.append("")
    for name, (on, off, same) in pairs.items():
        out.append(f"- {name}: skipping {off['stats']['seconds'] / on['stats']['seconds']:.1f}× faster "
                   f"(frame time), images {'the same bytes' if same else '**DIFFERENT**'}")
    out.append("\nSpeed against error: automatic level of detail (`--quality Q`: per brick, voxels up to Q pixels "
               "wide at its nearest point), dense TF, PSNR of the RGB pixels against the `--level 0` frame.\n")
    out.append(md_table(["frame", "bricks drawn per level", "wall s", "PSNR dB", "bricks loaded"], qrows))
    out.append(f"\nMemory budget: the sparse frame with `--memory {budget}` (1/8 of the survey's f32 "
               f"bytes): {small['best_s']:.2f} s, {small['stats']['bricks_loaded']} bricks loaded, peak RSS "
               f"{small['rss_mb']:.0f} MB, image {'the same bytes as without the budget' if same_budget else '**DIFFERENT**'}.\n")
    out.append(f"GPU brick pool: the sparse frame on `--device gpu` ({gpu_device}), best of {a.reps}. "
               "Passes: dispatches until no ray waited for a brick. Against the CPU: abs(GPU − CPU) per "
               "channel in 1/255 (bound: mean ≤ 1, max ≤ 8). Same bytes: against the 1 GiB frame.\n")
    out.append(md_table(["--vram", "pool slots (64³)", "wall s", "passes", "bricks loaded", "bricks uploaded",
                         "mean abs(GPU − CPU)", "max abs(GPU − CPU)", "same bytes"], grows))
    if "llvmpipe" in gpu_device or "lavapipe" in gpu_device:
        out.append("\nlavapipe is Mesa's software Vulkan on these CPUs: its times are no GPU's. "
                   "`bench/gpu_device` times the GPU renderer on a real card.\n")
    speedup = sparse_off["stats"]["seconds"] / sparse_on["stats"]["seconds"]
    loaded = sparse_on["stats"]["bricks_loaded"] / sparse_on["stats"]["bricks_total"]
    ok1 = speedup >= 3 and sparse_same
    ok2 = same_budget and loaded <= 0.2 and gpu_ok and gpu_loaded
    # Both volumes' bricks are loaded (amplitude and occlusion): against twice the selected.
    floor = sparse_on["stats"]["bricks_loaded"] / (2 * selected) if selected else float("inf")
    gpu_floor = gpu[0]["stats"]["bricks_loaded"] / (2 * selected) if selected else float("inf")
    ok3 = floor <= 1.5 and gpu_floor <= 1.5
    out.append("Goals:\n")
    out.append(f"- skipping ≥ 3× faster on a sparse TF at identical images: {speedup:.1f}×, "
               f"{'identical' if sparse_same else 'different'} → {'**met**' if ok1 else '**NOT met**'}")
    out.append(f"- with a budget of 1/8 of the survey the picture completes, loading only the bricks it needs "
               f"({100 * loaded:.0f}% of them on the CPU under `--memory`; on the GPU under `--vram` "
               f"{gpu[1]['stats']['bricks_loaded']} bricks loaded, CPU {sparse_on['stats']['bricks_loaded']}; "
               f"every budget within the CPU bound, the same bytes: {'yes' if gpu_ok else 'no'}) → "
               f"{'**met**' if ok2 else '**NOT met**'}")
    out.append(f"- bricks loaded ≤ 1.5× those holding a voxel the sparse TF selects ({selected} per volume, "
               f"counted by `--count-selected` from the stored voxels; both volumes' bricks are loaded): "
               f"CPU {sparse_on['stats']['bricks_loaded']} loaded ({floor:.2f}×, "
               f"{sparse_on['stats'].get('faces_loaded', 0)} bricks' faces read for their aprons), "
               f"GPU {gpu[0]['stats']['bricks_loaded']} ({gpu_floor:.2f}×) → "
               f"{'**met**' if ok3 else '**NOT met**'}")
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0 if ok1 and ok2 and ok3 else 1


if __name__ == "__main__":
    raise SystemExit(main())
