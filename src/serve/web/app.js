// The inspection page: three linked slices, the section along a polyline, the colour bar and
// clip, the amplitude histogram, the occlusion spectrum and the inverse pick (thesis §7.4).
// The view state lives in the URL's hash (a shareable link); `window.seisocc` exposes the
// state to scripts and tests (`ready` once the first complete frame and panels are drawn).

import { json } from './api.js';
import { COLORMAPS, painter } from './colormaps.js';
import { drawColorbar, drawHistogram, drawSpectrum } from './panels.js';
import { SectionView, SliceView } from './slices.js';
import { Compute } from './compute.js';
import { TransferEditor, inside } from './tf.js';
import { View3D } from './view3d.js';

const AXES = ['inline', 'crossline', 'time'];
const SPECTRUM_BINS = 128;
const MAX_TILES = 1200;
const $ = (s) => document.querySelector(s);

class App {
  constructor() {
    this.tiles = new Map();
    this.arrivals = [];
    this.errors = [];
    this.aborted = 0;
    this.bytes = 0;
    this.picks = [];
    this.polyline = [];
    this.drawing = false;
    this.showLines = true;
    this.paintVersion = 0;
    this.ready = false;
    this.histogram = null;
    this.spectrum = null;
    this.focus = 'inline';
    this.views = {};
    for (const fig of document.querySelectorAll('.view[data-axis]')) {
      const axis = fig.dataset.axis;
      const v = new SliceView(this, fig.querySelector('canvas'), axis);
      v.slider = fig.querySelector('input.pos');
      v.label = fig.querySelector('output');
      this.views[axis] = v;
    }
    this.section = new SectionView(this, $('#section canvas'));
  }

  base() { return `/api/stores/${encodeURIComponent(this.storeId)}`; }
  volume() { return this.info.volumes.find((v) => v.name === this.array); }
  levels() { return this.volume()?.levels || []; }
  axisValue(a, i) { const x = this.info.axes[a]; return x.first + x.step * i; }
  axisIndex(a, v) { const x = this.info.axes[a]; return Math.round((v - x.first) / x.step); }

  error(msg) {
    this.errors.push(msg);
    $('#status').textContent = msg;
  }

  store(key, tile, level) {
    this.tiles.set(key, { tile, level });
    this.bytes += tile.bytes;
    while (this.tiles.size > MAX_TILES) this.tiles.delete(this.tiles.keys().next().value);
  }

  /// The tile's image in the current colours (painted once per colour change).
  painted(entry) {
    if (entry.version !== this.paintVersion) {
      const t = entry.tile;
      const c = entry.canvas || new OffscreenCanvas(t.width, t.height);
      const img = new ImageData(t.width, t.height);
      for (let i = 0; i < t.values.length; i++) this.paint(t.values[i], img.data, 4 * i);
      c.getContext('2d').putImageData(img, 0, 0);
      entry.canvas = c;
      entry.version = this.paintVersion;
    }
    return entry.canvas;
  }

  recolour() {
    this.paint = painter(this.cmap, this.clip[0], this.clip[1], this.flip);
    this.paintVersion++;
    drawColorbar($('#colorbar'), this.cmap, this.flip);
    drawHistogram($('#histogram'), this.histogram, this.clip);
    this.schedule();
  }

  schedule() {
    if (this.pending) return;
    this.pending = requestAnimationFrame(() => { this.pending = 0; this.render(); });
  }

  render() {
    for (const axis of AXES) {
      const v = this.views[axis];
      v.render();
      v.label.textContent = `${v.position()} (level ${v.level()})`;
    }
    this.view3d?.followSlices();
    if (this.section.path) this.section.render();
    drawSpectrum($('#spectrum'), this.spectrum, this.picks);
    this.transfer?.draw($('#spectrum').getContext('2d'));
    const complete = AXES.every((a) => this.views[a].complete);
    if (complete && this.histogram && (this.spectrum || !this.hasOcclusion())) this.ready = true;
    this.writeHash();
  }

  /// The TF changed: the 3D view follows (one frame per animation frame at most).
  transferChanged() {
    if (this.view3d) this.view3d.complete = false;
    if (this.tfPending) return;
    this.tfPending = requestAnimationFrame(() => { this.tfPending = 0; this.view3d?.draw(); });
  }

