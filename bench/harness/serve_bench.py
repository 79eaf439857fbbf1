"""Section serve: `seisocc serve` on the 1 GB synthetic survey.

    serve_bench.py --seisocc BIN --store STORE.zarr --out BLOCK.md [--seconds 15]

Measures, against a real server process on loopback:
- tile latency per level, cold (the first request of each tile: bricks decoded) and warm (the
  same tiles again: from the shared brick cache), p50 and p95, u16 tiles of 256²;
- the page in headless Chromium (Debian's, through Playwright): time from navigation to the
  first complete slice view and to all three views and the panels ready, and the bytes of tiles
  it fetched per displayed slice;
- bytes over the wire for one displayed slice: our page's time view at 1 screen pixel per voxel
  (its tiles as sent, stand-in levels included) against neuroglancer (its PyPI client, reading
  `/zarr/`) showing the same voxels of the same slice in a panel of the same size, both in the
  same browser and run;
- 8 clients panning concurrently: requests per second and p95.
Goals (the issue's): warm p95 ≤ 20 ms, cold p95 ≤ 100 ms, first slice ≤ 500 ms, bytes per
displayed slice ≤ 1/8 of neuroglancer's, 8 clients at p95 ≤ 100 ms.
"""

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import threading
import time
import urllib.request

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "oracles"))
import report  # noqa: E402


def get(url):
    t = time.perf_counter()
    with urllib.request.urlopen(url) as r:
        body = r.read()
        assert r.status == 200, (url, r.status)
    return time.perf_counter() - t, len(body)


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * (len(xs) - 1)))] * 1e3


