"""The page's own raycaster (WebGL2, through SwiftShader here) against the server's, in a real
browser (Chromium, headless, Playwright).

    serve_client3d.py URL OUTDIR POOL_MIB

For each case (composite with the default 1D TF; the channel's 2D polygon, shaded; MIP; an iso
surface; the volume cut open at the slices; the channel polygon in a map view; clipped to the
box of the slice views, zoomed in) sets the page's
3D view, waits for the page's final picture and saves it (CASE.client.png) beside
`/api/…/render` of the same view on the server's CPU renderer without outline
(CASE.server.png). Then the shaded 2D case again, smaller, with a brick pool of POOL_MIB (an
eighth of the survey: pool.client.png, pool.server.png), and an orbit by mouse, timing the
page's frames while bricks stream.
Prints one JSON report line: per case the page renderer's statistics, the pool's, the orbit's.
"""

import base64
import json
import os
import sys
import time
import urllib.request

from playwright.sync_api import sync_playwright

URL, OUT, POOL_MIB = sys.argv[1], sys.argv[2], float(sys.argv[3])
os.makedirs(OUT, exist_ok=True)
SIZE = [160, 120]
POOL_SIZE = [100, 75]
BAND = [[0.47, 0.02], [0.58, 0.02], [0.58, 0.17], [0.47, 0.17]]
CHANNEL = {"colormap": "seismic", "opacity": [[0, 0.3], [0.3, 0], [0.7, 0], [1, 0.3]],
           "polygons": [{"points": BAND, "color": [1.0, 0.6, 0.1], "opacity": 0.9}]}
DEFAULT = {"colormap": "seismic", "opacity": [[0, 0.3], [0.3, 0], [0.7, 0], [1, 0.3]]}
ORBIT = {"azimuth": 35, "elevation": 25, "distance": 2.2, "fov": 35}
MAP = {"azimuth": 0, "elevation": 90, "distance": 30, "fov": 4}
CASES = [
    ("composite", {"tf": DEFAULT, "mode": "composite", "camera": ORBIT}),
    ("channel_shaded", {"tf": CHANNEL, "mode": "composite", "shading": True, "camera": {**ORBIT, "azimuth": 60}}),
    ("mip", {"tf": DEFAULT, "mode": "mip", "camera": {**ORBIT, "elevation": 40}}),
    ("iso", {"tf": DEFAULT, "mode": "iso", "iso": 230, "camera": {**ORBIT, "azimuth": 120}}),
    ("cut", {"tf": DEFAULT, "mode": "composite", "cut": True, "camera": {**ORBIT, "azimuth": 210}}),
    ("channel_map", {"tf": CHANNEL, "mode": "composite", "camera": MAP}),
    # Clipped to the box the slice views show, two of them zoomed in.
    ("clip", {"tf": DEFAULT, "mode": "composite", "clip": True, "camera": {**ORBIT, "azimuth": 300},
              "js": "seisocc.views.time.zoom *= 2.5; seisocc.views.inline.zoom *= 2; seisocc.render();"}),
]


def save(name, data_url):
    with open(f"{OUT}/{name}", "wb") as f:
        f.write(base64.b64decode(data_url.split(",", 1)[1]))


def show(page, case):
    """Sets the 3D view as `case` says, its switches by the page's own controls, and waits
    for the page's final picture."""
    page.evaluate("""(c) => { if (c.js) (new Function(c.js))(); seisocc.view3d.camera = { ...c.camera };
        seisocc.transfer.apply(c.tf); }""", case)
    page.select_option("#v3-mode", case["mode"])
    if case["mode"] == "iso":
        page.fill("#v3-iso", str(case["iso"]))
        page.dispatch_event("#v3-iso", "change")
    for box, on in [("#v3-shading", case.get("shading")), ("#v3-cut", case.get("cut")),
                    ("#v3-clip", case.get("clip")), ("#v3-frame", False)]:
        page.set_checked(box, bool(on))
    page.evaluate("() => { seisocc.view3d.complete = false; seisocc.view3d.draw(); }")
    page.wait_for_function("seisocc.view3d.complete && !seisocc.view3d.inflight", timeout=300000)


def reference(page, name):
    """The server's CPU picture of the page's current view."""
    query = page.evaluate("seisocc.view3d.query(seisocc.view3d.view(false), false).toString()")
    base = URL.rstrip("/") + page.evaluate("seisocc.base()")
    with urllib.request.urlopen(f"{base}/render?{query}&device=cpu&frame=0", timeout=300) as r:
        with open(f"{OUT}/{name}", "wb") as f:
            f.write(r.read())


