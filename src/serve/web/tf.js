// The transfer function in the page (thesis Fig. 7.4): selection polygons drawn on the occlusion
// spectrum, a colour map and the 1D opacity over the amplitude histogram, as the JSON that
// `seisocc render --tf` reads (src/render/tf.rs: same schema; a loaded file is checked by the
// server, which refuses it with the renderer's own message). On the spectrum: "New polygon",
// then click its vertices and double-click (or Enter) to close it; drag a vertex or a polygon;
// double-click an edge to add a vertex, a vertex to delete it; Delete removes the selected
// polygon. A polygon can also be proposed from the picks: the convex hull of their spectrum
// points, dilated by a number of bins. Hovering a polygon highlights on the slices the voxels
// it selects.

import { json } from './api.js';
import { COLORMAPS, byte } from './colormaps.js';
import { CurveEditor } from './curves.js';

const $ = (s) => document.querySelector(s);
const NEAR = 6;

/// The convex hull (counter-clockwise, Andrew's monotone chain) of points [[x, y], …].
export function convexHull(points) {
  const p = [...new Map(points.map((q) => [`${q[0]},${q[1]}`, q])).values()]
    .sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (p.length < 3) return p;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const half = (pts) => {
    const h = [];
    for (const q of pts) {
      while (h.length >= 2 && cross(h[h.length - 2], h[h.length - 1], q) <= 0) h.pop();
      h.push(q);
    }
    h.pop();
    return h;
  };
  return [...half(p), ...half([...p].reverse())];
}

/// The hull of points dilated by `d` (an octagon around each point), clamped to [0, 1]².
export function dilatedHull(points, d) {
  const r = Math.max(d, 1e-3);
  const k = r * Math.SQRT1_2;
  const around = points.flatMap(([x, y]) => [[x + r, y], [x - r, y], [x, y + r], [x, y - r],
    [x + k, y + k], [x - k, y + k], [x + k, y - k], [x - k, y - k]]);
  return convexHull(around.map(([x, y]) => [Math.min(1, Math.max(0, x)), Math.min(1, Math.max(0, y))]));
}

export function inside(poly, x, y) {
  let c = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) c = !c;
  }
  return c;
}

const hex = (c) => `#${c.map((v) => byte(v).toString(16).padStart(2, '0')).join('')}`;
const unhex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16) / 255);

export class TransferEditor {
  constructor(app) {
    this.app = app;
    this.canvas = $('#spectrum');
    this.colormap = 'seismic';
    this.polygons = [];
    this.selected = -1;
    this.drawing = null;
    this.hover = -1;
    this.opacity = new CurveEditor($('#tf1d'), [[0, 0.3], [0.3, 0], [0.7, 0], [1, 0.3]], () => this.changed());
    this.opacity.colours = (t) => COLORMAPS[this.colormap](t).map(byte);
    this.wire();
  }

  /// The TF as `seisocc render --tf` reads it.
  toJSON() {
    const r = (v) => +v.toFixed(5);
    const tf = { colormap: this.colormap, opacity: this.opacity.points.map(([x, a]) => [r(x), r(a)]) };
    if (this.polygons.length) {
      tf.polygons = this.polygons.map((p) => ({ points: p.points.map(([x, y]) => [r(x), r(y)]), color: p.color.map(r), opacity: r(p.opacity) }));
    }
    return tf;
  }

  /// Takes a TF that the server has checked.
  apply(tf) {
    this.colormap = tf.colormap || 'seismic';
    $('#tf-cmap').value = this.colormap;
    if (tf.opacity) this.opacity.set(tf.opacity);
    this.polygons = (tf.polygons || []).map((p) => ({ points: p.points.map((q) => [...q]), color: [...(p.color || [1, 1, 1])], opacity: p.opacity ?? 1 }));
    this.selected = -1;
    this.changed();
  }

