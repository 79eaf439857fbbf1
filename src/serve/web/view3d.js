// The 3D view, drawn by one of two renderers for the page's camera, mode and transfer
// function. "page" (the default where the browser has a GPU): the page's own raycaster over a
// brick pool streamed from the server (client3d.js), sized by the budget set beside it; the TF
// is a table in the page, so an edit redraws without a round trip. "server": the picture of
// `/api/…/render`, the renderer of `seisocc render` (on the server's GPU where it has one),
// the page raycaster's reference and the fallback without WebGL2. Drag orbits, the wheel moves
// the camera in and out; while the camera moves frames are quick (coarser, half size, and in
// the page with half the samples) and the full picture follows once it stops. The slices can
// cut the volume open at their positions, and clip it to the box their views show (following
// their pans and zooms); the survey's outline and axis labels are drawn unless switched off.

import { ClientRenderer } from './client3d.js';
import { cameraFrame, project } from './scene3d.js';

const $ = (s) => document.querySelector(s);
const AXES = ['inline', 'crossline', 'time'];
// The voxel axes of a slice view's columns and rows (slices.js).
const IMAGE_AXES = { inline: [1, 2], crossline: [0, 2], time: [0, 1] };

export class View3D {
  constructor(app) {
    this.app = app;
    this.canvas = $('#view3d');
    this.overlay = $('#v3-overlay');
    this.camera = { azimuth: 35, elevation: 25, distance: 2.2, fov: 35 };
    this.frames = 0;
    this.inflight = null;
    this.settle = 0;
    this.stats = null;
    // The page's renderer where the browser has a GPU (or the link asks for it); the server's
    // where WebGL2 is missing or drawn in software.
    const gpu = ClientRenderer.supported();
    const asked = new URLSearchParams(location.hash.slice(1)).get('renderer');
    $('#v3-renderer').value = gpu.ok && (asked === 'client' || (!gpu.software && asked !== 'server')) ? 'client' : 'server';
    $('#v3-renderer').querySelector('option[value=client]').disabled = !gpu.ok;
    $('#v3-budget').disabled = !this.client;
    // A link may set the picture's size (`size3d=WxH`), else the canvas's.
    const size = (new URLSearchParams(location.hash.slice(1)).get('size3d') || '').split('x').map(Number);
    if (size.length === 2 && size.every((n) => n >= 16 && n <= 2048)) this.size = size;
    this.wire();
  }

  get client() { return $('#v3-renderer').value === 'client'; }

  /// The view as both renderers take it (`moving`: the quick one drawn while the camera moves).
  view(moving) {
    // `size`: a picture size other than the canvas's (the tests' smaller pictures).
    const [width, height] = this.size || [this.canvas.width, this.canvas.height];
    const mode = $('#v3-mode').value;
    const v = {
      width, height, camera: { ...this.camera }, mode, quality: moving ? 4 : 1, samples: moving ? 1 : 2,
      shading: $('#v3-shading').checked, tf: this.app.transfer.toJSON(),
      iso: mode === 'iso' ? Number($('#v3-iso').value) : 0, planes: [],
    };
    if ($('#v3-clip').checked) v.clip = this.clipBox();
    if ($('#v3-cut').checked) {
      v.planes = AXES.map((a, axis) => {
        const n = this.app.info.axes[axis].count;
        return { axis, at: Math.max(0, Math.min(n - 1, this.app.axisIndex(axis, this.app.views[a].position()))), position: this.app.views[a].position() };
      });
    }
    return v;
  }

  /// The box of level-0 voxels the three slice views show ([first, last] per axis): each axis
  /// is shown by two views, and the box keeps what both show.
  clipBox() {
    const box = this.app.info.axes.map((x) => [0, x.count - 1]);
    for (const name of AXES) {
      const v = this.app.views[name], w = v.canvas.width, h = v.canvas.height;
      const [x0, y0] = v.toImage(0, 0), [x1, y1] = v.toImage(w, h);
      IMAGE_AXES[name].forEach((a, i) => {
        const [lo, hi] = i === 0 ? [x0, x1] : [y0, y1];
        box[a] = [Math.max(box[a][0], Math.floor(lo)), Math.min(box[a][1], Math.ceil(hi) - 1)];
      });
    }
    return box.map(([lo, hi], a) => (lo <= hi ? [lo, hi] : [0, this.app.info.axes[a].count - 1]));
  }

  /// Redraws when the slice views' box changed under a clipped view.
  followSlices() {
    if (!$('#v3-clip').checked || !this.app.info) return;
    const box = JSON.stringify(this.clipBox());
    if (box !== this.lastBox) {
      this.lastBox = box;
      this.moved();
    }
  }