  /// Reloads the store's summary after a job changed it: the new volumes, their spectrum,
  /// tiles and 3D view.
  async refresh() {
    this.info = await json(this.base());
    const names = this.info.volumes.map((v) => v.name);
    fill($('#array'), names, names.includes(this.array) ? this.array : 'amplitude');
    this.array = $('#array').value;
    this.tiles.clear();
    this.spectrum = null;
    await this.loadSpectrum();
    this.view3d?.draw();
    this.schedule();
  }

  /// The polygon whose voxels the slices highlight (null: none).
  highlight(polygon) {
    this.highlighted = polygon;
    this.schedule();
  }

  /// An amplitude tile's voxels that the highlighted polygon selects, with `occ` the occlusion
  /// tile of the same place: (intensity, occlusion) inside it, intensity normalised as the
  /// spectrum and the renderer normalise it (the occlusion's recorded range).
  selection(entry, occ) {
    const poly = this.highlighted;
    const sig = JSON.stringify(poly);
    if (entry.selection?.sig === sig && entry.selection.occ === occ) return entry.selection.canvas;
    const t = entry.tile;
    const [lo, hi] = this.info.volumes.find((v) => v.name === 'occlusion')?.occlusion?.range || [0, 1];
    const img = new ImageData(t.width, t.height);
    const [r, g, b] = poly.color.map((c) => Math.round(255 * c));
    for (let i = 0; i < t.values.length; i++) {
      const a = t.values[i], o = occ.values[i];
      if (!Number.isFinite(a) || !Number.isFinite(o)) continue;
      const s = hi > lo ? Math.min(1, Math.max(0, (a - lo) / (hi - lo))) : (a >= lo ? 1 : 0);
      if (inside(poly.points, s, o)) {
        img.data[4 * i] = r; img.data[4 * i + 1] = g; img.data[4 * i + 2] = b; img.data[4 * i + 3] = 255;
      }
    }
    const canvas = new OffscreenCanvas(t.width, t.height);
    canvas.getContext('2d').putImageData(img, 0, 0);
    entry.selection = { sig, occ, canvas };
    return canvas;
  }

  hasOcclusion() { return this.info.volumes.some((v) => v.occlusion && v.name === 'occlusion'); }

  /// Loads a store: its summary, the selects, the views, the panels.
  async load(id, state = {}) {
    this.storeId = id;
    this.info = await json(this.base());
    this.ready = false;
    const names = this.info.volumes.map((v) => v.name);
    this.array = names.includes(state.array) ? state.array : (names.includes('amplitude') ? 'amplitude' : names[0]);
    fill($('#array'), names, this.array);
    this.cmap = COLORMAPS[state.cmap] ? state.cmap : (this.volume().occlusion ? 'viridis' : 'seismic');
    $('#cmap').value = this.cmap;
    this.flip = state.flip === '1';
    $('#flip').checked = this.flip;
    this.picks = [];
    // The vertical view is named by the survey's domain: time (ms) or depth (m).
    const vertical = this.info.axes[2].name;
    $('.view[data-axis="time"] figcaption').firstChild.textContent = `${vertical[0].toUpperCase()}${vertical.slice(1)} `;
    for (const [a, axis] of AXES.entries()) {
      const v = this.views[axis];
      const n = this.info.axes[a].count;
      const want = state[axis] !== undefined ? this.axisIndex(a, +state[axis]) : Math.floor(n / 2);
      v.index0 = Math.max(0, Math.min(n - 1, want));
      v.slider.min = 0; v.slider.max = n - 1; v.slider.value = v.index0;
      v.fitted = false;
      v.everComplete = false;
      v.previous = undefined;
      if (state[`z${a}`]) {
        const [z, cx, cy] = state[`z${a}`].split(',').map(Number);
        Object.assign(v, { zoom: z, cx, cy, fitted: true });
      }
    }
    // Tiles are values, so they are fetched while the clip's percentiles are (coloured over the
    // volume's range until those arrive, which is almost always first).
    const s = this.volume().statistics || {};
    this.clip = [s.min ?? 0, s.max ?? 1];
    this.paint = painter(this.cmap, this.clip[0], this.clip[1], this.flip);
    this.schedule();
    await this.setClip(state.clip || (this.volume().occlusion ? 'v:0,1' : 'p:0.1,99.9'));
    this.loadHistogram();
    this.loadSpectrum();
    this.compute?.load();
    this.view3d?.draw();
    this.schedule();
  }