  /// Checks JSON text with the server's parser: the TF, or the renderer's message.
  async load(text) {
    const r = await fetch(`/api/transfer-function?tf=${encodeURIComponent(text)}`);
    const body = await r.json();
    if (!r.ok) throw new Error(body.error);
    this.apply(body);
    return body;
  }

  addPolygon(points, color = [1, 0.5, 0], opacity = 0.8) {
    this.polygons.push({ points, color, opacity });
    this.selected = this.polygons.length - 1;
    this.changed();
  }

  /// The picks' spectrum points as a new polygon (their hull, dilated by `bins` bins).
  fromPicks(bins) {
    const pts = this.app.picks.filter((p) => p.bin).map((p) => [(p.bin.intensity_bin + 0.5) / p.bin.bins, (p.bin.occlusion_bin + 0.5) / p.bin.bins]);
    if (!pts.length) throw new Error('pick voxels first (click a slice; shift-click adds)');
    const n = this.app.picks.find((p) => p.bin).bin.bins;
    this.addPolygon(dilatedHull(pts, (bins + 0.5) / n), [0.2, 0.9, 0.4], 0.8);
  }

  changed() {
    this.opacity.draw();
    const p = this.polygons[this.selected];
    $('#tf-color').value = p ? hex(p.color) : '#ffffff';
    $('#tf-alpha').value = p ? p.opacity : 0;
    $('#tf-color').disabled = $('#tf-alpha').disabled = !p;
    this.app.schedule();
    this.app.transferChanged();
  }

