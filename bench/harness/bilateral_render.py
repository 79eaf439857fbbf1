#!/usr/bin/env python3
"""bench section `bilateral`, its rendered channel: how wide the channel a 2D TF picks out looks
in a picture, with box and with bilateral occlusion, against its true width.

    bilateral_render.py --seisocc BIN --work DIR --out FRAGMENT.md

1. `seisocc synth channel --dims 96,96,128` (a tube 12 crosslines wide and about 11 samples
   high, amplitude 0.25 ± 0.1 against N(0, 1) noise, meandering across the inlines), ingested;
2. per r = 4, 8, 16: `seisocc occlusion --mask box --radius r --boundary normalized`, plain and
   with `--range-sigma` 0.05 and 0.2;
3. for each volume one TF by one rule: a polygon over the channel voxels' intensities (their
   5–95th percentiles) and the occlusions of three quarters of them (past their 25th
   percentile, on the side away from the far background's mean: beyond 20 crosslines of the
   centre line), read from the volumes with zarr-python; `seisocc render --device cpu` straight down
   (elevation 90, a 6° field of view from 20 survey radii: the perspective scales the
   channel's depths by under 0.2%);
4. in the picture, per inline row, the run of lit pixels through the channel's centre line,
   in crosslines (the camera's pixels per crossline at the survey's centre depth): its median
   over the rows against the true 12, and the lit fraction of the pixels beyond 20 crosslines
   of the centre line (false positives: background the TF takes for channel).
"""
import argparse
import json
import math
import os
import subprocess

import numpy as np
import zarr

from render_bench import png_rgb

DIMS = (96, 96, 128)
SIZE = (240, 480)  # width (crosslines) × height (inlines)
CAMERA = (0.0, 90.0, 20.0, 6.0)  # azimuth, elevation, distance (radii), fov (degrees)


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {p.returncode}\n{p.stderr}")
    return p.stdout


def channel_geometry():
    """Per inline the channel's centre crossline and centre sample (the synth's formula), and
    its half width and half height."""
    ni, nx, ns = DIMS
    il = np.arange(ni)
    phase = 2 * math.pi * il / max(ni / 1.5, 1.0)
    cx = nx / 2 + nx / 5 * np.sin(phase)
    ct = ns / 2 + ns / 12 * np.sin(phase / 2)
    return cx, ct, max(nx / 16, 2.0), max(ns / 24, 2.0)


def masks():
    """The true channel voxels, and the far background (beyond 20 crosslines of the centre)."""
    _, nx, ns = DIMS
    cx, ct, hw, hh = channel_geometry()
    x = np.arange(nx)[None, :, None]
    t = np.arange(ns)[None, None, :]
    dx = (x - cx[:, None, None]) / hw
    dt = (t - ct[:, None, None]) / hh
    inside = dx * dx + dt * dt <= 1.0
    far = np.abs(x - cx[:, None, None]) > 20
    return inside, np.broadcast_to(far, inside.shape)


def spacing(store_info):
    """Inline and crossline steps in metres from the corners, and the sample interval in ms."""
    c = {(k["inline"], k["crossline"]): (k["x"], k["y"]) for k in store_info["corners"]}
    il, xl = store_info["inlines"], store_info["crosslines"]
    a, b = c[(il["first"], xl["first"])], c[(il["last"], xl["first"])]
    d = c[(il["first"], xl["last"])]
    di = math.dist(a, b) / max(il["count"] - 1, 1)
    dx = math.dist(a, d) / max(xl["count"] - 1, 1)
    return di, dx, store_info["samples"]["interval_us"] / 1000.0


def pixels_per_crossline(store_info):
    """The camera's pixels per crossline and per inline at the survey's centre depth."""
    di, dx, dt = spacing(store_info)
    extent = (DIMS[0] * di, DIMS[1] * dx, DIMS[2] * dt)
    radius = math.sqrt(sum(e * e for e in extent)) / 2
    dist = CAMERA[2] * radius
    tan = math.tan(math.radians(CAMERA[3]) / 2)
    w, h = SIZE
    per_m_x = (w / 2) / (dist * tan * (w / h))
    per_m_y = (h / 2) / (dist * tan)
    return per_m_x * dx, per_m_y * di


