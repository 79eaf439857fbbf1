"""Section viewer: the editor loop of `seisocc serve` on the 1 GB synthetic survey.

    viewer_bench.py --seisocc BIN --store STORE.zarr --out BLOCK.md

Measures, against a real server process on loopback:
- "Compute" to the updated spectrum: an occlusion job posted as the page posts it (radius 4,
  box, the painted-style `points:` mapping), followed by its server-sent events to the end,
  then the spectrum of the new volume fetched: at the page's preview level and at level 0;
- the server-side `/api/…/render` time of the page's 3D view (420×320 when still, 210×160 at
  quality 4 while moving), for the default 1D TF and for a polygon TF over the occlusion;
- the page in headless Chromium (SwiftShader, a CPU: there is no GPU here) orbiting by mouse
  with each 3D renderer: with the server's, pictures per second, bytes over the wire per
  picture, the longest page frame; with the page's own WebGL2 raycaster over its brick pool,
  the time to the first complete picture (bricks streamed cold) beside `/api/…/render` of the
  same view, frames per second while orbiting, bricks and bytes fetched per frame, and the
  longest page frame while bricks stream.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
import urllib.parse
import urllib.request

sys.path.insert(0, os.path.dirname(__file__))
import report  # noqa: E402

POLYGON_TF = {"colormap": "seismic", "polygons": [
    {"points": [[0.6, 0.0], [1.0, 0.0], [1.0, 0.5], [0.6, 0.5]], "color": [1.0, 0.5, 0.0], "opacity": 0.5}]}


def post(url, body):
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return json.load(r)


def job_to_spectrum(base, sid, level, name):
    """Seconds from the POST to the new volume's spectrum in hand, and the job's own seconds."""
    t0 = time.perf_counter()
    r = post(f"{base}/api/stores/{sid}/occlusion", {
        "radius": 4, "level": level, "name": name, "overwrite": True,
        "mapping": "points:0,0;0.3,1;0.7,1;1,0"})
    end = None
    with urllib.request.urlopen(f"{base}{r['events']}") as events:
        for line in events:
            line = line.decode().strip()
            if line.startswith("data: "):
                end = json.loads(line[6:])
    assert end and end["state"] == "complete", end
    with urllib.request.urlopen(f"{base}/api/stores/{sid}/spectrum?bins=128&name={name}") as s:
        s.read()
    return time.perf_counter() - t0, end["seconds"], end["total"]


def render_ms(base, sid, query, reps=3):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        with urllib.request.urlopen(f"{base}/api/stores/{sid}/render?{query}") as r:
            body = r.read()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times[1:]), times[0], len(body)


def drag(page, steps, dx, wait_ms):
    """Orbits the 3D view by mouse; the seconds it took and the page's frame gaps meanwhile."""
    page.evaluate("""() => { window.gaps = []; let last = performance.now(); window.orbiting = true;
        const tick = (t) => { window.gaps.push(t - last); last = t; if (window.orbiting) requestAnimationFrame(tick); };
        requestAnimationFrame(tick); }""")
    box = page.locator("#v3-stage").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    t0 = time.perf_counter()
    for i in range(1, steps + 1):
        page.mouse.move(x + dx * i, y + (i % 10))
        page.wait_for_timeout(wait_ms)
    page.mouse.up()
    seconds = time.perf_counter() - t0
    page.evaluate("window.orbiting = false")
    return seconds, page.evaluate("window.gaps")


def orbit(url):
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                    args=["--no-sandbox", "--disable-gpu", "--no-first-run"])
        page = browser.new_page(viewport={"width": 1500, "height": 1300})
        page.goto(url)
        page.wait_for_function("window.seisocc && window.seisocc.ready && seisocc.view3d.frames > 0", timeout=120000)
        page.evaluate("performance.clearResourceTimings()")
        f0 = page.evaluate("seisocc.view3d.frames")
        seconds, gaps = drag(page, 60, 3, 50)
        frames = page.evaluate("seisocc.view3d.frames") - f0
        sizes = page.evaluate("performance.getEntriesByType('resource').filter(e => e.name.includes('/render?'))"
                              ".map(e => e.encodedBodySize)")
        browser.close()
    return frames / seconds, statistics.mean(sizes) if sizes else 0, max(gaps[1:])