  async setClip(text) {
    const [mode, range] = text.split(':');
    const [a, b] = range.split(',').map(Number);
    this.clipText = text;
    $('#clipmode').value = mode;
    $('#cliplo').value = a; $('#cliphi').value = b;
    if (mode === 'p') {
      try {
        const p = await json(`${this.base()}/percentiles/${this.array}?p=${a},${b}`);
        this.clip = p.percentiles.map((x) => x.value);
      } catch (e) {
        const s = this.volume().statistics || {};
        this.clip = [s.min ?? 0, s.max ?? 1];
      }
    } else {
      this.clip = [a, b];
    }
    this.recolour();
  }

  /// The coarsest level at which a whole-survey count stays cheap (≤ 2^27 voxels).
  summaryLevel(levels) {
    let l = 0;
    while (l + 1 < levels.length && levels[l].shape.reduce((x, y) => x * y, 1) > 2 ** 27) l++;
    return l;
  }

  async loadHistogram() {
    const level = this.summaryLevel(this.levels());
    try {
      this.histogram = await json(`${this.base()}/histogram/${this.array}?bins=256&level=${level}`);
    } catch (e) { this.error(`histogram: ${e.message}`); }
    drawHistogram($('#histogram'), this.histogram, this.clip);
    this.schedule();
  }

  async loadSpectrum() {
    if (!this.hasOcclusion()) { this.spectrum = null; return; }
    let region = '';
    if ($('#spectrum-scope').value === 'slice') {
      const v = this.views[this.focus];
      const p = v.position();
      region = [0, 1, 2].map((a) => (a === v.a ? `${p}:${p}` : '')).join(',');
    }
    try {
      this.spectrum = await json(`${this.base()}/spectrum?bins=${SPECTRUM_BINS}&region=${encodeURIComponent(region)}`);
    } catch (e) { this.error(`spectrum: ${e.message}`); }
    this.schedule();
  }

  /// Picks the voxel at a survey point; `add` keeps the earlier picks.
  async pick(at, add) {
    const [il, xl, t] = at;
    const p = await json(`${this.base()}/voxel?inline=${il}&crossline=${xl}&time=${t}&bins=${SPECTRUM_BINS}`);
    this.picks = add ? [...this.picks, p] : [p];
    const list = $('#picks');
    list.innerHTML = '';
    for (const q of this.picks) {
      const li = document.createElement('li');
      const vals = Object.entries(q.values).map(([k, v]) => `${k} ${v === null ? '—' : (+v).toPrecision(5)}`).join(', ');
      const bin = q.bin ? ` → bin (${q.bin.intensity_bin}, ${q.bin.occlusion_bin})` : '';
      li.textContent = `IL ${q.inline} XL ${q.crossline} T ${q.time}: ${vals}${bin}`;
      list.appendChild(li);
    }
    this.schedule();
    return p;
  }

  setPosition(axis, index) {
    const v = this.views[axis];
    const n = this.info.axes[v.a].count;
    v.index0 = Math.max(0, Math.min(n - 1, index));
    v.slider.value = v.index0;
    if ($('#spectrum-scope').value === 'slice' && this.focus === axis) this.loadSpectrum();
    if ($('#v3-cut').checked) this.view3d?.moved();
    this.schedule();
  }

  writeHash() {
    const s = new URLSearchParams({ store: this.storeId, array: this.array, cmap: this.cmap, clip: this.clipText, flip: this.flip ? '1' : '0' });
    for (const [a, axis] of AXES.entries()) {
      const v = this.views[axis];
      s.set(axis, v.position());
      s.set(`z${a}`, [v.zoom, v.cx, v.cy].map((x) => +x.toPrecision(6)).join(','));
    }
    const hash = `#${s}`;
    if (location.hash !== hash) history.replaceState(null, '', hash);
  }

  showSection(points) {
    this.polyline = points;
    $('#section').hidden = points.length < 2;
    if (points.length >= 2) this.section.setPath(points);
    this.schedule();
  }
}