  /// The polygons over the spectrum (drawn after it).
  draw(ctx) {
    const { width: W, height: H } = this.canvas;
    const xy = ([x, y]) => [x * W, H - y * H];
    const path = (pts, close) => {
      ctx.beginPath();
      pts.forEach((q, i) => (i ? ctx.lineTo(...xy(q)) : ctx.moveTo(...xy(q))));
      if (close) ctx.closePath();
    };
    this.polygons.forEach((p, i) => {
      const [r, g, b] = p.color.map(byte);
      path(p.points, true);
      ctx.fillStyle = `rgba(${r},${g},${b},${i === this.hover ? 0.45 : 0.2})`;
      ctx.fill();
      ctx.strokeStyle = `rgb(${r},${g},${b})`;
      ctx.lineWidth = i === this.selected ? 2 : 1;
      ctx.stroke();
      if (i === this.selected) {
        ctx.fillStyle = '#fff';
        for (const q of p.points) { const [x, y] = xy(q); ctx.fillRect(x - 3, y - 3, 6, 6); }
      }
    });
    if (this.drawing) {
      path(this.drawing, false);
      ctx.strokeStyle = '#fff';
      ctx.setLineDash([4, 3]);
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  at(e) {
    const r = this.canvas.getBoundingClientRect();
    return [Math.min(1, Math.max(0, (e.clientX - r.left) / r.width)), Math.min(1, Math.max(0, 1 - (e.clientY - r.top) / r.height))];
  }

  /// [polygon, vertex] within NEAR pixels of p, the selected polygon first.
  vertexNear(p) {
    const { width: W, height: H } = this.canvas;
    const order = [this.selected, ...this.polygons.keys()].filter((i) => i >= 0);
    for (const i of order) {
      const j = this.polygons[i].points.findIndex((q) => Math.hypot((q[0] - p[0]) * W, (q[1] - p[1]) * H) <= NEAR);
      if (j >= 0) return [i, j];
    }
    return null;
  }

  polygonAt(p) {
    for (let i = this.polygons.length - 1; i >= 0; i--) if (inside(this.polygons[i].points, p[0], p[1])) return i;
    return -1;
  }

  close() {
    if (this.drawing && this.drawing.length >= 3) this.addPolygon(this.drawing);
    this.drawing = null;
    $('#tf-new').textContent = 'New polygon';
    this.app.schedule();
  }

  wire() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener('mousedown', (e) => {
      const p = this.at(e);
      if (this.drawing) { this.drawing.push(p); this.app.schedule(); return; }
      const v = this.vertexNear(p);
      if (v) { this.selected = v[0]; drag = { vertex: v, from: p }; }
      else {
        this.selected = this.polygonAt(p);
        drag = this.selected >= 0 ? { polygon: this.selected, from: p, points: this.polygons[this.selected].points.map((q) => [...q]) } : null;
      }
      this.changed();
    });
    c.addEventListener('mousemove', (e) => {
      const p = this.at(e);
      if (!drag) {
        const h = this.drawing ? -1 : this.polygonAt(p);
        if (h !== this.hover) { this.hover = h; this.app.highlight(h >= 0 ? this.polygons[h] : null); }
        return;
      }
      drag.moved = true;
      if (drag.vertex) {
        const [i, j] = drag.vertex;
        this.polygons[i].points[j] = p;
      } else {
        const [dx, dy] = [p[0] - drag.from[0], p[1] - drag.from[1]];
        this.polygons[drag.polygon].points = drag.points.map(([x, y]) => [x + dx, y + dy]);
      }
      this.app.schedule();
    });
    c.addEventListener('mouseup', () => { if (drag?.moved) this.changed(); drag = null; });
    c.addEventListener('mouseleave', () => { if (this.hover >= 0) { this.hover = -1; this.app.highlight(null); } });
    c.addEventListener('dblclick', (e) => {
      if (this.drawing) { this.drawing.pop(); this.close(); return; }
      const p = this.at(e);
      const v = this.vertexNear(p);
      if (v) {
        const poly = this.polygons[v[0]];
        if (poly.points.length > 3) { poly.points.splice(v[1], 1); this.changed(); }
        return;
      }
      const poly = this.polygons[this.selected];
      if (!poly) return;
      // The edge nearest the click gets a vertex there.
      let best = [Infinity, 0];
      poly.points.forEach((a, i) => {
        const b = poly.points[(i + 1) % poly.points.length];
        const [dx, dy] = [b[0] - a[0], b[1] - a[1]];
        const t = Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy || 1)));
        const d = Math.hypot(a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
        if (d < best[0]) best = [d, i + 1];
      });
      poly.points.splice(best[1], 0, p);
      this.changed();
    });
    c.addEventListener('keydown', (e) => {
      if (e.key === 'Enter') this.close();
      if (e.key === 'Escape') { this.drawing = null; this.close(); }
      if ((e.key === 'Delete' || e.key === 'Backspace') && this.selected >= 0) {
        this.polygons.splice(this.selected, 1);
        this.selected = -1;
        this.changed();
      }
    });
    $('#tf-new').addEventListener('click', () => {
      if (this.drawing) { this.close(); return; }
      this.drawing = [];
      $('#tf-new').textContent = 'Close polygon';
      c.focus();
    });
    $('#tf-color').addEventListener('input', (e) => { const p = this.polygons[this.selected]; if (p) { p.color = unhex(e.target.value); this.changed(); } });
    $('#tf-alpha').addEventListener('input', (e) => { const p = this.polygons[this.selected]; if (p) { p.opacity = +e.target.value; this.changed(); } });
    $('#tf-cmap').addEventListener('change', (e) => { this.colormap = e.target.value; this.changed(); });
    $('#tf-hull').addEventListener('click', () => { try { this.fromPicks(+$('#tf-dilate').value); } catch (err) { this.app.error(err.message); } });
    $('#tf-save').addEventListener('click', () => {
      const a = document.createElement('a');
      a.href = URL.createObjectURL(new Blob([JSON.stringify(this.toJSON(), null, 1)], { type: 'application/json' }));
      a.download = 'tf.json';
      a.click();
      URL.revokeObjectURL(a.href);
    });
    $('#tf-load').addEventListener('change', async (e) => {
      const file = e.target.files[0];
      if (!file) return;
      try { await this.load(await file.text()); } catch (err) { this.app.error(`${file.name}: ${err.message}`); }
      e.target.value = '';
    });
  }
}