def measure_picture(rgb, colour, store_info):
    """Median lit run through the centre line (crosslines) and the far lit fraction."""
    w, h = SIZE
    img = rgb.reshape(h, w, 3)
    target = np.array(colour) * 255
    # Lit: nearer the polygon's colour than the background's.
    bg = np.array([0.08, 0.08, 0.1]) * 255
    lit = np.linalg.norm(img - target, axis=2) < np.linalg.norm(img - bg, axis=2)
    px, py = pixels_per_crossline(store_info)
    cx, _, _, _ = channel_geometry()
    runs, far_lit, far_all = [], 0, 0
    for il in range(DIMS[0]):
        # Image row of inline il's centre (up is +inline), column of a crossline's centre.
        row = int(round(h / 2 - (il + 0.5 - DIMS[0] / 2) * py))
        if not 0 <= row < h:
            continue
        col = lambda xl: w / 2 + (xl + 0.5 - DIMS[1] / 2) * px
        c = int(round(col(cx[il] - 0.5)))
        line = lit[row]
        if 0 <= c < w and line[c]:
            lo, hi = c, c
            while lo > 0 and line[lo - 1]:
                lo -= 1
            while hi < w - 1 and line[hi + 1]:
                hi += 1
            runs.append((hi - lo + 1) / px)
        else:
            runs.append(0.0)
        for xl in range(DIMS[1]):
            if abs(xl - cx[il]) > 20:
                k = int(round(col(xl)))
                if 0 <= k < w:
                    far_all += 1
                    far_lit += bool(line[k])
    return float(np.median(runs)), far_lit / max(far_all, 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    sgy, store = os.path.join(a.work, "channel_render.sgy"), os.path.join(a.work, "channel_render.zarr")
    run([a.seisocc, "synth", "channel", "--dims", ",".join(map(str, DIMS)), "-o", sgy])
    subprocess.run(["rm", "-rf", store], check=True)
    run([a.seisocc, "ingest", sgy, "-o", store])
    info = json.loads(run([a.seisocc, "info", store, "--json"]))
    inside, far = masks()
    g = zarr.open_group(store, mode="r")
    amp = np.asarray(g["amplitude/0"][:], dtype=np.float64)
    colour = [1.0, 0.5, 0.1]
    rows = []
    for r in (4, 8, 16):
        for kind, extra in (("box", []), ("bilateral σr 0.05", ["--range-sigma", "0.05"]),
                            ("bilateral σr 0.2", ["--range-sigma", "0.2"])):
            name = f"occ_r{r}_{len(rows)}"
            run([a.seisocc, "occlusion", store, "--mask", "box", "--radius", str(r),
                 "--boundary", "normalized", "--name", name, "--overwrite", *extra])
            g = zarr.open_group(store, mode="r")
            o = np.asarray(g[f"{name}/0"][:], dtype=np.float64)
            lo, hi = g[name].attrs["occlusion"]["range"]
            s = np.clip((amp - lo) / (hi - lo), 0, 1)
            band = np.quantile(s[inside], [0.05, 0.95])
            o_in, o_far = float(np.nanmean(o[inside])), float(np.nanmean(o[far]))
            # The occlusions of three quarters of the channel's voxels, on its side.
            if o_in > o_far:
                o0, o1 = float(np.nanquantile(o[inside], 0.25)), 1.0
            else:
                o0, o1 = 0.0, float(np.nanquantile(o[inside], 0.75))
            tf = {"polygons": [{"points": [[band[0], o0], [band[1], o0], [band[1], o1], [band[0], o1]],
                                "color": colour, "opacity": 0.8}]}
            tf_path = os.path.join(a.work, f"{name}.tf.json")
            json.dump(tf, open(tf_path, "w"))
            png = os.path.join(a.work, f"{name}.png")
            az, el, dist, fov = CAMERA
            run([a.seisocc, "render", store, "--occlusion", name, "--tf", tf_path, "--device", "cpu",
                 "--size", f"{SIZE[0]}x{SIZE[1]}", "--camera", f"{az},{el},{dist}", "--fov", str(fov),
                 "-o", png])
            width, false_lit = measure_picture(png_rgb(png), colour, info)
            rows.append((r, kind, o_in - o_far, width, false_lit))
            print(f"channel render r={r} {kind}: contrast {o_in - o_far:.3f}, width {width:.1f} "
                  f"crosslines (true 12), background lit {100 * false_lit:.1f}%", flush=True)
    out = ["**Channel, rendered** (the same survey, ingested; a 2D TF per volume by one rule: the "
           "channel voxels' 5–95% intensities × the occlusions of three quarters of them (past "
           "their 25th percentile); `seisocc render --device cpu` straight down): the median "
           "run of lit pixels through the centre line across the inlines, in crosslines, against "
           "the true 12, and the background the TF takes for channel (lit pixels beyond 20 "
           "crosslines of the centre line).", "",
           "| r | occlusion | contrast | rendered width (true 12) | background lit |",
           "|---|---|---|---|---|"]
    for r, kind, contrast, width, false_lit in rows:
        out.append(f"| {r} | {kind} | {contrast:.3f} | {width:.1f} | {100 * false_lit:.1f}% |")
    open(a.out, "w").write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
