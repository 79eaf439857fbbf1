// The tiled views: slices (inline, crossline, time) and the section along a polyline.
//
// A view shows level-0 image coordinates (columns, rows) at `zoom` screen pixels per voxel
// around a centre (cx, cy). It draws at level L = floor(log2(1 / zoom)) (clamped to the
// volume's levels), requesting the tiles that cover the screen. Tiles of coarser levels that
// are already held are drawn first as stand-ins, finer ones over them as they arrive, so that
// no frame is blank; requests for tiles that left the screen are aborted.

import { tile as fetchTile } from './api.js';

const AXES = ['inline', 'crossline', 'time'];
// The voxel axes of an image's columns and rows (as the server cuts them).
const IMAGE_AXES = { inline: [1, 2], crossline: [0, 2], time: [0, 1] };

export class TiledView {
  constructor(app, canvas, name) {
    this.app = app;
    this.canvas = canvas;
    this.name = name;
    this.ctx = canvas.getContext('2d');
    this.zoom = 1;
    this.cx = 0;
    this.cy = 0;
    this.inflight = new Map(); // key → AbortController
    this.complete = false; // every tile of the current level on screen is drawn
    this.everComplete = false;
    this.blankFrames = 0;
    this.fitted = false;
  }

  /// The level the view draws at.
  level() {
    const n = this.app.levels().length;
    const l = Math.floor(Math.log2(1 / this.zoom) + 1e-9);
    return Math.max(0, Math.min(n - 1, l));
  }

  /// Screen pixel → level-0 image coordinates.
  toImage(px, py) {
    return [(px - this.canvas.width / 2) / this.zoom + this.cx, (py - this.canvas.height / 2) / this.zoom + this.cy];
  }

  /// Level-0 image coordinate → screen pixel (rounded, so tiles meet without seams).
  toScreen(x, y) {
    return [Math.round((x - this.cx) * this.zoom + this.canvas.width / 2),
      Math.round((y - this.cy) * this.zoom + this.canvas.height / 2)];
  }

  fit() {
    const [w, h] = this.imageSize(0) || [0, 0];
    if (!w || !h) return;
    this.zoom = Math.min(this.canvas.width / w, this.canvas.height / h);
    this.cx = w / 2;
    this.cy = h / 2;
    this.fitted = true;
  }

  /// Tiles of level `l` that cover the screen: [tx, ty] pairs.
  visible(l) {
    const size = this.app.tileSize;
    const [w, h] = this.imageSize(l) || [0, 0];
    if (!w || !h) return [];
    const s = 2 ** l;
    const [x0, y0] = this.toImage(0, 0);
    const [x1, y1] = this.toImage(this.canvas.width, this.canvas.height);
    const tx0 = Math.max(0, Math.floor(x0 / s / size)), ty0 = Math.max(0, Math.floor(y0 / s / size));
    const tx1 = Math.min(Math.ceil(w / size) - 1, Math.floor(x1 / s / size));
    const ty1 = Math.min(Math.ceil(h / size) - 1, Math.floor(y1 / s / size));
    const out = [];
    for (let ty = ty0; ty <= ty1; ty++) for (let tx = tx0; tx <= tx1; tx++) out.push([tx, ty]);
    return out;
  }

  /// Draws the tile held under `key` at level `l`, (tx, ty); whether it was held.
  drawTile(l, tx, ty, from) {
    const entry = this.app.tiles.get(this.key(l, tx, ty, from));
    if (!entry || !entry.tile) return false;
    this.drawOver(this.app.painted(entry), l, tx, ty, entry.tile);
    return true;
  }

  /// Draws `image` where tile (tx, ty) of level l (of `tile`'s size) lies on screen.
  drawOver(image, l, tx, ty, tile) {
    const size = this.app.tileSize, s = 2 ** l;
    const [sx, sy] = this.toScreen(tx * size * s, ty * size * s);
    const [ex, ey] = this.toScreen((tx * size + tile.width) * s, (ty * size + tile.height) * s);
    this.ctx.drawImage(image, sx, sy, ex - sx, ey - sy);
  }

  /// The stand-ins of tile (tx, ty) of level l, coarsest first: tiles of coarser levels, and
  /// (for a slice that moved) of the slice shown before, as [level, tx, ty, index0].
  standIns(l, tx, ty) {
    const out = [];
    for (let c = this.app.levels().length - 1; c >= l; c--) {
      const f = 2 ** (c - l);
      for (const from of [this.previous, undefined]) {
        if (c === l && from === undefined) continue;
        if (from === undefined || from !== this.shown()) out.push([c, Math.floor(tx / f), Math.floor(ty / f), from]);
      }
    }
    return out;
  }

  covered(l, tx, ty) {
    return this.standIns(l, tx, ty).some(([c, x, y, from]) => this.app.tiles.get(this.key(c, x, y, from))?.tile);
  }

