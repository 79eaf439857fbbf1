// The 3D view: the survey drawn by the server's raycaster (`/api/…/render`, the renderer of
// `seisocc render`, on the server's GPU where it has one) for the page's camera, mode and
// transfer function. Drag orbits, the wheel moves the camera in and out; while the camera moves
// each frame is drawn at half size and coarser detail, and the full picture follows once it
// stops. One request is in flight at a time, the latest view asked for sent next. The slices
// can cut the volume open at their positions; the survey's outline and axis labels are drawn
// unless switched off.

const $ = (s) => document.querySelector(s);

export class View3D {
  constructor(app) {
    this.app = app;
    this.canvas = $('#view3d');
    this.camera = { azimuth: 35, elevation: 25, distance: 2.2, fov: 35 };
    this.frames = 0;
    this.inflight = null;
    this.settle = 0;
    this.stats = null;
    this.wire();
  }

  /// The query of a view (`moving`: the quick one drawn while the camera moves).
  query(moving) {
    const { width: W, height: H } = this.canvas;
    const c = this.camera;
    const q = new URLSearchParams({
      size: moving ? `${Math.max(16, W >> 1)}x${Math.max(16, H >> 1)}` : `${W}x${H}`,
      camera: [c.azimuth, c.elevation, c.distance].map((v) => +v.toFixed(3)).join(','),
      fov: String(c.fov),
      mode: $('#v3-mode').value,
      quality: moving ? '4' : '1',
      shading: $('#v3-shading').checked ? '1' : '0',
      frame: $('#v3-frame').checked ? '1' : '0',
      tf: JSON.stringify(this.app.transfer.toJSON()),
    });
    if (q.get('mode') === 'iso') q.set('iso', $('#v3-iso').value);
    if ($('#v3-cut').checked) {
      q.set('cut', ['inline', 'crossline', 'time'].map((a) => `${a}:${this.app.views[a].position()}`).join(';'));
    }
    return q;
  }

  /// Asks for the picture of the current view. One request is in flight at a time: a view
  /// asked for meanwhile is sent when it returns (the latest wins), so that while the camera
  /// moves the server draws every other frame rather than one it would throw away.
  draw(moving = false) {
    if (!this.app.info) return;
    this.want = moving && this.want !== 'final' ? 'moving' : 'final';
    this.complete = false;
    if (!this.inflight) this.issue();
  }

  issue() {
    const moving = this.want === 'moving';
    this.want = null;
    const ctl = new AbortController();
    this.inflight = ctl;
    const url = `${this.app.base()}/render?${this.query(moving)}`;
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
      if (this.want) this.issue();
      else this.complete = !moving;
    });
  }

  /// A quick frame now, the full one once the camera has been still for 150 ms.
  moved() {
    this.draw(true);
    clearTimeout(this.settle);
    this.settle = setTimeout(() => this.draw(false), 150);
  }

  wire() {
    const c = this.canvas;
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
    for (const id of ['#v3-mode', '#v3-iso', '#v3-shading', '#v3-cut', '#v3-frame']) {
      $(id).addEventListener('change', () => {
        $('#v3-iso').hidden = $('#v3-mode').value !== 'iso';
        this.draw();
      });
    }
  }
}
