"""neuroglancer (the client its PyPI package ships) opens stores through `seisocc serve`'s /zarr/.

    serve_neuroglancer.py SEISOCC STORE [STORE …] OUTDIR

Starts neuroglancer's own server (it serves the client and its state), then `SEISOCC serve
STORE… --port 0 --cors ORIGIN` for that origin. For each store, it shows the time slice at
sample 80 of `amplitude` in neuroglancer's xy view (inline across, crossline down, level 0,
4 screen pixels per voxel, a grey ramp over the tile's range), waits until neuroglancer says
every visible chunk is drawn, screenshots it and compares each voxel's pixel with our API's
f32 tile of the same slice. Where a voxel lies on screen comes from neuroglancer itself (the
model position under the mouse at two points). Prints the bytes neuroglancer fetched from
/zarr/ for the slice; the screenshots go to OUTDIR.
"""

import io
import json
import math
import os
import re
import struct
import subprocess
import sys
import urllib.request

import neuroglancer
from PIL import Image
from playwright.sync_api import sync_playwright

SAMPLE = 80
PX = 4  # screen pixels per voxel


def start_seisocc(binary, stores, origin):
    """`seisocc serve` on a free port; its base URL and the process."""
    proc = subprocess.Popen([binary, "serve", *stores, "--port", "0", "--cors", origin],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for _ in range(5):
        line = proc.stdout.readline()
        m = re.match(r"(http://127\.0\.0\.1:\d+)/", line.strip())
        if m:
            return m.group(1), proc
    proc.kill()
    raise SystemExit(f"seisocc serve printed no URL: {proc.stdout.read()}")


def tile(base, store, index):
    """Our API's level-0 time slice at sample `index` (one tile): (width, height, values)."""
    with urllib.request.urlopen(f"{base}/api/stores/{store}") as r:
        info = json.load(r)
    t = info["axes"][2]
    time = t["first"] + index * t["step"]
    url = f"{base}/api/stores/{store}/slice/amplitude/time/{time}/0/0/0?size=1024&format=f32"
    with urllib.request.urlopen(url) as r:
        assert r.headers["x-seisocc-index"] == str(index), dict(r.headers)
        w, h = int(r.headers["x-seisocc-width"]), int(r.headers["x-seisocc-height"])
        return w, h, struct.unpack(f"<{w * h}f", r.read())


def show(viewer, base, store, position, scale, shader=None):
    """neuroglancer's xy view (inline across, crossline down) of `amplitude` centred on the
    voxel `position`, `scale` voxels per screen pixel, its UI hidden."""
    with viewer.txn() as s:
        s.dimensions = neuroglancer.CoordinateSpace(
            names=["inline", "crossline", "sample"], units="", scales=[1, 1, 1])
        s.layers.clear()
        layer = {"source": f"zarr3://{base}/zarr/{store}/amplitude/"}
        if shader:
            layer["shader"] = shader
        s.layers["amplitude"] = neuroglancer.ImageLayer(**layer)
        s.layout = "xy"
        # neuroglancer reads OME-Zarr's transforms as voxel centres: voxel i spans i ± 0.5.
        s.position = [float(x) for x in position]
        s.cross_section_scale = scale
        s.show_axis_lines = False
        s.show_scale_bar = False
        s.show_default_annotations = False
        s.cross_section_background_color = "#ff00ff"
    with viewer.config_state.txn() as c:
        c.show_ui_controls = False
        c.show_panel_borders = False


def open_view(browser, viewer, width, height, errors):
    """A page showing the viewer, once neuroglancer says every visible chunk is drawn; the
    response bytes (over the wire) it fetched from /zarr/, as a list that the page grows."""
    page = browser.new_page(viewport={"width": width, "height": height}, device_scale_factor=1)
    fetched = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if "Error retrieving chunk" in m.text else None)
    page.on("requestfinished",
            lambda r: fetched.append(r.sizes()["responseBodySize"]) if "/zarr/" in r.url else None)
    page.goto(viewer.get_viewer_url())
    page.wait_for_function("() => window.viewer && window.viewer.layerManager.managedLayers.length === 1"
                           " && window.viewer.display.isReady()", timeout=120000)
    page.wait_for_timeout(300)
    page.wait_for_function("() => window.viewer.display.isReady()", timeout=120000)
    return page, fetched