function fill(select, values, chosen) {
  select.innerHTML = '';
  for (const v of values) {
    const o = document.createElement('option');
    o.value = v; o.textContent = v;
    select.appendChild(o);
  }
  select.value = chosen;
}

function wire(app) {
  for (const axis of AXES) {
    const v = app.views[axis];
    const c = v.canvas;
    let drag = null;
    c.addEventListener('mousedown', (e) => { drag = { x: e.offsetX, y: e.offsetY, cx: v.cx, cy: v.cy, moved: false }; app.focus = axis; });
    c.addEventListener('mousemove', (e) => {
      if (!drag) return;
      const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
      if (drag.moved) { v.cx = drag.cx - dx / v.zoom; v.cy = drag.cy - dy / v.zoom; app.schedule(); }
    });
    c.addEventListener('mouseup', (e) => {
      const d = drag; drag = null;
      if (!d || d.moved) return;
      const at = v.voxelAt(e.offsetX, e.offsetY);
      if (!at) return;
      if (app.drawing && axis === 'time') {
        app.showSection([...app.polyline, [at[0], at[1]]]);
      } else {
        app.pick(at, e.shiftKey).catch((err) => app.error(`pick: ${err.message}`));
      }
    });
    c.addEventListener('dblclick', () => { app.drawing = false; $('#section-draw').textContent = 'Draw section'; });
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      const f = e.deltaY < 0 ? 1.25 : 0.8;
      const [x, y] = v.toImage(e.offsetX, e.offsetY);
      v.zoom *= f;
      v.cx = x - (x - v.cx) / f;
      v.cy = y - (y - v.cy) / f;
      app.schedule();
    }, { passive: false });
    c.addEventListener('keydown', (e) => {
      const step = { ArrowUp: 1, ArrowRight: 1, ArrowDown: -1, ArrowLeft: -1, PageUp: 10, PageDown: -10 }[e.key];
      if (step) { e.preventDefault(); app.setPosition(axis, v.index0 + step); }
      if (e.key === 'Enter' || e.key === 'Escape') { app.drawing = false; $('#section-draw').textContent = 'Draw section'; }
    });
    v.slider.addEventListener('input', () => app.setPosition(axis, +v.slider.value));
  }
  $('#store').addEventListener('change', (e) => app.load(e.target.value));
  $('#array').addEventListener('change', async (e) => {
    app.array = e.target.value;
    const occ = !!app.volume().occlusion;
    app.cmap = occ ? 'viridis' : app.cmap;
    $('#cmap').value = app.cmap;
    await app.setClip(occ ? 'v:0,1' : 'p:0.1,99.9');
    app.loadHistogram();
  });
  $('#cmap').addEventListener('change', (e) => { app.cmap = e.target.value; app.recolour(); });
  $('#flip').addEventListener('change', (e) => { app.flip = e.target.checked; app.recolour(); });
  const clip = () => app.setClip(`${$('#clipmode').value}:${$('#cliplo').value},${$('#cliphi').value}`);
  for (const s of ['#clipmode', '#cliplo', '#cliphi']) $(s).addEventListener('change', clip);
  $('#spectrum-scope').addEventListener('change', () => app.loadSpectrum());
  $('#section-draw').addEventListener('click', () => {
    app.drawing = !app.drawing;
    if (app.drawing) app.showSection([]);
    $('#section-draw').textContent = app.drawing ? 'Finish section' : 'Draw section';
  });
}

async function main() {
  const app = new App();
  window.seisocc = app;
  app.transfer = new TransferEditor(app);
  app.compute = new Compute(app);
  app.view3d = new View3D(app);
  fill($('#cmap'), Object.keys(COLORMAPS), 'seismic');
  wire(app);
  const state = Object.fromEntries(new URLSearchParams(location.hash.slice(1)));
  const { stores, tile } = await json('/api/stores');
  app.tileSize = tile;
  fill($('#store'), stores.map((s) => s.id), state.store);
  const id = stores.some((s) => s.id === state.store) ? state.store : stores[0].id;
  $('#store').value = id;
  await app.load(id, state);
}

main().catch((e) => {
  const s = document.querySelector('#status');
  if (s) s.textContent = `error: ${e.message}`;
  if (window.seisocc) window.seisocc.errors.push(e.message);
});
