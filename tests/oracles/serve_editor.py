"""The editor loop in a real browser (Chromium, headless, Playwright): paint a mapping, compute
occlusion from the page, draw a selection polygon on the spectrum, see it in the 3D view.

    serve_editor.py URL OUTDIR

On a store without occlusion: paints a visibility mapping by mouse over the histogram and
computes `occlusion_painted` from the page (radius 2, level 0, box, zero boundary); then computes
`occlusion` with the seismic ramp 0.02,0.3 (radius 3, normalised), the channel's separating
mapping; starts a slow job (Gaussian mask) and cancels it by the page's button; draws the channel's band of the spectrum as a polygon by mouse clicks; sets a map view
and saves the 3D view (channel_2d.png) and the TF by the page's button; loads examples/tf/channel_1d.json through the page's file
input (channel_1d.png); refuses a TF with a two-point polygon with the renderer's message;
picks channel voxels and makes the convex hull of their spectrum points a polygon
(channel_hull.png); orbits by mouse, timing the page's frames. Prints one JSON report line:
the mapping specs, job summaries, the polygons, the hull check and the frame gaps.
"""

import base64
import io
import json
import math
import os
import struct
import sys
import urllib.request

from PIL import Image
from playwright.sync_api import sync_playwright

URL, OUT = sys.argv[1], sys.argv[2]
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.makedirs(OUT, exist_ok=True)
BAND = [[0.47, 0.02], [0.58, 0.02], [0.58, 0.17], [0.47, 0.17]]
MAP_VIEW = "{azimuth: 0, elevation: 90, distance: 30, fov: 4}"


def canvas_point(page, selector, x, y):
    """The page coordinates of normalised (x, y), y upwards, on a canvas."""
    box = page.locator(selector).bounding_box()
    return box["x"] + x * box["width"], box["y"] + (1 - y) * box["height"]


def compute(page, settings):
    page.evaluate("(s) => { for (const [k, v] of Object.entries(s)) { const e = document.querySelector(k); e.value = v;"
                  " e.dispatchEvent(new Event('change')); } }", settings)
    ended = page.evaluate("seisocc.compute.ended || 0")
    page.click("#occ-compute")
    page.wait_for_function(f"(seisocc.compute.ended || 0) > {ended}", timeout=300000)
    job = page.evaluate("seisocc.compute.job")
    assert job["state"] == "complete", job
    return job


def save_3d(page, name):
    page.wait_for_function("seisocc.view3d.complete && !seisocc.view3d.inflight", timeout=120000)
    data = page.evaluate("seisocc.view3d.canvas.toDataURL('image/png')")
    with open(f"{OUT}/{name}", "wb") as f:
        f.write(base64.b64decode(data.split(",", 1)[1]))


def u16_tile(base, array, position, size):
    """A level-0 time-slice tile (0, 0) as the page receives it: u16, decoded."""
    url = f"{base}/slice/{array}/time/{position}/0/0/0?format=u16&size={size}"
    with urllib.request.urlopen(url) as r:
        w, h = int(r.headers["x-seisocc-width"]), int(r.headers["x-seisocc-height"])
        lo, step = float(r.headers["x-seisocc-lo"]), float(r.headers["x-seisocc-step"])
        q = struct.unpack(f"<{w * h}H", r.read())
    return w, h, [math.nan if v == 0 else lo + (v - 1) * step for v in q]


def inside(poly, x, y):
    c = False
    j = len(poly) - 1
    for i in range(len(poly)):
        (xi, yi), (xj, yj) = poly[i], poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            c = not c
        j = i
    return c


def highlight_check(page, shot, polygon):
    """Voxels whose (intensity, occlusion) lie in the polygon, against the marked pixels."""
    state = page.evaluate("({base: seisocc.base(), position: seisocc.views.time.position(), size: seisocc.tileSize,"
                          " range: seisocc.info.volumes.find(v => v.name === 'occlusion').occlusion.range})")
    base = URL.rstrip("/") + state["base"]
    w, h, amp = u16_tile(base, "amplitude", state["position"], state["size"])
    _, _, occ = u16_tile(base, "occlusion", state["position"], state["size"])
    lo, hi = state["range"]
    colour = tuple(round(255 * c + 1e-9) for c in polygon["color"])
    W, H = shot.size
    selected = bad = checked = 0
    for y in range(h):
        for x in range(w):
            px, py = 2 * (x - 30) + W // 2, 2 * (y - 40) + H // 2
            if not (0 <= px < W - 1 and 0 <= py < H - 1):
                continue
            a, o = amp[y * w + x], occ[y * w + x]
            s = min(1.0, max(0.0, (a - lo) / (hi - lo)))
            want = math.isfinite(a) and math.isfinite(o) and inside(polygon["points"], s, o)
            got = shot.getpixel((px, py)) == colour
            selected += want
            bad += want != got
            checked += 1
    return {"checked": checked, "selected": selected, "wrong": bad}