  render() {
    const ctx = this.ctx;
    if (!this.fitted) this.fit();
    ctx.imageSmoothingEnabled = false;
    ctx.fillStyle = '#000';
    ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    const l = this.level();
    const want = this.visible(l);
    const wanted = new Set(want.map(([tx, ty]) => this.key(l, tx, ty)));
    if (this.highlighting()) for (const [tx, ty] of want) wanted.add(this.key(l, tx, ty, undefined, 'occlusion'));
    const top = this.app.levels().length - 1;
    for (const [tx, ty] of this.visible(top)) wanted.add(this.key(top, tx, ty));
    for (const [key, ctl] of this.inflight) {
      if (!wanted.has(key)) { ctl.abort(); this.inflight.delete(key); this.app.aborted++; }
    }
    // Coarser tiles reach past the image's edge (a level's last voxel covers up to 2^l):
    // drawing stays inside the image.
    const [bw, bh] = this.bounds(l) || [0, 0];
    const [x0, y0] = this.toScreen(0, 0), [x1, y1] = this.toScreen(bw, bh);
    ctx.save();
    ctx.beginPath();
    ctx.rect(x0, y0, x1 - x0, y1 - y0);
    ctx.clip();
    // Stand-ins first, coarsest first; the coarsest level (a few tiles) is always fetched, so
    // that zooming out or moving has one at hand.
    const drawn = new Set();
    for (const [tx, ty] of want) {
      for (const [c, x, y, from] of this.standIns(l, tx, ty)) {
        const k = this.key(c, x, y, from);
        if (!drawn.has(k) && this.drawTile(c, x, y, from)) drawn.add(k);
      }
    }
    for (const [tx, ty] of this.visible(top)) {
      if (!this.app.tiles.get(this.key(top, tx, ty))) this.request(top, tx, ty);
    }
    let missing = 0, blank = 0;
    for (const [tx, ty] of want) {
      if (!this.drawTile(l, tx, ty)) {
        missing++;
        if (!this.covered(l, tx, ty)) blank++;
        this.request(l, tx, ty);
      }
    }
    ctx.restore();
    if (blank && this.everComplete) this.blankFrames++;
    this.complete = missing === 0 && want.length > 0;
    if (this.complete) { this.everComplete = true; this.previous = this.shown(); }
    this.overlay();
  }

  request(l, tx, ty, array) {
    const key = this.key(l, tx, ty, undefined, array);
    if (this.inflight.has(key) || this.app.tiles.get(key)) return;
    const ctl = new AbortController();
    this.inflight.set(key, ctl);
    const url = this.tileUrl(l, tx, ty, array);
    if (!url) { this.inflight.delete(key); return; }
    fetchTile(url, ctl.signal).then((t) => {
      this.inflight.delete(key);
      this.learn(l, t);
      this.app.store(key, t, l);
      this.app.arrivals.push({ view: this.name, level: l, tx, ty, at: performance.now() });
      this.app.schedule();
    }).catch((e) => {
      this.inflight.delete(key);
      if (e.name !== 'AbortError') this.app.error(`${this.name}: ${e.message}`);
    });
  }

  /// The image's extent in level-0 coordinates, drawing at level l.
  bounds(l) { return this.imageSize(l); }

  learn() {}
  overlay() {}
  highlighting() { return false; }
  shown() { return undefined; }
}

/// A slice view: inline, crossline or time.
export class SliceView extends TiledView {
  constructor(app, canvas, axis) {
    super(app, canvas, axis);
    this.axis = axis;
    this.a = AXES.indexOf(axis);
    this.index0 = 0;
  }

  imageSize(l) {
    const shape = this.app.levels()[l]?.shape;
    if (!shape) return null;
    const [c, r] = IMAGE_AXES[this.axis];
    return [shape[c], shape[r]];
  }

  bounds() { return this.imageSize(0); }

  levelIndex(l, index0 = this.index0) {
    const shape = this.app.levels()[l].shape;
    return Math.min(index0 >> l, shape[this.a] - 1);
  }

  /// The key of a tile; `from` is another level-0 index (a stand-in of the slice shown before).
  key(l, tx, ty, from, array = this.app.array) {
    const index = from === undefined ? this.levelIndex(l) : this.levelIndex(l, from);
    return `${this.app.storeId}|${array}|${this.axis}|${l}|${index}|${tx}|${ty}`;
  }

  /// Forward highlight: while a polygon of the TF is hovered, the voxels it selects (their
  /// intensity and occlusion inside it) are marked in its colour over the amplitude.
  highlighting() {
    return !!this.app.highlighted && this.app.array !== 'occlusion' && this.app.hasOcclusion();
  }

  drawTile(l, tx, ty, from) {
    if (!super.drawTile(l, tx, ty, from)) return false;
    if (!this.highlighting()) return true;
    const occ = this.app.tiles.get(this.key(l, tx, ty, from, 'occlusion'));
    if (occ?.tile) {
      const entry = this.app.tiles.get(this.key(l, tx, ty, from));
      this.drawOver(this.app.selection(entry, occ.tile), l, tx, ty, entry.tile);
    } else if (from === undefined) {
      this.request(l, tx, ty, 'occlusion');
    }
    return true;
  }

  shown() { return this.index0; }

  position() {
    return this.app.axisValue(this.a, this.index0);
  }

