// A piecewise-linear curve over normalised intensity, edited over the amplitude histogram: the
// visibility-mapping painter (thesis §7.3, Fig. 7.3) and the 1D opacity of the transfer
// function. Click adds a point, drag moves one, double-click deletes one; points stay sorted by
// intensity and inside [0, 1]², and the ends are kept (a curve has at least two points).

import { drawBars } from './panels.js';

const R = 5;

export class CurveEditor {
  /// `canvas`, the initial points [[x, y], …], and `changed(points)` called after each edit.
  constructor(canvas, points, changed) {
    this.canvas = canvas;
    this.points = points.map((p) => [...p]);
    this.changed = changed;
    this.histogram = null;
    this.editable = true;
    this.colours = null;
    let drag = -1;
    const at = (e) => {
      const { width: W, height: H } = canvas;
      const r = canvas.getBoundingClientRect();
      const x = ((e.clientX - r.left) / r.width) * W, y = ((e.clientY - r.top) / r.height) * H;
      return [Math.min(1, Math.max(0, x / W)), Math.min(1, Math.max(0, 1 - y / H))];
    };
    const near = (p) => {
      const { width: W, height: H } = canvas;
      return this.points.findIndex((q) => Math.hypot((q[0] - p[0]) * W, (q[1] - p[1]) * H) <= 2 * R);
    };
    canvas.addEventListener('mousedown', (e) => {
      if (!this.editable) return;
      const p = at(e);
      drag = near(p);
      if (drag < 0) {
        this.points.push(p);
        this.sort();
        drag = this.points.indexOf(p);
      }
      this.draw();
    });
    canvas.addEventListener('mousemove', (e) => {
      if (drag < 0) return;
      const p = at(e);
      const last = this.points.length - 1;
      // The ends stay at the ends; inner points stay between their neighbours.
      if (drag === 0) p[0] = Math.min(p[0], this.points[1]?.[0] ?? 1);
      else if (drag === last) p[0] = Math.max(p[0], this.points[last - 1][0]);
      else p[0] = Math.min(Math.max(p[0], this.points[drag - 1][0]), this.points[drag + 1][0]);
      this.points[drag] = p;
      this.draw();
    });
    const done = () => { if (drag >= 0) { drag = -1; this.changed(this.points); } };
    canvas.addEventListener('mouseup', done);
    canvas.addEventListener('mouseleave', done);
    canvas.addEventListener('dblclick', (e) => {
      if (!this.editable) return;
      const i = near(at(e));
      if (i > 0 && i < this.points.length - 1) {
        this.points.splice(i, 1);
        this.draw();
        this.changed(this.points);
      }
    });
  }

  sort() { this.points.sort((a, b) => a[0] - b[0]); }

  set(points) { this.points = points.map((p) => [...p]); this.sort(); this.draw(); }

  /// y at x, linear between the points, constant beyond the ends.
  value(x) {
    const p = this.points;
    if (x <= p[0][0]) return p[0][1];
    for (let i = 1; i < p.length; i++) {
      if (x <= p[i][0]) {
        const [a, b] = [p[i - 1], p[i]];
        return b[0] > a[0] ? a[1] + ((b[1] - a[1]) * (x - a[0])) / (b[0] - a[0]) : b[1];
      }
    }
    return p[p.length - 1][1];
  }

  draw() {
    const ctx = this.canvas.getContext('2d');
    const { width: W, height: H } = this.canvas;
    ctx.fillStyle = '#111';
    ctx.fillRect(0, 0, W, H);
    if (this.colours) {
      for (let x = 0; x < W; x++) {
        const c = this.colours(x / (W - 1));
        ctx.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
        ctx.fillRect(x, H - 6, 1, 6);
      }
    }
    const h = this.histogram;
    if (h) drawBars(ctx, h, 6, H - 8, '#456');
    ctx.strokeStyle = '#fc3';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    for (let x = 0; x <= W; x += 2) {
      const y = H - this.value(x / W) * H;
      if (x === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
    }
    ctx.stroke();
    if (!this.editable) return;
    ctx.fillStyle = '#fc3';
    for (const [x, y] of this.points) ctx.fillRect(x * W - R / 2 - 1, H - y * H - R / 2 - 1, R + 2, R + 2);
  }
}