  /// The query of a view for the server.
  query(v, moving) {
    const c = v.camera;
    const q = new URLSearchParams({
      size: moving ? `${Math.max(16, v.width >> 1)}x${Math.max(16, v.height >> 1)}` : `${v.width}x${v.height}`,
      camera: [c.azimuth, c.elevation, c.distance].map((x) => +x.toFixed(3)).join(','),
      fov: String(c.fov), mode: v.mode, quality: String(v.quality),
      shading: v.shading ? '1' : '0', frame: $('#v3-frame').checked ? '1' : '0',
      tf: JSON.stringify(v.tf),
    });
    if (v.mode === 'iso') q.set('iso', String(v.iso));
    if (v.clip) {
      q.set('clip', v.clip.map(([lo, hi], a) => `${this.app.axisValue(a, lo)}:${this.app.axisValue(a, hi)}`).join(','));
    }
    if (v.planes.length) q.set('cut', v.planes.map((p) => `${AXES[p.axis]}:${p.position}`).join(';'));
    return q;
  }

  /// Asks for the picture of the current view. One picture is worked on at a time: a view
  /// asked for meanwhile is drawn next (the latest wins).
  draw(moving = false) {
    if (!this.app.info) return;
    this.want = moving && this.want !== 'final' ? 'moving' : 'final';
    this.complete = false;
    if (this.inflight) return;
    if (this.client) this.runClient();
    else this.issue();
  }

  issue() {
    const moving = this.want === 'moving';
    this.want = null;
    const ctl = new AbortController();
    this.inflight = ctl;
    const url = `${this.app.base()}/render?${this.query(this.view(moving), moving)}`;
    const t0 = performance.now();
    fetch(url, { signal: ctl.signal }).then(async (r) => {
      if (!r.ok) throw new Error((await r.json()).error);
      this.stats = JSON.parse(r.headers.get('x-seisocc-stats') || 'null');
      const bitmap = await createImageBitmap(await r.blob());
      const ctx = this.canvas.getContext('2d');
      ctx.imageSmoothingEnabled = true;
      ctx.drawImage(bitmap, 0, 0, this.canvas.width, this.canvas.height);
      this.frames++;
      this.frameMs = performance.now() - t0;
      const s = this.stats || {};
      $('#v3-info').textContent = `${moving ? 'moving' : 'level'} ${s.level ?? '?'}, ${this.frameMs.toFixed(0)} ms on ${s.device ?? '?'}`;
    }).catch((e) => {
      if (e.name !== 'AbortError') this.app.error(`3D view: ${e.message}`);
    }).finally(() => {
      this.inflight = null;
      if (this.want) this.draw(this.want === 'moving');
      else this.complete = !moving;
    });
  }

  /// The page's renderer for the current store and budget (opened on first use, reopened when
  /// the store or its content changes).
  async renderer() {
    const key = `${this.app.base()}@${this.app.info.version}`;
    const budget = Math.round(Number($('#v3-budget').value) * 2 ** 20);
    if (this.renderer3d?.key !== key) {
      this.renderer3d = null;
      const r = await ClientRenderer.open(this.app.base(), budget);
      r.key = key;
      this.renderer3d = r;
    } else if (this.renderer3d.budget !== budget) {
      this.renderer3d.setBudget(budget);
    }
    return this.renderer3d;
  }

  /// Draws the views asked for with the page's renderer until none is waiting. Its canvas
  /// takes the server picture's place; the outline is drawn over it.
  async runClient() {
    this.inflight = true;
    // A view asked for meanwhile supersedes the one being drawn.
    const stale = () => this.want != null;
    try {
      const r = await this.renderer();
      this.showCanvas(r.canvas);
      while (this.want && this.client) {
        const moving = this.want === 'moving';
        this.want = null;
        const view = this.view(moving);
        // While moving: half the rays, each with half the samples, at a coarser level.
        if (moving) [view.width, view.height] = [Math.max(16, view.width >> 1), Math.max(16, view.height >> 1)];
        const t0 = performance.now();
        // What is resident stands in while the rest streams (and is all a moving frame draws).
        if (moving || r.missing(view) > 0) {
          await r.interim(view);
          this.drawOutline(r.scene, view);
          this.frames++;
        }
        if (moving) {
          // A few MiB of bricks a moving frame, so that the next one is not held up.
          await r.prefetch(view, Math.max(2, Math.floor(2 ** 22 / (4 * r.scene.brick ** 3))));
          continue;
        }
        await r.prefetch(view);
        if (stale()) continue;
        if (await r.final(view, stale)) {
          this.drawOutline(r.scene, view);
          this.frames++;
          this.frameMs = performance.now() - t0;
          this.stats = r.last;
          const s = r.last;
          $('#v3-info').textContent = `level ${s.level}, ${this.frameMs.toFixed(0)} ms in the page, ${s.passes} passes, ${s.fetched} bricks fetched, pool ${s.slots}`;
          if (!this.want) this.complete = true;
        }
      }
    } catch (e) {
      this.want = null;
      this.app.error(`3D view: ${e.message}`);
    } finally {
      this.inflight = null;
      if (this.want) this.draw(this.want === 'moving');
    }
  }

