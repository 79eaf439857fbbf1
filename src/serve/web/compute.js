// The visibility-mapping painter and the occlusion job (thesis §7.3): a mapping drawn over the
// amplitude histogram (normalised as the occlusion normalises it, by the 0.1 / 99.9
// percentiles), or one of the mapping families, or "auto" (the server runs select-mapping);
// "Compute" starts `seisocc occlusion` in the server with it, its progress streamed as
// server-sent events, cancellable; when it ends the page reloads the store and its spectrum.

import { json } from './api.js';
import { CurveEditor } from './curves.js';
import { COLORMAPS, byte } from './colormaps.js';

const $ = (s) => document.querySelector(s);

/// Display curves of the mapping families, for specs `family:args`.
function familyCurve(spec, median) {
  const [name, args] = spec.split(':');
  const v = (args || '').split(',').map(Number);
  switch (name) {
    case 'linear': return [[0, 0], [1, 1]];
    case 'truncated': return [[0, 0], [v[0], 0], [v[0], v[0]], [v[1], v[1]], [v[1], 0], [1, 0]];
    case 'seismic-ramp': {
      const [c, s, m = median] = v;
      const pts = [];
      for (let i = 0; i <= 64; i++) {
        const x = i / 64;
        pts.push([x, Math.min(1, Math.max(0, (Math.abs(x - m) - c) / (s - c)))]);
      }
      return pts;
    }
    default: return null;
  }
}

export class Compute {
  constructor(app) {
    this.app = app;
    this.job = null;
    this.events = null;
    this.painter = new CurveEditor($('#mapping'), [[0, 0], [1, 1]], () => this.describe());
    $('#map-family').addEventListener('change', () => this.family());
    $('#map-args').addEventListener('change', () => this.family());
    $('#occ-compute').addEventListener('click', () => this.start().catch((e) => this.say(e.message)));
    $('#occ-cancel').addEventListener('click', () => this.cancel());
  }

  say(text) { $('#occ-status').textContent = text; }

  /// The mapping spec the job is sent with.
  spec() {
    const family = $('#map-family').value;
    if (family === 'painted') {
      return `points:${this.painter.points.map(([x, y]) => `${+x.toFixed(4)},${+y.toFixed(4)}`).join(';')}`;
    }
    if (family === 'linear' || family === 'auto') return family;
    return `${family}:${$('#map-args').value}`;
  }

  describe() { $('#map-spec').textContent = this.spec(); }

  /// "auto": `select-mapping`'s ranking at the job's radius and level, each candidate with a
  /// thumbnail of its sampled spectrum; a click takes that mapping.
  async rank() {
    const level = +$('#occ-level').value;
    const radius = Math.max(1, Math.round(+$('#occ-radius').value / 2 ** level));
    const list = $('#map-ranking');
    list.hidden = false;
    list.textContent = 'ranking the mappings…';
    const sel = await json(`${this.app.base()}/mappings?radius=${radius}&level=${level}`);
    list.textContent = '';
    const n = sel.thumbnail_size;
    sel.ranking.forEach((r, k) => {
      const li = document.createElement('li');
      const c = document.createElement('canvas');
      c.width = c.height = n;
      c.style.width = c.style.height = `${2 * n}px`;
      const counts = sel.thumbnails[k], top = Math.log10(1 + Math.max(1, ...counts));
      const img = c.getContext('2d').createImageData(n, n);
      counts.forEach((v, i) => {
        const at = 4 * ((n - 1 - Math.floor(i / n)) * n + (i % n));
        const rgb = v ? COLORMAPS.viridis(Math.log10(1 + v) / top) : [0, 0, 0];
        img.data.set([...rgb.map(byte), 255], at);
      });
      c.getContext('2d').putImageData(img, 0, 0);
      li.append(c, `${r.mapping} (score ${r.score.toPrecision(3)})`);
      li.dataset.mapping = r.mapping;
      li.addEventListener('click', () => this.choose(r.mapping));
      list.appendChild(li);
    });
    this.ranking = sel;
    return sel;
  }

  /// Takes a mapping spec of a family into the painter's controls.
  choose(spec) {
    const [name, args] = spec.split(':');
    $('#map-family').value = name;
    if (args) $('#map-args').value = args;
    this.family();
  }