def main():
    report = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--disable-quic"],
        )
        page = browser.new_page(viewport={"width": 1500, "height": 1300}, device_scale_factor=1)
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(URL)
        page.wait_for_function("window.seisocc && window.seisocc.ready", timeout=60000)
        page.wait_for_function("seisocc.compute.painter.histogram", timeout=30000)

        # 1. Paint a mapping: a peak at S = 0.45 over the histogram (a click adds a point).
        page.select_option("#map-family", "painted")
        page.mouse.click(*canvas_point(page, "#mapping", 0.45, 0.95))
        page.mouse.move(*canvas_point(page, "#mapping", 0.45, 0.95))
        spec = page.inner_text("#map-spec")
        assert spec.startswith("points:") and len(spec.split(";")) == 3, spec
        report["painted"] = spec
        job = compute(page, {"#occ-radius": "2", "#occ-level": "0", "#occ-mask": "box",
                             "#occ-boundary": "zero", "#occ-name": "occlusion_painted"})
        report["painted_summary"] = job["summary"]

        # 2. The channel's mapping from the families, computed as `occlusion`.
        page.select_option("#map-family", "seismic-ramp")
        page.fill("#map-args", "0.02,0.3")
        page.dispatch_event("#map-args", "change")
        report["ramp"] = page.inner_text("#map-spec")
        job = compute(page, {"#occ-radius": "3", "#occ-level": "0", "#occ-mask": "box",
                             "#occ-boundary": "normalized", "#occ-name": "occlusion"})
        report["ramp_summary"] = job["summary"]
        page.wait_for_function("seisocc.spectrum && seisocc.hasOcclusion()", timeout=30000)

        # 2a. A slow job (a Gaussian mask) cancelled by the page's button: nothing is left of it.
        page.evaluate("(s) => { for (const [k, v] of Object.entries(s)) { const e = document.querySelector(k); e.value = v;"
                      " e.dispatchEvent(new Event('change')); } }",
                      {"#occ-radius": "8", "#occ-level": "0", "#occ-mask": "gauss", "#occ-name": "occlusion_cancelled"})
        ended = page.evaluate("seisocc.compute.ended || 0")
        page.click("#occ-compute")
        page.wait_for_function("seisocc.compute.job && seisocc.compute.job.state === 'running'"
                               " && !document.querySelector('#occ-cancel').disabled", timeout=60000)
        page.click("#occ-cancel")
        page.wait_for_function(f"(seisocc.compute.ended || 0) > {ended}", timeout=120000)
        report["cancelled"] = page.evaluate("seisocc.compute.job")
        page.select_option("#occ-mask", "box")

        # 2b. Edge-preserving (bilateral) occlusion from the σr field, and a bad σr refused
        #     with the field marked.
        report["bilateral_mapping"] = page.inner_text("#map-spec")
        job = compute(page, {"#occ-radius": "2", "#occ-level": "0", "#occ-mask": "box",
                             "#occ-boundary": "zero", "#occ-range-sigma": "0.1",
                             "#occ-name": "occlusion_bilateral"})
        report["bilateral_summary"] = job["summary"]
        page.fill("#occ-range-sigma", "-0.5")
        page.click("#occ-compute")
        page.wait_for_function("document.querySelector('#occ-range-sigma').getAttribute('aria-invalid') === 'true'",
                               timeout=30000)
        report["bilateral_refused"] = page.inner_text("#occ-status")
        page.fill("#occ-range-sigma", "")

        # 2c. "auto": select-mapping's ranking with thumbnails; a click takes a candidate.
        page.select_option("#map-family", "auto")
        page.wait_for_function("document.querySelectorAll('#map-ranking li').length >= 3", timeout=60000)
        ranking = page.evaluate("[...document.querySelectorAll('#map-ranking li')].map(li => li.dataset.mapping)")
        page.click("#map-ranking li:nth-child(2)")
        report["ranking"] = ranking
        report["ranking_radius"] = int(page.input_value("#occ-radius"))
        report["chosen"] = page.inner_text("#map-spec")

        # 3. The channel's band of the spectrum as a polygon, by mouse.
        page.click("#tf-new")
        for x, y in BAND:
            page.mouse.click(*canvas_point(page, "#spectrum", x, y))
        page.keyboard.press("Enter")
        polygons = page.evaluate("seisocc.transfer.toJSON().polygons")
        assert len(polygons) == 1 and len(polygons[0]["points"]) == 4, polygons
        report["polygon"] = polygons[0]["points"]
        # The raycaster's picture alone: the outline off (the render tests check it).
        page.uncheck("#v3-frame")
        page.evaluate(f"() => {{ seisocc.view3d.camera = {MAP_VIEW}; seisocc.view3d.draw(); }}")
        save_3d(page, "channel_2d.png")
        report["tf_2d"] = page.evaluate("seisocc.transfer.toJSON()")

        # 3a. The TF saved by the page's button, as a file.
        with page.expect_download() as download:
            page.click("#tf-save")
        with open(download.value.path()) as f:
            report["saved_tf"] = f.read()

        # 3b. Forward highlight: hovering the polygon marks on the time slice the voxels it
        # selects, checked pixel by pixel against the tiles' values here.
        page.evaluate("() => { const v = seisocc.views.time; v.zoom = 2; v.cx = 30; v.cy = 40; seisocc.schedule(); }")
        page.mouse.move(*canvas_point(page, "#spectrum", 0.525, 0.095))
        page.wait_for_function("seisocc.highlighted && seisocc.views.time.complete && seisocc.views.time.inflight.size === 0"
                               " && [...seisocc.tiles.keys()].some(k => k.includes('|occlusion|time|0|'))", timeout=30000)
        page.wait_for_timeout(300)
        shot = Image.open(io.BytesIO(page.locator('.view[data-axis="time"] canvas').screenshot())).convert("RGB")
        shot.save(f"{OUT}/highlight.png")
        report["highlight"] = highlight_check(page, shot, polygons[0])
        page.mouse.move(10, 10)

        # 4. The same intensities as a 1D TF, loaded from a file; a bad file is refused.
        page.set_input_files("#tf-load", os.path.join(ROOT, "examples/tf/channel_1d.json"))
        page.wait_for_function("seisocc.transfer.polygons.length === 0", timeout=10000)
        page.wait_for_timeout(100)
        save_3d(page, "channel_1d.png")
        bad = os.path.join(OUT, "bad_tf.json")
        with open(bad, "w") as f:
            json.dump({"polygons": [{"points": [[0, 0], [1, 1]]}]}, f)
        n = page.evaluate("seisocc.errors.length")
        page.set_input_files("#tf-load", bad)
        page.wait_for_function(f"seisocc.errors.length > {n}", timeout=10000)
        report["bad_tf_error"] = page.evaluate("seisocc.errors[seisocc.errors.length - 1]")

        # 5. Picks on the channel's core → their hull as a polygon.
        info = page.evaluate("seisocc.info")
        dims = [a["count"] for a in info["axes"]]
        ni, nx, ns = dims
        picks = []
        for il in range(4, ni - 4, 6):
            phase = 2 * math.pi * il / max(ni / 1.5, 1)
            cx = nx / 2 + nx / 5 * math.sin(phase)
            ct = ns / 2 + ns / 12 * math.sin(phase / 2)
            picks.append([il, round(cx), round(ct)])
        page.evaluate("(ps) => { seisocc.picks = []; }", picks)
        for i, (il, xl, t) in enumerate(picks):
            at = page.evaluate(f"[seisocc.axisValue(0, {il}), seisocc.axisValue(1, {xl}), seisocc.axisValue(2, {t})]")
            page.evaluate("([at, add]) => seisocc.pick(at, add)", [at, i > 0])
        page.fill("#tf-dilate", "1")
        page.click("#tf-hull")
        hull = page.evaluate("""() => { const t = seisocc.transfer, poly = t.polygons[t.polygons.length - 1].points;
            const inside = (x, y) => { let c = false; for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
              const [xi, yi] = poly[i], [xj, yj] = poly[j];
              if ((yi > y) !== (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi) c = !c; } return c; };
            const pts = seisocc.picks.filter(p => p.bin).map(p => [(p.bin.intensity_bin + 0.5) / p.bin.bins, (p.bin.occlusion_bin + 0.5) / p.bin.bins]);
            return { points: poly, picks: pts.length, outside: pts.filter(([x, y]) => !inside(x, y)).length }; }""")
        report["hull"] = hull
        save_3d(page, "channel_hull.png")
        report["tf_hull"] = page.evaluate("seisocc.transfer.toJSON()")

        # 6. Orbit by mouse, timing the page's frames while pictures stream.
        page.evaluate("""() => { window.gaps = []; let last = performance.now(); window.orbiting = true;
            const tick = (t) => { window.gaps.push(t - last); last = t; if (window.orbiting) requestAnimationFrame(tick); };
            requestAnimationFrame(tick); }""")
        frames0 = page.evaluate("seisocc.view3d.frames")
        x, y = canvas_point(page, "#view3d", 0.5, 0.5)
        page.mouse.move(x, y)
        page.mouse.down()
        for i in range(1, 31):
            page.mouse.move(x + 4 * i, y + i)
            page.wait_for_timeout(30)
        page.mouse.up()
        page.evaluate("window.orbiting = false")
        save_3d(page, "orbited.png")
        gaps = page.evaluate("window.gaps")
        report["orbit"] = {
            "camera": page.evaluate("seisocc.view3d.camera"),
            "frames": page.evaluate("seisocc.view3d.frames") - frames0,
            "longest_frame_ms": max(gaps[1:]) if len(gaps) > 1 else None,
        }
        report["errors"] = errors
        report["page_errors"] = page.evaluate("seisocc.errors")
        page.screenshot(path=f"{OUT}/editor.png")
        browser.close()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