def tile_urls(base, info, level, n, rng):
    vol = next(v for v in info["volumes"] if v["name"] == "amplitude")
    shape = vol["levels"][level]["shape"]
    axes = info["axes"]
    out = []
    for _ in range(n):
        a = rng.randrange(3)
        c, r = [(1, 2), (0, 2), (0, 1)][a]
        i0 = rng.randrange(axes[a]["count"])
        pos = axes[a]["first"] + axes[a]["step"] * i0
        tx, ty = rng.randrange(-(-shape[c] // 256)), rng.randrange(-(-shape[r] // 256))
        axis = ["inline", "crossline", "time"][a]
        out.append(f"{base}/api/stores/{info['id']}/slice/amplitude/{axis}/{pos}/{level}/{tx}/{ty}?format=u16")
    return list(dict.fromkeys(out))


CHROMIUM = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", "--disable-quic"]


def page_timing(url, loads=5):
    """Per load of the page (each in a fresh tab; the first finds the server's caches cold):
    seconds to the first complete slice view and to everything ready, and the tile bytes."""
    from playwright.sync_api import sync_playwright
    runs = []
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM)
        for _ in range(loads):
            page = b.new_page(viewport={"width": 1400, "height": 900})
            t0 = time.perf_counter()
            page.goto(url)
            page.wait_for_function("window.seisocc && Object.values(seisocc.views).some(v => v.complete)",
                                   polling=5)
            first = time.perf_counter() - t0
            page.wait_for_function("window.seisocc && seisocc.ready", polling=5)
            runs.append((first, time.perf_counter() - t0, page.evaluate("seisocc.bytes")))
            page.close()
        b.close()
    return runs


def slice_bytes(binary, store, info):
    """Bytes over the wire for the same time slice in our page and in neuroglancer."""
    import serve_neuroglancer as ng
    from playwright.sync_api import sync_playwright
    viewer, origin = ng.start_viewer()
    base, proc = ng.start_seisocc(binary, [store], origin)
    axes = info["axes"]
    i0, j0, k = axes[0]["count"] // 2, axes[1]["count"] // 2, axes[2]["count"] // 3
    time_at = axes[2]["first"] + k * axes[2]["step"]
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM)
            page = b.new_page(viewport={"width": 1400, "height": 900}, device_scale_factor=1)
            ours = []
            page.on("requestfinished", lambda r: ours.append(r.sizes()["responseBodySize"])
                    if "/slice/amplitude/time/" in r.url else None)
            page.goto(f"{base}/#store={info['id']}&time={time_at}&z2=1,{i0},{j0}")
            page.wait_for_function("window.seisocc && seisocc.ready && seisocc.views.time.complete"
                                   " && seisocc.views.time.inflight.size === 0", polling=20, timeout=120000)
            w, h = page.evaluate("[seisocc.views.time.canvas.width, seisocc.views.time.canvas.height]")
            page.close()
            # Our image coordinate x spans voxel floor(x); neuroglancer's voxel i spans i ± 0.5.
            ng.show(viewer, base, info["id"], [i0 - 0.5, j0 - 0.5, k], 1.0)
            errors = []
            page, theirs = ng.open_view(b, viewer, w, h, errors)
            assert not errors, errors[:3]
            b.close()
    finally:
        proc.terminate()
        proc.wait()
    return w, h, sum(ours), len(ours), sum(theirs), len(theirs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=15)
    a = ap.parse_args()
    load0 = os.getloadavg()
    server = subprocess.Popen([a.seisocc, "serve", a.store, "--port", "0", "--memory", "1GiB"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        base = server.stdout.readline().strip().rstrip("/")
        stores = json.load(urllib.request.urlopen(f"{base}/api/stores"))["stores"]
        info = json.load(urllib.request.urlopen(f"{base}/api/stores/{stores[0]['id']}"))
        levels = len(next(v for v in info["volumes"] if v["name"] == "amplitude")["levels"])
        rng = random.Random(1)
        rows = []
        for level in range(levels):
            urls = tile_urls(base, info, level, 60, rng)
            cold = [get(u)[0] for u in urls]
            warm = [get(u)[0] for u in urls]
            rows.append([level, len(urls), f"{pct(cold, .5):.1f}", f"{pct(cold, .95):.1f}",
                         f"{pct(warm, .5):.1f}", f"{pct(warm, .95):.1f}"])
        loads = page_timing(f"{base}/")
        (first, ready, tile_bytes), again = loads[0], loads[1:]
        w, h, ours, n_ours, theirs, n_theirs = slice_bytes(a.seisocc, a.store, info)
        # 8 clients pan: runs of neighbouring tiles at random slices and levels.
        stop = time.time() + a.seconds
        lat, lock = [], threading.Lock()

        def client(seed):
            r = random.Random(seed)
            while time.time() < stop:
                for u in tile_urls(base, info, r.randrange(levels), 4, r):
                    t, _ = get(u)
                    with lock:
                        lat.append(t)

        threads = [threading.Thread(target=client, args=(s,)) for s in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        rps = len(lat) / a.seconds
    finally:
        server.kill()
    lines = ["## serve: inspection server on the 1 GB survey", ""]
    lines += report.machine_lines()
    lines.append(report.load_line(load0))
    lines += report.versions(a.seisocc, ["playwright", "neuroglancer"])
    lines += ["", f"Store `{report.rel(a.store)}`; 256² u16 tiles; cold = the first request of a tile "
              "(its bricks decoded, the files in the OS page cache), warm = the same tile again (shared brick cache).", ""]
    lines.append(report.md_table(["level", "tiles", "cold p50 ms", "cold p95 ms", "warm p50 ms", "warm p95 ms"], rows))
    lines.append(report.md_table(["page (headless Chromium) and load", "value"], [
        ["navigation → first complete slice view: first load (server caches cold)", f"{first * 1e3:.0f} ms"],
        [f"… median of {len(again)} reloads (min–max)",
         f"{statistics.median(r[0] for r in again) * 1e3:.0f} ms "
         f"({min(r[0] for r in again) * 1e3:.0f}–{max(r[0] for r in again) * 1e3:.0f})"],
        ["navigation → three views, histogram and spectrum ready: first load", f"{ready * 1e3:.0f} ms"],
        ["… median of the reloads", f"{statistics.median(r[1] for r in again) * 1e3:.0f} ms"],
        ["tile bytes fetched per displayed slice (3 views; before HTTP compression)", f"{tile_bytes / 3 / 1024:.0f} KiB"],
        [f"one time slice, {w}×{h} screen pixels at 1 per voxel: our page (u16 tiles, zstd)",
         f"{ours / 1024:.0f} KiB in {n_ours} tiles"],
        ["the same voxels in neuroglancer (whole 3D chunks from /zarr/)",
         f"{theirs / 1024:.0f} KiB in {n_theirs} requests"],
        ["ours / neuroglancer's", f"1/{theirs / max(ours, 1):.0f}"],
        [f"8 concurrent clients, {a.seconds:.0f} s", f"{rps:.0f} tiles/s, p95 {pct(lat, .95):.1f} ms, p50 {pct(lat, .5):.1f} ms"],
    ]))
    lines += ["Goals: warm p95 ≤ 20 ms, cold p95 ≤ 100 ms, first slice ≤ 500 ms, bytes per displayed slice "
              "≤ 1/8 of neuroglancer's, 8 clients at p95 ≤ 100 ms."]
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