  /// Shows the page renderer's canvas (or, with none, the server's picture).
  showCanvas(gl) {
    const stage = $('#v3-stage');
    for (const c of stage.querySelectorAll('canvas.gl')) if (c !== gl) c.remove();
    if (gl && !gl.isConnected) {
      gl.classList.add('gl');
      stage.insertBefore(gl, this.overlay);
    }
    if (gl) gl.hidden = !this.client;
    if (!this.client) this.overlay.getContext('2d').clearRect(0, 0, this.overlay.width, this.overlay.height);
  }

  /// The picture on show, as a PNG data URL (the page's raycaster's without the outline).
  picture() {
    return (this.client && this.renderer3d ? this.renderer3d.canvas : this.canvas).toDataURL('image/png');
  }

  /// The survey's box and its axes' names and ranges over the page renderer's picture (the
  /// server draws its own).
  drawOutline(scene, view) {
    const ctx = this.overlay.getContext('2d');
    ctx.clearRect(0, 0, this.overlay.width, this.overlay.height);
    if (!$('#v3-frame').checked) return;
    const f = cameraFrame(scene, view);
    const e = f.extent;
    const corner = (c) => [0, 1, 2].map((a) => ((c >> a) & 1) * e[a]);
    const at = (p) => project(f, p, this.overlay.width, this.overlay.height);
    ctx.save();
    ctx.strokeStyle = 'rgba(200, 200, 200, 0.8)';
    ctx.fillStyle = 'rgb(230, 230, 230)';
    ctx.font = '11px sans-serif';
    for (let c = 0; c < 8; c++) {
      for (let a = 0; a < 3; a++) {
        if ((c >> a) & 1) continue;
        const p = at(corner(c)), q = at(corner(c | (1 << a)));
        if (!p || !q) continue;
        ctx.beginPath();
        ctx.moveTo(p[0], p[1]);
        ctx.lineTo(q[0], q[1]);
        ctx.stroke();
        const m = c === 0 && at(corner(0).map((v, i) => (i === a ? e[a] / 2 : v)));
        if (m) {
          const x = this.app.info.axes[a];
          const unit = { time: ' ms', depth: ' m' }[x.name] || '';
          ctx.fillText(`${x.name} ${x.first}–${x.first + x.step * (x.count - 1)}${unit}`, m[0] + 3, m[1] - 3);
        }
      }
    }
    ctx.restore();
  }

  /// A quick frame now, the full one once the camera has been still for 150 ms.
  moved() {
    this.draw(true);
    clearTimeout(this.settle);
    this.settle = setTimeout(() => this.draw(false), 150);
  }

  wire() {
    const c = $('#v3-stage');
    let drag = null;
    c.addEventListener('mousedown', (e) => { drag = { x: e.clientX, y: e.clientY, ...this.camera }; });
    window.addEventListener('mousemove', (e) => {
      if (!drag) return;
      this.camera.azimuth = drag.azimuth - (e.clientX - drag.x) * 0.5;
      this.camera.elevation = Math.max(-89, Math.min(89, drag.elevation + (e.clientY - drag.y) * 0.5));
      this.moved();
    });
    window.addEventListener('mouseup', () => { drag = null; });
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.camera.distance = Math.max(0.3, Math.min(20, this.camera.distance * (e.deltaY < 0 ? 0.9 : 1.1)));
      this.moved();
    }, { passive: false });
    for (const id of ['#v3-mode', '#v3-iso', '#v3-shading', '#v3-cut', '#v3-clip', '#v3-frame', '#v3-renderer', '#v3-budget']) {
      $(id).addEventListener('change', () => {
        $('#v3-iso').hidden = $('#v3-mode').value !== 'iso';
        $('#v3-budget').disabled = !this.client;
        if (!this.client) this.showCanvas(null);
        this.draw();
      });
    }
  }
}