def client_orbit(url, base, sid, size):
    """The page's raycaster: the first complete picture, cold, then an orbit by mouse."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                    args=["--no-sandbox", "--enable-unsafe-swiftshader", "--no-first-run"])
        page = browser.new_page(viewport={"width": 1500, "height": 1300})
        t0 = time.perf_counter()
        page.goto(f"{url}#renderer=client&size3d={size[0]}x{size[1]}")
        page.wait_for_function("window.seisocc && seisocc.ready && seisocc.view3d.complete", timeout=900000)
        first = time.perf_counter() - t0
        stats = page.evaluate("seisocc.view3d.stats")
        query = page.evaluate("seisocc.view3d.query(seisocc.view3d.view(false), false).toString()")
        counts = "({f: seisocc.view3d.frames, b: seisocc.view3d.renderer3d.stream.fetched, w: seisocc.view3d.renderer3d.stream.wire})"
        s0 = page.evaluate(counts)
        seconds, gaps = drag(page, 60, 3, 100)
        s1 = page.evaluate(counts)
        browser.close()
    server_ms, _, _ = render_ms(base, sid, query + "&frame=0", reps=3)
    frames = max(1, s1["f"] - s0["f"])
    return {"first_s": first, "stats": stats, "server_ms": server_ms, "fps": (s1["f"] - s0["f"]) / seconds,
            "bricks_per_frame": (s1["b"] - s0["b"]) / frames, "bytes_per_frame": (s1["w"] - s0["w"]) / frames,
            "longest": max(gaps[1:]) if len(gaps) > 1 else 0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seisocc", required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    load0 = os.getloadavg()
    server = subprocess.Popen([a.seisocc, "serve", a.store, "--port", "0", "--memory", "2GiB"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        base = server.stdout.readline().strip().rstrip("/")
        sid = json.load(urllib.request.urlopen(f"{base}/api/stores"))["stores"][0]["id"]
        info = json.load(urllib.request.urlopen(f"{base}/api/stores/{sid}"))
        levels = next(v for v in info["volumes"] if v["name"] == "amplitude")["levels"]
        preview = 0
        while preview + 1 < len(levels) and math.prod(levels[preview]["shape"]) > 2 ** 22:
            preview += 1
        jobs = []
        for level, name in [(preview, "viewer_preview"), (0, "viewer_occlusion")]:
            total, job_s, voxels = job_to_spectrum(base, sid, level, name)
            jobs.append([f"level {level} ({'×'.join(map(str, levels[level]['shape']))})", f"{voxels / 1e6:.1f}",
                         f"{job_s:.2f}", f"{total:.2f}", f"{voxels / 1e6 / job_s:.0f}"])
        renders = []
        for what, tf, extra in [("default 1D TF", None, ""), ("polygon TF over occlusion", POLYGON_TF,
                                                              "&occlusion=viewer_occlusion")]:
            q = "device=auto" + extra + (f"&tf={urllib.parse.quote(json.dumps(tf))}" if tf else "")
            still, cold, size = render_ms(base, sid, f"size=420x320&{q}")
            moving, _, msize = render_ms(base, sid, f"size=210x160&quality=4&{q}")
            renders.append([what, f"{cold:.0f}", f"{still:.0f}", f"{size / 1024:.0f}", f"{moving:.0f}", f"{msize / 1024:.0f}"])
        fps, per_frame, longest = orbit(f"{base}/#renderer=server")
        client = client_orbit(f"{base}/", base, sid, (210, 160))
    finally:
        server.kill()
    lines = ["## viewer: the editor loop on the 1 GB survey", ""]
    lines += report.machine_lines()
    lines.append(report.load_line(load0))
    lines += report.versions(a.seisocc, ["playwright"])
    lines += ["", f"Store `{report.rel(a.store)}`. Jobs posted as the page posts them (radius 4, box, a `points:` "
              "mapping), followed by their events; the spectrum of the new volume fetched after the end.", ""]
    lines.append(report.md_table(["Compute at", "Mvoxels", "job s", "compute → spectrum s", "Mvoxel/s"], jobs))
    lines += ["The 3D view drawn by the server (`/api/…/render`, device auto: the CPU here); median of 2 after a cold "
              "first request.", ""]
    lines.append(report.md_table(["TF", "still 420×320 cold ms", "still ms", "KiB", "moving 210×160 q4 ms", "KiB"], renders))
    lines.append(report.md_table(["the page orbiting by mouse (headless Chromium, 3 s)", "value"], [
        ["3D pictures drawn per second", f"{fps:.1f}"],
        ["bytes over the wire per picture (PNG)", f"{per_frame / 1024:.0f} KiB"],
        ["longest page frame while pictures stream", f"{longest:.0f} ms"],
    ]))
    st = client["stats"]
    lines += ["The page's own WebGL2 raycaster (`#renderer=client`, 210×160, pool 512 MiB) in the same browser: "
              "SwiftShader draws WebGL on the CPU here, so its times are a CPU's, not a GPU's.", ""]
    lines.append(report.md_table(["the page's raycaster", "value"], [
        ["first complete picture, bricks streamed cold (page load to done)", f"{client['first_s']:.1f} s"],
        ["its passes, bricks fetched, KiB over the wire", f"{st['passes']}, {st['fetched']}, {st['wire'] / 1024:.0f}"],
        ["`/api/…/render` of the same view on the server (CPU), median", f"{client['server_ms']:.0f} ms"],
        ["pictures per second while orbiting (interim frames from what is resident)", f"{client['fps']:.2f}"],
        ["bricks fetched per frame while orbiting", f"{client['bricks_per_frame']:.1f}"],
        ["bytes over the wire per frame while orbiting", f"{client['bytes_per_frame'] / 1024:.0f} KiB"],
        ["longest page frame while bricks stream", f"{client['longest']:.0f} ms"],
    ]))
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