def start_viewer():
    """neuroglancer's server on loopback: the viewer and its origin."""
    neuroglancer.set_server_bind_address("127.0.0.1", 0)
    viewer = neuroglancer.Viewer()
    return viewer, re.match(r"http://[^/]+", viewer.get_viewer_url()).group(0)


def model_at(page, x, y):
    """The model position neuroglancer reports under the mouse at screen pixel (x, y)."""
    page.mouse.move(x, y)
    page.wait_for_function(
        f"() => {{ const m = window.viewer.mouseState; m.updateUnconditionally();"
        f" return m.active && m.pageX === {x} && m.pageY === {y}; }}", timeout=10000)
    return page.evaluate("Array.from(window.viewer.mouseState.position)")


def main():
    binary, stores, out = sys.argv[1], sys.argv[2:-1], sys.argv[-1]
    os.makedirs(out, exist_ok=True)
    viewer, origin = start_viewer()
    base, proc = start_seisocc(binary, stores, origin)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                        args=["--no-sandbox", "--enable-unsafe-swiftshader"])
            for path in stores:
                store = os.path.splitext(os.path.basename(path.rstrip("/")))[0]
                check(browser, viewer, base, store, out)
            browser.close()
    finally:
        proc.terminate()
        proc.wait()
    print("neuroglancer checks passed")


def check(browser, viewer, base, store, out):
    w, h, vals = tile(base, store, SAMPLE)
    finite = [v for v in vals if math.isfinite(v)]
    lo, hi = min(finite), max(finite)
    shader = (f"void main() {{ emitGrayscale(clamp((getDataValue() - ({lo:.9g})) / ({hi - lo:.9g}),"
              " 0.0, 1.0)); }")
    show(viewer, base, store, [75, 50, SAMPLE], 1 / PX, shader)
    errors = []
    page, fetched = open_view(browser, viewer, 800, 600, errors)
    shot = Image.open(io.BytesIO(page.screenshot())).convert("RGB")
    shot.save(f"{out}/neuroglancer-{store}.png")
    assert not errors, errors[:5]

    # Screen ↔ model from neuroglancer's own mouse position at two points.
    (ax, ay), (bx, by) = (200, 150), (600, 450)
    ma, mb = model_at(page, ax, ay), model_at(page, bx, by)
    sx, sy = (mb[0] - ma[0]) / (bx - ax), (mb[1] - ma[1]) / (by - ay)
    assert abs(sx - 1 / PX) < 1e-3 and abs(sy - 1 / PX) < 1e-3, (ma, mb)
    assert round(ma[2]) == SAMPLE, ma

    def pixel_of(i, j):  # the screen pixel at voxel (i, j)'s centre
        return (math.floor(ax + (i - ma[0]) / sx), math.floor(ay + (j - ma[1]) / sy))

    bad, checked = [], 0
    for j in range(h):
        for i in range(w):
            x, y = pixel_of(i, j)
            if not (0 <= x < shot.width and 0 <= y < shot.height):
                continue
            v = vals[j * w + i]
            if not math.isfinite(v):
                continue
            want = round(255 * min(1.0, max(0.0, (v - lo) / (hi - lo))))
            got = shot.getpixel((x, y))
            if max(abs(c - want) for c in got) > 2:
                bad.append(((i, j), got, want))
            checked += 1
    assert checked >= w * h * 0.9, (checked, w, h)
    assert not bad, f"{store}: {len(bad)} of {checked} voxels differ, e.g. {bad[:5]}"
    # Outside the survey (and the coarsest level's last brick) neuroglancer draws its background.
    x, y = pixel_of(w + 8, h // 2)
    if x < shot.width:
        assert shot.getpixel((x, y)) == (255, 0, 255), shot.getpixel((x, y))
    print(f"{store}: {checked} voxels equal ours; neuroglancer fetched {sum(fetched)} bytes "
          f"in {len(fetched)} requests from /zarr/ for this slice")
    page.close()


if __name__ == "__main__":
    main()