def main():
    report = {"cases": {}}
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            args=["--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"],
        )
        page = browser.new_page(viewport={"width": 1500, "height": 1300}, device_scale_factor=1)
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(URL.rstrip("/") + f"/#renderer=client&size3d={SIZE[0]}x{SIZE[1]}")
        page.wait_for_function("window.seisocc && window.seisocc.ready", timeout=60000)
        report["renderer"] = page.evaluate("document.querySelector('#v3-renderer').value")
        for name, case in CASES:
            t = time.time()
            show(page, case)
            report.setdefault("seconds", {})[name] = round(time.time() - t, 1)
            save(f"{name}.client.png", page.evaluate("seisocc.view3d.picture()"))
            reference(page, f"{name}.server.png")
            report["cases"][name] = page.evaluate("({...seisocc.view3d.stats, clip: seisocc.view3d.view(false).clip || null})")

        # The frustum: with a narrow field of view, only some level-0 bricks may show.
        report["frustum"] = page.evaluate("""() => { const r = seisocc.view3d.renderer3d, v = seisocc.view3d.view(false);
            const narrow = { ...v, camera: { ...v.camera, fov: 6 } };
            const { setup } = r.frameSetup(narrow);
            const n = r.scene.levels[0].bricks; let shown = 0;
            for (let i = 0; i < n[0]; i++) for (let j = 0; j < n[1]; j++) for (let k = 0; k < n[2]; k++) shown += r.onScreen(setup, narrow, 0, [i, j, k]);
            return { shown, total: n[0] * n[1] * n[2] }; }""")

        # The shaded channel again with a pool of an eighth of the survey (a smaller picture:
        # its rays suspend and resume over hundreds of passes).
        budget = """(mib) => { const b = document.querySelector('#v3-budget'); b.value = String(mib);
            b.dispatchEvent(new Event('change')); }"""
        page.evaluate(f"seisocc.view3d.size = {json.dumps(POOL_SIZE)}")
        page.evaluate(budget, POOL_MIB)
        t = time.time()
        show(page, CASES[1][1])
        report["seconds"]["pool"] = round(time.time() - t, 1)
        save("pool.client.png", page.evaluate("seisocc.view3d.picture()"))
        reference(page, "pool.server.png")
        report["pool"] = page.evaluate("seisocc.view3d.stats")
        report["pool_mib"] = POOL_MIB
        page.evaluate(f"seisocc.view3d.size = {json.dumps(SIZE)}")
        page.evaluate(budget, 256)
        page.wait_for_function("seisocc.view3d.complete && !seisocc.view3d.inflight", timeout=300000)

        # Orbit by mouse while bricks stream, timing the page's frames.
        page.evaluate("""() => { window.gaps = []; let last = performance.now(); window.orbiting = true;
            const tick = (t) => { window.gaps.push(t - last); last = t; if (window.orbiting) requestAnimationFrame(tick); };
            requestAnimationFrame(tick); }""")
        before = page.evaluate("seisocc.view3d.picture()")
        # A cold pool: what the orbit draws streams in while it goes.
        page.evaluate("seisocc.view3d.renderer3d.setBudget(256 * 2 ** 20)")
        state0 = page.evaluate("({frames: seisocc.view3d.frames, fetched: seisocc.view3d.renderer3d.stream.fetched,"
                               " wire: seisocc.view3d.renderer3d.stream.wire})")
        box = page.locator("#v3-stage").bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(x, y)
        page.mouse.down()
        for i in range(1, 21):
            page.mouse.move(x + 6 * i, y + 2 * i)
            page.wait_for_timeout(100)
        page.mouse.up()
        page.wait_for_function("seisocc.view3d.complete && !seisocc.view3d.inflight", timeout=300000)
        page.evaluate("window.orbiting = false")
        after = page.evaluate("seisocc.view3d.picture()")
        state1 = page.evaluate("({frames: seisocc.view3d.frames, fetched: seisocc.view3d.renderer3d.stream.fetched,"
                               " wire: seisocc.view3d.renderer3d.stream.wire})")
        gaps = page.evaluate("window.gaps")
        frames = state1["frames"] - state0["frames"]
        report["orbit"] = {
            "camera": page.evaluate("seisocc.view3d.camera"),
            "frames": frames,
            "bricks": state1["fetched"] - state0["fetched"],
            "wire_bytes": state1["wire"] - state0["wire"],
            "changed": before != after,
            "longest_frame_ms": max(gaps[1:]) if len(gaps) > 1 else None,
        }
        report["errors"] = errors
        report["page_errors"] = page.evaluate("seisocc.errors")
        browser.close()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