  tileUrl(l, tx, ty, array = this.app.array) {
    const pos = this.app.axisValue(this.a, this.levelIndex(l) << l);
    return `${this.app.base()}/slice/${array}/${this.axis}/${pos}/${l}/${tx}/${ty}` +
      `?format=u16&size=${this.app.tileSize}&v=${this.app.info.version}`;
  }

  /// The survey point (inline, crossline, time) under screen pixel (px, py).
  voxelAt(px, py) {
    const [x, y] = this.toImage(px, py);
    const [c, r] = IMAGE_AXES[this.axis];
    const idx = [0, 0, 0];
    idx[this.a] = this.index0;
    idx[c] = Math.floor(x);
    idx[r] = Math.floor(y);
    const shape = this.app.levels()[0].shape;
    if (idx.some((v, k) => v < 0 || v >= shape[k])) return null;
    return idx.map((v, k) => this.app.axisValue(k, v));
  }

  overlay() {
    const ctx = this.ctx;
    const [c, r] = IMAGE_AXES[this.axis];
    if (this.app.showLines) {
      ctx.strokeStyle = 'rgba(255, 210, 0, 0.8)';
      ctx.lineWidth = 1;
      for (const [k, horizontal] of [[c, false], [r, true]]) {
        const other = this.app.views[AXES[k]];
        const [sx, sy] = this.toScreen(other.index0 + 0.5, other.index0 + 0.5);
        ctx.beginPath();
        if (horizontal) { ctx.moveTo(0, sy + 0.5); ctx.lineTo(this.canvas.width, sy + 0.5); }
        else { ctx.moveTo(sx + 0.5, 0); ctx.lineTo(sx + 0.5, this.canvas.height); }
        ctx.stroke();
      }
    }
    // Picks on this slice, and the polyline on the time slice.
    ctx.fillStyle = '#0f0';
    for (const p of this.app.picks) {
      if (p.index[this.a] !== this.index0) continue;
      const [sx, sy] = this.toScreen(p.index[c] + 0.5, p.index[r] + 0.5);
      ctx.fillRect(sx - 3, sy - 3, 7, 7);
    }
    if (this.axis === 'time' && this.app.polyline.length) {
      ctx.strokeStyle = '#f0f';
      ctx.beginPath();
      this.app.polyline.forEach(([il, xl], i) => {
        const [sx, sy] = this.toScreen(this.app.axisIndex(0, il) + 0.5, this.app.axisIndex(1, xl) + 0.5);
        if (i) ctx.lineTo(sx, sy); else ctx.moveTo(sx, sy);
      });
      ctx.stroke();
    }
  }
}

/// The vertical section along the polyline drawn on the time slice.
export class SectionView extends TiledView {
  constructor(app, canvas) {
    super(app, canvas, 'section');
    this.sizes = new Map(); // level → [w, h]
    this.path = '';
  }

  setPath(points) {
    this.path = points.map((p) => p.join(',')).join(';');
    this.sizes.clear();
    this.fitted = false;
    this.zoom = 1 / 2 ** (this.app.levels().length - 1);
  }

  imageSize(l) {
    // Columns: traces of level l, each 2^l level-0 traces apart; rows: level-0 samples.
    const s = this.sizes.get(l);
    return s ? [s[0] * 2 ** l, this.app.levels()[0].shape[2]] : null;
  }

  visible(l) {
    if (!this.sizes.has(l)) return [[0, 0]];
    const size = this.app.tileSize;
    const [w, h] = this.sizes.get(l);
    const out = [];
    const s = 2 ** l;
    const [x0, y0] = this.toImage(0, 0);
    const [x1, y1] = this.toImage(this.canvas.width, this.canvas.height);
    for (let ty = Math.max(0, Math.floor(y0 / s / size)); ty <= Math.min(Math.ceil(h / size) - 1, Math.floor(y1 / s / size)); ty++) {
      for (let tx = Math.max(0, Math.floor(x0 / s / size)); tx <= Math.min(Math.ceil(w / size) - 1, Math.floor(x1 / s / size)); tx++) out.push([tx, ty]);
    }
    return out;
  }

  fit() {
    const l = [...this.sizes.keys()][0];
    if (l === undefined) return;
    const [w, h] = this.imageSize(l);
    this.zoom = Math.min(this.canvas.width / w, this.canvas.height / h);
    this.cx = w / 2;
    this.cy = h / 2;
    this.fitted = true;
  }

  learn(l, t) {
    if (!this.sizes.has(l)) {
      this.sizes.set(l, t.image);
      if (!this.fitted) this.fit();
    }
  }

  key(l, tx, ty) {
    return `${this.app.storeId}|${this.app.array}|section|${this.path}|${l}|${tx}|${ty}`;
  }

  tileUrl(l, tx, ty) {
    if (!this.path) return null;
    return `${this.app.base()}/section/${this.app.array}/${l}/${tx}/${ty}` +
      `?format=u16&size=${this.app.tileSize}&path=${encodeURIComponent(this.path)}&v=${this.app.info.version}`;
  }
}
