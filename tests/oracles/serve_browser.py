"""The inspection page in a real browser: Debian's Chromium, headless, driven by Playwright.

    serve_browser.py URL OUTDIR

Loads the page and waits for its ready flag; sets each slice view to 2 screen pixels per voxel
and checks every on-screen voxel's pixels in a screenshot against the tile's values (fetched
as f32 from the API) mapped through the page's colour map and clip; zooms out (coarser tiles
arrive) and back in (finer ones replace them) and moves a slice, with no blank frame; clicks a
voxel and compares the marker's bin with the API's pick; shift-click adds one; draws a section;
reloads from the URL's hash and finds the same view; switches survey. Screenshots go to OUTDIR.
"""

import io
import json
import math
import os
import struct
import sys
import time
import urllib.request

from PIL import Image
from playwright.sync_api import sync_playwright

URL, OUT = sys.argv[1], sys.argv[2]
BASE = URL.rstrip("/")
os.makedirs(OUT, exist_ok=True)


def seismic(t):
    if t < 0.5:
        u = t / 0.5
        return (u, u, 0.55 + 0.45 * u)
    u = (t - 0.5) / 0.5
    return (1 - 0.45 * u, 1 - u, 1 - u)


def colour(v, lo, hi):
    if not math.isfinite(v):
        return (128, 128, 128)
    t = min(1.0, max(0.0, (v - lo) / (hi - lo))) if hi > lo else 0.5
    return tuple(max(0, min(255, round(c * 255))) for c in seismic(t))


def tile_values(store, array, axis, position, level, tx, ty, size):
    url = f"{BASE}/api/stores/{store}/slice/{array}/{axis}/{position}/{level}/{tx}/{ty}?size={size}"
    with urllib.request.urlopen(url) as r:
        w, h = int(r.headers["x-seisocc-width"]), int(r.headers["x-seisocc-height"])
        data = r.read()
    return w, h, struct.unpack(f"<{w * h}f", data)


def wait_complete(page, timeout=20):
    page.wait_for_function(
        "() => { const s = window.seisocc; return ['inline','crossline','time'].every(a => s.views[a].complete"
        " && s.views[a].inflight.size === 0); }",
        timeout=timeout * 1000,
    )