  family() {
    const family = $('#map-family').value;
    $('#map-ranking').hidden = family !== 'auto';
    if (family === 'auto') this.rank().catch((e) => this.say(`ranking: ${e.message}`));
    const args = { truncated: '0.3,0.7', 'seismic-ramp': '0.05,0.3' }[family];
    $('#map-args').hidden = !args;
    if (args && !$('#map-args').value.includes(',')) $('#map-args').value = args;
    this.painter.editable = family === 'painted';
    if (family !== 'painted' && family !== 'auto') {
      const curve = familyCurve(this.spec(), this.median ?? 0.5);
      if (curve) this.painter.set(curve);
    }
    this.painter.draw();
    this.describe();
  }

  /// The histogram under the painter, over the range the occlusion normalises by.
  async load() {
    const base = this.app.base();
    const levels = this.app.info.volumes.find((v) => v.name === 'amplitude')?.levels || [];
    fillLevels($('#occ-level'), levels);
    try {
      const p = await json(`${base}/percentiles/amplitude?p=0.1,50,99.9`);
      const [lo, mid, hi] = p.percentiles.map((x) => x.value);
      this.median = hi > lo ? (mid - lo) / (hi - lo) : 0.5;
      const level = this.app.summaryLevel(levels);
      this.painter.histogram = await json(`${base}/histogram/amplitude?bins=128&range=${lo},${hi}&level=${level}`);
    } catch (e) { this.say(`histogram: ${e.message}`); }
    this.family();
    const latest = await json(`${base}/jobs`).catch(() => ({}));
    if (latest.job && latest.job.state === 'running') this.follow(latest.job.job);
  }

  /// Starts the job: the server checks it (a bad field is named and marked here).
  async start() {
    for (const el of document.querySelectorAll('#compute [aria-invalid]')) el.removeAttribute('aria-invalid');
    const body = {
      radius: +$('#occ-radius').value,
      mask: $('#occ-mask').value,
      boundary: $('#occ-boundary').value,
      level: +$('#occ-level').value,
      mapping: this.spec(),
      name: $('#occ-name').value,
      overwrite: true,
    };
    // Edge-preserving (bilateral) occlusion when σr is given.
    const sigmaR = $('#occ-range-sigma').value.trim();
    if (sigmaR !== '') body.range_sigma = +sigmaR;
    const r = await fetch(`${this.app.base()}/occlusion`, {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
    });
    const reply = await r.json();
    if (!r.ok) {
      const field = { radius: '#occ-radius', mask: '#occ-mask', boundary: '#occ-boundary', level: '#occ-level', mapping: '#map-family', name: '#occ-name', 'range-sigma': '#occ-range-sigma' }[reply.field];
      if (field) $(field).setAttribute('aria-invalid', 'true');
      this.say(reply.error);
      this.app.error(`occlusion: ${reply.error}`);
      return reply;
    }
    this.follow(reply.job);
    return reply;
  }

  follow(id) {
    this.job = { id, state: 'running' };
    $('#occ-cancel').disabled = false;
    $('#occ-compute').disabled = true;
    this.say(`${id}: starting`);
    if (this.events) this.events.close();
    const events = new EventSource(`${this.app.base()}/jobs/${id}/events`);
    this.events = events;
    const show = (s) => {
      $('#occ-progress').max = Math.max(1, s.total);
      $('#occ-progress').value = s.done;
      const pct = s.total ? ((100 * s.done) / s.total).toFixed(0) : 0;
      this.say(`${s.job}: ${s.state} ${pct}% (${s.seconds.toFixed(1)} s)${s.error ? `: ${s.error}` : ''}`);
    };
    events.addEventListener('progress', (e) => show(JSON.parse(e.data)));
    events.addEventListener('end', async (e) => {
      events.close();
      const s = JSON.parse(e.data);
      show(s);
      this.job = s;
      $('#occ-cancel').disabled = true;
      $('#occ-compute').disabled = false;
      if (s.state === 'complete') await this.app.refresh();
      this.ended = (this.ended || 0) + 1;
    });
  }

  async cancel() {
    if (!this.job) return;
    await fetch(`${this.app.base()}/jobs/${this.job.id}`, { method: 'DELETE' });
  }
}

function fillLevels(select, levels) {
  select.innerHTML = '';
  levels.forEach((l, k) => {
    const o = document.createElement('option');
    o.value = k;
    o.textContent = `${k} (${l.shape.join('×')})`;
    select.appendChild(o);
  });
  // A preview by default: the finest level of at most 2^22 voxels.
  let k = 0;
  while (k + 1 < levels.length && levels[k].shape.reduce((a, b) => a * b, 1) > 2 ** 22) k++;
  select.value = k;
}