def main():
    report = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--disable-quic"],
        )
        page = browser.new_page(viewport={"width": 1400, "height": 900}, device_scale_factor=1)
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        t0 = time.time()
        page.goto(URL)
        page.wait_for_function("window.seisocc && window.seisocc.ready", timeout=30000)
        report["first_ready_s"] = time.time() - t0
        page.screenshot(path=f"{OUT}/page.png")
        state = page.evaluate("({store: seisocc.storeId, array: seisocc.array, clip: seisocc.clip, cmap: seisocc.cmap,"
                              " tile: seisocc.tileSize, levels: seisocc.levels().length,"
                              " views: Object.fromEntries(['inline','crossline','time'].map(a => [a, {index0: seisocc.views[a].index0,"
                              " position: seisocc.views[a].position(), w: seisocc.views[a].canvas.width, h: seisocc.views[a].canvas.height}]))})")
        assert state["cmap"] == "seismic", state
        lo, hi = state["clip"]
        assert state["levels"] >= 3, state

        # 1. Pixels against tile values: 2 pixels per voxel, the centre on a voxel corner.
        page.evaluate("""() => { const s = seisocc; s.showLines = false;
            for (const a of ['inline','crossline','time']) { const v = s.views[a]; v.zoom = 2; v.cx = 30; v.cy = 40; }
            s.schedule(); }""")
        wait_complete(page)
        page.wait_for_timeout(200)
        checked = 0
        for axis, v in state["views"].items():
            shot = Image.open(io.BytesIO(page.locator(f'.view[data-axis="{axis}"] canvas').screenshot())).convert("RGB")
            shot.save(f"{OUT}/{axis}.png")
            W, H = v["w"], v["h"]
            size = state["tile"]
            tw, th, vals = tile_values(state["store"], state["array"], axis, v["position"], 0, 0, 0, size)
            bad = []
            for y in range(th):
                for x in range(tw):
                    px, py = 2 * (x - 30) + W // 2, 2 * (y - 40) + H // 2
                    if not (0 <= px < W - 1 and 0 <= py < H - 1):
                        continue
                    want = colour(vals[y * tw + x], lo, hi)
                    for dx in (0, 1):
                        for dy in (0, 1):
                            got = shot.getpixel((px + dx, py + dy))
                            if max(abs(a - b) for a, b in zip(got, want)) > 2:
                                bad.append((axis, x, y, got, want))
                    checked += 1
            assert not bad, f"{len(bad)} pixels differ, e.g. {bad[:5]}"
        assert checked > 10000, checked
        report["pixels_checked"] = checked

        # 2. Zoom out, in, and move: coarse tiles first, finer ones over them, never blank.
        page.evaluate("seisocc.arrivals.length = 0; seisocc.views.time.zoom = 0.22; seisocc.schedule()")
        wait_complete(page)
        coarse = page.evaluate("seisocc.views.time.level()")
        assert coarse >= 2, coarse
        page.screenshot(path=f"{OUT}/zoomed_out.png")
        page.evaluate("seisocc.setPosition('time', seisocc.views.time.index0 + 17)")
        wait_complete(page)
        box = page.locator('.view[data-axis="time"] canvas').bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        for _ in range(8):
            page.mouse.wheel(0, -100)
            page.wait_for_timeout(30)
        wait_complete(page)
        page.screenshot(path=f"{OUT}/zoomed_in.png")
        fine = page.evaluate("seisocc.views.time.level()")
        arrivals = page.evaluate("seisocc.arrivals.filter(a => a.view === 'time').map(a => a.level)")
        assert fine < coarse and coarse in arrivals and fine in arrivals, (coarse, fine, arrivals)
        assert arrivals.index(coarse) < arrivals.index(fine), arrivals
        blank = page.evaluate("Object.values(seisocc.views).map(v => v.blankFrames)")
        assert blank == [0, 0, 0], blank
        report["levels_seen"] = sorted(set(arrivals))

        # 3. The inverse pick: click a voxel of the inline slice, then shift-click another.
        page.evaluate("""() => { const v = seisocc.views.inline; v.zoom = 2; v.cx = 30; v.cy = 40; seisocc.schedule(); }""")
        wait_complete(page)
        box = page.locator('.view[data-axis="inline"] canvas').bounding_box()
        W, H = state["views"]["inline"]["w"], state["views"]["inline"]["h"]
        x, y = 12, 25  # voxel (crossline index, sample index) on screen
        px, py = 2 * (x - 30) + W // 2 + 1, 2 * (y - 40) + H // 2 + 1
        page.mouse.click(box["x"] + px, box["y"] + py)
        page.wait_for_function("seisocc.picks.length === 1")
        pick = page.evaluate("seisocc.picks[0]")
        info = json.load(urllib.request.urlopen(f"{BASE}/api/stores/{state['store']}"))
        ax = info["axes"]
        il = ax[0]["first"] + ax[0]["step"] * state["views"]["inline"]["index0"]
        xl = ax[1]["first"] + ax[1]["step"] * x
        t = ax[2]["first"] + ax[2]["step"] * y
        want = json.load(urllib.request.urlopen(
            f"{BASE}/api/stores/{state['store']}/voxel?inline={il}&crossline={xl}&time={t}&bins=128"))
        assert pick["index"] == want["index"] and pick["bin"] == want["bin"], (pick, want)
        page.keyboard.down("Shift")
        page.mouse.click(box["x"] + px + 10, box["y"] + py + 10)
        page.keyboard.up("Shift")
        page.wait_for_function("seisocc.picks.length === 2")
        page.wait_for_timeout(100)
        spectrum = Image.open(io.BytesIO(page.locator("#spectrum").screenshot())).convert("RGB")
        sw, sh = spectrum.size
        b = pick["bin"]
        cx, cy = (b["intensity_bin"] + 0.5) / 128 * sw, sh - (b["occlusion_bin"] + 0.5) / 128 * sh
        ring = [spectrum.getpixel((int(cx + 5 * math.cos(a)), int(cy + 5 * math.sin(a))))
                for a in [k * math.pi / 8 for k in range(16)]
                if 0 <= cx + 5 * math.cos(a) < sw and 0 <= cy + 5 * math.sin(a) < sh]
        assert any(r > 200 and g < 120 and bl < 120 for r, g, bl in ring), ring
        page.screenshot(path=f"{OUT}/picks.png")
        report["pick"] = pick["bin"]

        # 4. A section along a polyline drawn on the time slice.
        page.evaluate("() => { const v = seisocc.views.time; v.fitted = false; seisocc.schedule(); }")
        wait_complete(page)
        page.click("#section-draw")
        box = page.locator('.view[data-axis="time"] canvas').bounding_box()
        page.mouse.click(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.3)
        page.mouse.click(box["x"] + box["width"] * 0.7, box["y"] + box["height"] * 0.6)
        page.keyboard.press("Enter")
        page.wait_for_function("seisocc.arrivals.some(a => a.view === 'section') && seisocc.section.complete", timeout=20000)
        page.screenshot(path=f"{OUT}/section.png")

        # 5. The URL holds the view: a reload shows the same slices and colours.
        page.evaluate("seisocc.setPosition('crossline', 7)")
        page.wait_for_timeout(300)
        url = page.url
        assert "crossline=" in url, url
        before = page.evaluate("['inline','crossline','time'].map(a => seisocc.views[a].index0)")
        page.goto("about:blank")
        page.goto(url)
        page.wait_for_function("window.seisocc && window.seisocc.ready", timeout=30000)
        after = page.evaluate("['inline','crossline','time'].map(a => seisocc.views[a].index0)")
        assert before == after, (before, after)

        # 6. The survey switcher.
        stores = [s["id"] for s in json.load(urllib.request.urlopen(f"{BASE}/api/stores"))["stores"]]
        if len(stores) > 1:
            page.select_option("#store", stores[1])
            page.wait_for_function(f"seisocc.storeId === {json.dumps(stores[1])} && seisocc.ready", timeout=30000)
            page.screenshot(path=f"{OUT}/switched.png")
        assert not errors, errors
        assert not page.evaluate("seisocc.errors"), page.evaluate("seisocc.errors")
        browser.close()
    print("browser checks passed:", json.dumps(report))


if __name__ == "__main__":
    main()
