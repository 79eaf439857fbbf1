// The page's own raycaster (WebGL2): `shaders/raycast.frag.glsl` over a brick pool streamed
// from the server, drawing what `/api/…/render` draws for the same view (the shader and the
// frame's setup, scene3d.js, are twins of the server's renderer).
//
// A view is drawn in two steps. First an interim frame, in one pass: the LOD cut is refined
// only where the finer bricks are resident, and a brick that is still missing reads as
// invalid, so the frame is complete at the levels the pool holds. While the camera moves that
// is all (at a coarser quality), and the bricks the view wants stream in behind it. Once the
// camera stops, the final frame: the cut the footprint asks for, ray-guided — each pass,
// every unfinished ray marches on from where it stopped, a ray that needs a missing brick
// suspends and reports where, the page streams in the bricks around that sample (evicting the
// least recently needed) and draws again until no ray waits. A pass covers a tile of pixels,
// halved while its rays want more bricks than the pool can take, so a pool far smaller than
// the survey completes the same picture.

import { json } from './api.js';
import { BINS, bake, brickFlags, brickRanges, flatten, project, setupFrame, unflatten } from './scene3d.js';
import { BrickStream, MISSING, Pool } from './pool.js';

const ROW = 2048;
const LOWEST = -3.0e38;
const NO_SIDE = 4;
const MAX_LEVELS = 16;
const MAX_PLANES = 8;
/// The fewest slots that let any ray take its next sample: the 6-voxel window of two volumes.
export const MIN_SLOTS = 16;

const VERTEX = `#version 300 es
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}`;

const PRESENT = `#version 300 es
precision highp float;
uniform sampler2D uState0;
uniform vec3 uBackground;
out vec4 colour;
void main() {
  vec4 c = texelFetch(uState0, ivec2(gl_FragCoord.xy), 0);
  colour = vec4(clamp(c.rgb + (1.0 - c.a) * uBackground, 0.0, 1.0), 1.0);
}`;

function compile(gl, vs, fs) {
  const p = gl.createProgram();
  for (const [type, text] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, text);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
    gl.attachShader(p, s);
  }
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`shader: ${gl.getProgramInfoLog(p)}`);
  const u = {};
  const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) {
    const name = gl.getActiveUniform(p, i).name.replace(/\[0\]$/, '');
    u[name] = gl.getUniformLocation(p, name);
  }
  return { p, u };
}

function texture2d(gl, format, width, height, filter = gl.NEAREST) {
  const t = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, t);
  gl.texStorage2D(gl.TEXTURE_2D, 1, format, width, height);
  for (const k of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, k, filter);
  return t;
}

/// Rows of a linear table of `count` entries `ROW` wide.
const rowsOf = (count) => Math.max(1, Math.ceil(count / ROW));

/// A tile [x0, y0, x1, y1) cut in two along its longer side, the second half first.
function halves([x0, y0, x1, y1]) {
  if (x1 - x0 >= y1 - y0) {
    const x = x0 + ((x1 - x0) >> 1);
    return [[x, y0, x1, y1], [x0, y0, x, y1]];
  }
  const y = y0 + ((y1 - y0) >> 1);
  return [[x0, y, x1, y1], [x0, y0, x1, y]];
}

export class ClientRenderer {
  /// Whether this browser can run it (WebGL2 with float render targets), and whether its
  /// WebGL is drawn in software (SwiftShader, llvmpipe: a CPU, slower than the server).
  static supported() {
    const gl = document.createElement('canvas').getContext('webgl2');
    if (!gl || !gl.getExtension('EXT_color_buffer_float')) return { ok: false, software: true };
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    return { ok: true, software: /swiftshader|llvmpipe|software|lavapipe/i.test(name), name };
  }

  /// Opens store `base` (`/api/stores/ID`): its scene and brick ranges; `budget`: pool bytes.
  static async open(base, budget) {
    const [scene, shader] = await Promise.all([
      json(`${base}/scene`),
      fetch('shaders/raycast.frag.glsl').then((r) => r.text()),
    ]);
    const ranges = [[], []];
    // Each brick's reach (what its samples read) where the store keeps it, else its own
    // statistics joined with its upper neighbours'.
    const stats = async (array, k) => {
      const reach = await fetch(`${base}/brick_reach/${array}/${k}`);
      if (reach.ok) return new Float32Array(await reach.arrayBuffer());
      const r = await fetch(`${base}/brick_stats/${array}/${k}`);
      if (!r.ok) throw new Error(`${array} level ${k}: ${(await r.json()).error}`);
      return brickRanges(new Float64Array(await r.arrayBuffer()), scene.levels[k].bricks);
    };
    const jobs = scene.levels.map(async (_, k) => { ranges[0][k] = await stats('amplitude', k); });
    if (scene.occlusion) {
      const [lo, hi] = scene.occlusion.levels;
      for (let k = lo; k <= hi; k++) jobs.push(stats(scene.occlusion.name, k).then((r) => { ranges[1][k] = r; }));
    }
    await Promise.all(jobs);
    return new ClientRenderer(base, scene, ranges, shader, budget);
  }

  constructor(base, scene, ranges, shader, budget) {
    this.base = base;
    this.scene = scene;
    this.ranges = ranges;
    this.canvas = document.createElement('canvas');
    const gl = this.canvas.getContext('webgl2', { antialias: false, preserveDrawingBuffer: true, premultipliedAlpha: false });
    if (!gl || !gl.getExtension('EXT_color_buffer_float')) throw new Error('this browser has no WebGL2 with float render targets');
    this.gl = gl;
    this.trace = compile(gl, VERTEX, shader);
    this.present = compile(gl, VERTEX, PRESENT);
    this.vao = gl.createVertexArray();
    // Page entries per volume: every brick of every level.
    this.offsets = [];
    let e = 0;
    for (const l of scene.levels) { this.offsets.push(e); e += l.bricks[0] * l.bricks[1] * l.bricks[2]; }
    this.entries = e;
    this.stream = new BrickStream();
    this.tick = 0;
    this.flagCache = new Map();
    this.tableCache = new Map();
    this.stats = { passes: 0, fetched: 0, wire: 0 };
    // Pixels per band of a pass (adapted to the GPU's speed).
    this.band = 16384;
    // Bricks travel as u16 over each array's range (an error of half a step, 1/131068 of the
    // range: far below a TF bin), a half or less of the stored f32; `stored` sends them as stored.
    this.format = 'u16';
    // The page table's texture (both volumes' entries, rows of ROW) and its padded copy.
    this.pageRows = new Uint32Array(ROW * rowsOf(2 * this.entries));
    this.pageTexture = texture2d(gl, gl.R32UI, ROW, this.pageRows.length / ROW);
    // A slot's edge: with the bricks' apron (their upper neighbours' first voxels, which the
    // server gives from the stored faces) one more than a brick, so a sample reads one slot.
    this.edge = scene.brick + (scene.apron ? 1 : 0);
    this.setBudget(budget);
  }

  /// A pool of `bytes` (slots of edge³ f32); what was resident is dropped.
  setBudget(bytes) {
    const gl = this.gl, b = this.edge;
    const perAxis = Math.max(1, Math.floor(gl.getParameter(gl.MAX_3D_TEXTURE_SIZE) / b));
    const wanted = Math.min(Math.floor(bytes / (4 * b ** 3)), 2 * this.entries, perAxis ** 3);
    if (wanted < MIN_SLOTS) {
      throw new Error(`a pool of ${bytes} bytes holds ${wanted} bricks of ${b}³ f32; at least ${MIN_SLOTS} are needed`);
    }
    const ax = Math.min(wanted, perAxis), ay = Math.min(Math.floor(wanted / ax), perAxis);
    const az = Math.min(Math.floor(wanted / (ax * ay)), perAxis);
    this.atlasN = [ax, ay, az];
    if (this.atlas) gl.deleteTexture(this.atlas);
    this.atlas = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_3D, this.atlas);
    gl.texStorage3D(gl.TEXTURE_3D, 1, gl.R32F, ax * b, ay * b, az * b);
    for (const k of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_3D, k, gl.NEAREST);
    this.pool = new Pool(ax * ay * az, 2 * this.entries);
    this.budget = bytes;
  }

  /// The state textures and framebuffers for a width × height image.
  targets(width, height) {
    if (this.size && this.size[0] === width && this.size[1] === height) return;
    const gl = this.gl;
    for (const set of this.sets || []) { set.tex.forEach((t) => gl.deleteTexture(t)); gl.deleteFramebuffer(set.fbo); }
    if (this.feedback) gl.deleteTexture(this.feedback);
    this.feedback = texture2d(gl, gl.RGBA32F, width, height);
    this.sets = [0, 1].map(() => {
      const tex = [0, 1, 2].map(() => texture2d(gl, gl.RGBA32F, width, height));
      const fbo = gl.createFramebuffer();
      gl.bindFramebuffer(gl.FRAMEBUFFER, fbo);
      [...tex, this.feedback].forEach((t, i) => gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0 + i, gl.TEXTURE_2D, t, 0));
      gl.drawBuffers([0, 1, 2, 3].map((i) => gl.COLOR_ATTACHMENT0 + i));
      if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error('WebGL2: the rays\' state cannot be drawn to');
      return { tex, fbo };
    });
    this.size = [width, height];
    this.canvas.width = width;
    this.canvas.height = height;
    this.readback = new Float32Array(4 * width * height);
    if (this.pbo) gl.deleteBuffer(this.pbo);
    this.pbo = gl.createBuffer();
    gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pbo);
    gl.bufferData(gl.PIXEL_PACK_BUFFER, this.readback.byteLength, gl.STREAM_READ);
    gl.bindBuffer(gl.PIXEL_PACK_BUFFER, null);
  }

  /// Every ray back at its start.
  resetRays() {
    const gl = this.gl;
    this.current = 0;
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.sets[0].fbo);
    gl.clearBufferfv(gl.COLOR, 0, [0, 0, 0, 0]);
    gl.clearBufferfv(gl.COLOR, 1, [-1, -1, LOWEST, 0]);
    gl.clearBufferfv(gl.COLOR, 2, [NO_SIDE, 0, 0, 0]);
    gl.clearBufferfv(gl.COLOR, 3, [-1, -1, -1, -1]);
  }

  tables(tf) {
    const key = JSON.stringify(tf);
    if (!this.tableCache.has(key)) {
      if (this.tableCache.size > 8) this.tableCache.clear();
      this.tableCache.set(key, bake(tf));
    }
    return this.tableCache.get(key);
  }

  /// Per brick of level k, the shader's flag and largest intensity under this view's TF.
  flags(view, tables, k, occlusion) {
    const key = `${JSON.stringify(view.tf)}|${view.mode}|${view.iso}|${occlusion}|${k}`;
    if (!this.flagCache.has(key)) {
      if (this.flagCache.size > 64) this.flagCache.clear();
      this.flagCache.set(key, brickFlags(this.scene, tables, view, this.ranges[0][k], occlusion ? this.ranges[1][k] : null));
    }
    return this.flagCache.get(key);
  }

  /// Page entry of brick b of level k of volume vol.
  entry(vol, k, b) {
    return vol * this.entries + this.offsets[k] + flatten(b, this.scene.levels[k].bricks);
  }

  /// The bricks of level k the 6-voxel window around level voxel u reaches, per volume.
  window(k, u, volumes) {
    const { shape, bricks } = this.scene.levels[k];
    const b = this.scene.brick;
    const r = [0, 1, 2].map((a) => {
      const x = Math.floor(Math.min(Math.max(u[a], 0), shape[a] - 1));
      return [Math.floor(Math.max(x - 2, 0) / b), Math.min(Math.floor(Math.min(x + 3, shape[a] - 1) / b), bricks[a] - 1)];
    });
    const out = [];
    for (let i = r[0][0]; i <= r[0][1]; i++) for (let j = r[1][0]; j <= r[1][1]; j++) for (let l = r[2][0]; l <= r[2][1]; l++) {
      for (let v = 0; v < volumes; v++) out.push(this.entry(v, k, [i, j, l]));
    }
    return out;
  }

  /// Fetches the placed bricks and writes them into their slots.
  async load(placed) {
    const gl = this.gl, b = this.edge, apron = b > this.scene.brick ? '&apron=1' : '';
    const names = ['amplitude', this.scene.occlusion?.name];
    await Promise.all(placed.map(async ([entry, slot]) => {
      const vol = Math.floor(entry / this.entries);
      const at = entry % this.entries;
      let k = this.offsets.length - 1;
      while (this.offsets[k] > at) k--;
      const [i, j, l] = unflatten(at - this.offsets[k], this.scene.levels[k].bricks);
      const values = await this.stream.get(`${this.base}/brick/${names[vol]}/${k}/${i}/${j}/${l}?format=${this.format}${apron}`, b ** 3);
      // Still this brick's slot (a newer round, or a new pool, may have taken it meanwhile).
      if (this.pool.page[entry] !== slot) return;
      if (values === null) { this.pool.setEmpty(entry, slot); return; }
      const [ax, ay] = this.atlasN;
      gl.bindTexture(gl.TEXTURE_3D, this.atlas);
      gl.texSubImage3D(gl.TEXTURE_3D, 0, (slot % ax) * b, (Math.floor(slot / ax) % ay) * b, Math.floor(slot / (ax * ay)) * b,
        b, b, b, gl.RED, gl.FLOAT, values);
    }));
  }

  /// The frame's uniforms and lookup textures for `setup` (a frame of `view`).
  bind(setup, view, tables, volumes, interim) {
    const gl = this.gl, { p, u } = this.trace, s = this.scene, f = setup.frame;
    if (setup.levels.length > MAX_LEVELS) throw new Error(`the view draws ${setup.levels.length} levels; at most ${MAX_LEVELS}`);
    if ((view.planes || []).length > MAX_PLANES) throw new Error(`at most ${MAX_PLANES} cutting planes`);
    gl.useProgram(p);
    const rows = tables.rows;
    // Tables: per level drawn its rows, then the colour map.
    const tab = new Float32Array((setup.levels.length * rows + 1) * BINS * 4);
    setup.levels.forEach((l, i) => tab.set(l.rgba, i * rows * BINS * 4));
    tab.set(tables.colours, setup.levels.length * rows * BINS * 4);
    const info = new Float32Array(2 * ROW * rowsOf(this.entries));
    for (const l of setup.levels) info.set(this.flags(view, tables, l.level, volumes === 2), 2 * this.offsets[l.level]);
    const cut = new Uint32Array(ROW * rowsOf(setup.cut.leaf.length));
    cut.set(setup.cut.leaf);
    this.lookups = this.lookups || {};
    const upload = (name, format, kind, type, w, h, data) => {
      if (this.lookups[name]) gl.deleteTexture(this.lookups[name]);
      const t = texture2d(gl, format, w, h);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, w, h, kind, type, data);
      this.lookups[name] = t;
      return t;
    };
    upload('tables', gl.RGBA32F, gl.RGBA, gl.FLOAT, BINS, tab.length / 4 / BINS, tab);
    upload('info', gl.RG32F, gl.RG, gl.FLOAT, ROW, rowsOf(this.entries), info);
    upload('cut', gl.R32UI, gl.RED_INTEGER, gl.UNSIGNED_INT, ROW, rowsOf(setup.cut.leaf.length), cut);
    const v4 = (name, a, w) => gl.uniform4f(u[name], a[0], a[1], a[2], w);
    v4('uEye', f.eye, f.tan);
    v4('uForward', f.forward, f.aspect);
    v4('uRight', f.right, setup.eps);
    v4('uUp', f.up, s.intensity[0]);
    v4('uClipLo', setup.clip.map((c) => c[0]), s.intensity[1]);
    v4('uClipHi', setup.clip.map((c) => c[1]), 0);
    v4('uSpacing', s.spacing, view.mode === 'iso' ? view.iso : 0);
    v4('uCell', setup.cut.cell, 0);
    const c = setup.cut.bricks;
    gl.uniform4ui(u.uCutN, c[0], c[1], c[2], setup.levels.length);
    const planes = view.planes || [];
    gl.uniform4ui(u.uImage, view.width, view.height, 0, planes.length);
    gl.uniform4ui(u.uFlags, { composite: 0, mip: 1, iso: 2 }[view.mode], view.shading ? 1 : 0, view.skip === false ? 0 : 1, interim ? 1 : 0);
    gl.uniform4ui(u.uAtlasN, ...this.atlasN, rows);
    gl.uniform4ui(u.uMisc, s.brick, this.entries, volumes, this.edge);
    const pl = new Float32Array(4 * MAX_PLANES);
    planes.forEach((q, i) => pl.set([q.axis, q.at, 0, 0], 4 * i));
    gl.uniform4fv(u.uPlanes, pl);
    const shape = new Uint32Array(4 * MAX_LEVELS), bricks = new Uint32Array(4 * MAX_LEVELS), vs = new Float32Array(4 * MAX_LEVELS);
    setup.levels.forEach((l, i) => {
      const g = s.levels[l.level];
      shape.set([...g.shape, g.bricks[0] * g.bricks[1] * g.bricks[2]], 4 * i);
      bricks.set([...g.bricks, this.offsets[l.level]], 4 * i);
      vs.set([...l.vs, l.step], 4 * i);
    });
    gl.uniform4uiv(u.uLvShape, shape);
    gl.uniform4uiv(u.uLvBricks, bricks);
    gl.uniform4fv(u.uLvVs, vs);
  }

  /// One pass over `tile` ([x0, y0, x1, y1) from the top left); the state moves on.
  pass(tile) {
    const gl = this.gl, { u } = this.trace;
    // The page table as it stands after the last round of streaming.
    this.pageRows.set(this.pool.page);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.pageTexture);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, ROW, this.pageRows.length / ROW, gl.RED_INTEGER, gl.UNSIGNED_INT, this.pageRows);
    gl.uniform4ui(u.uTile, ...tile);
    const from = this.sets[this.current], to = this.sets[1 - this.current];
    const units = [['uAtlas', gl.TEXTURE_3D, this.atlas], ['uPage', gl.TEXTURE_2D, this.pageTexture],
      ['uInfo', gl.TEXTURE_2D, this.lookups.info], ['uCut', gl.TEXTURE_2D, this.lookups.cut],
      ['uTables', gl.TEXTURE_2D, this.lookups.tables], ['uState0', gl.TEXTURE_2D, from.tex[0]],
      ['uState1', gl.TEXTURE_2D, from.tex[1]], ['uState2', gl.TEXTURE_2D, from.tex[2]]];
    units.forEach(([name, target, t], i) => {
      gl.activeTexture(gl.TEXTURE0 + i);
      gl.bindTexture(target, t);
      gl.uniform1i(u[name], i);
    });
    gl.bindFramebuffer(gl.FRAMEBUFFER, to.fbo);
    gl.viewport(0, 0, ...this.size);
    gl.bindVertexArray(this.vao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    this.current = 1 - this.current;
  }

  /// One pass over `tile` in bands of rows, each awaited, sized so that a band takes the GPU
  /// about 16 ms: the page's frames (and, where the GPU is the CPU, its compositor) go on
  /// between them. With `collect`, the suspended rays of the tile: where each waits
  /// ([u0, u1, u2, level drawn]), read back band by band through a pixel buffer once the band
  /// is done (the next band's pass rewrites the feedback), so that the page never waits on
  /// the GPU.
  async passes(tile, collect = false) {
    const gl = this.gl, [, h] = this.size, width = tile[2] - tile[0];
    const out = [];
    for (let y = tile[1]; y < tile[3];) {
      const full = Math.max(1, Math.floor(this.band / width));
      const rows = Math.min(tile[3] - y, full);
      const t = performance.now();
      this.pass([tile[0], y, tile[2], y + rows]);
      if (collect) {
        gl.bindFramebuffer(gl.FRAMEBUFFER, this.sets[this.current].fbo);
        gl.readBuffer(gl.COLOR_ATTACHMENT3);
        gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pbo);
        gl.readPixels(tile[0], h - y - rows, width, rows, gl.RGBA, gl.FLOAT, 0);
        gl.bindBuffer(gl.PIXEL_PACK_BUFFER, null);
      }
      await this.fence();
      if (collect) {
        const band = this.readback.subarray(0, 4 * width * rows);
        gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pbo);
        gl.getBufferSubData(gl.PIXEL_PACK_BUFFER, 0, band);
        gl.bindBuffer(gl.PIXEL_PACK_BUFFER, null);
        for (let i = 0; i < width * rows; i++) if (band[4 * i + 3] >= 0) out.push(band.slice(4 * i, 4 * i + 4));
      }
      const ms = performance.now() - t;
      if (ms < 8 && rows === full) this.band *= 2;
      else if (ms > 32) this.band = Math.max(256, this.band >> 1);
      y += rows;
    }
    return out;
  }

  /// Resolves once the GPU has done what was asked of it so far, without blocking the page.
  async fence() {
    const gl = this.gl;
    const sync = gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0);
    gl.flush();
    while (gl.getSyncParameter(sync, gl.SYNC_STATUS) !== gl.SIGNALED) await new Promise((r) => setTimeout(r, 4));
    gl.deleteSync(sync);
  }

  /// Shows the rays' colours over the background on the renderer's canvas.
  show() {
    const gl = this.gl, { p, u } = this.present;
    gl.useProgram(p);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.sets[this.current].tex[0]);
    gl.uniform1i(u.uState0, 0);
    gl.uniform3fv(u.uBackground, this.scene.background);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, ...this.size);
    gl.bindVertexArray(this.vao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }

  /// What a view reads: its tables, whether it classifies by occlusion, its volumes.
  prepare(view) {
    const tables = this.tables(view.tf);
    const occlusion = view.mode !== 'iso' && tables.rows > 1;
    if (occlusion && !this.scene.occlusion) {
      throw new Error(this.scene.occlusion_unusable || 'the transfer function classifies by occlusion, but the store has no occlusion volume: compute it first');
    }
    return { tables, occlusion, volumes: occlusion ? 2 : 1 };
  }

  /// Whether brick b of level k is drawable now: resident (or empty) in every volume read, or
  /// left transparent by the TF.
  ready(view, tables, occlusion, volumes, k, b) {
    const flag = this.flags(view, tables, k, occlusion)[2 * flatten(b, this.scene.levels[k].bricks)];
    if (view.mode === 'iso' ? flag !== 1 : view.mode !== 'mip' && flag === 0) return true;
    for (let v = 0; v < volumes; v++) if (this.pool.page[this.entry(v, k, b)] === MISSING) return false;
    return true;
  }

  /// The interim frame of `view`: one pass over the cut of what is resident; resolves when
  /// it is on the canvas.
  async interim(view) {
    const { tables, occlusion, volumes } = this.prepare(view);
    const refine = (k, b) => {
      const nb = this.scene.levels[k - 1].bricks;
      for (let c = 0; c < 8; c++) {
        const ch = [0, 1, 2].map((a) => 2 * b[a] + ((c >> (2 - a)) & 1));
        if (ch.every((x, a) => x < nb[a]) && !this.ready(view, tables, occlusion, volumes, k - 1, ch)) return false;
      }
      return true;
    };
    const setup = setupFrame(this.scene, { ...view, refine }, tables, occlusion);
    this.targets(view.width, view.height);
    this.bind(setup, view, tables, volumes, true);
    this.resetRays();
    await this.passes([0, 0, view.width, view.height]);
    this.show();
    await this.fence();
    return setup;
  }

  /// What `view` reads (`prepare`) and its frame's setup (its cut as the footprint asks).
  frameSetup(view) {
    const p = this.prepare(view);
    return { ...p, setup: setupFrame(this.scene, view, p.tables, p.occlusion) };
  }

  /// The bricks `view` wants, as page entries — its cells and their ancestors (which stand in
  /// while finer bricks stream) that the TF shows and the frustum holds, coarse and near first,
  /// with the neighbours their trilinear samples reach.
  wanted(view) {
    const { tables, occlusion, volumes, setup } = this.frameSetup(view);
    const eye = setup.frame.eye, sp = this.scene.spacing, b = this.scene.brick;
    const cells = setup.cut.visited
      .filter(([k, bi]) => {
        const flag = this.flags(view, tables, k, occlusion)[2 * flatten(bi, this.scene.levels[k].bricks)];
        return view.mode === 'iso' ? flag === 1 : view.mode === 'mip' || flag !== 0;
      })
      .filter(([k, bi]) => this.onScreen(setup, view, k, bi))
      .map(([k, bi]) => {
        const c = [0, 1, 2].map((a) => (bi[a] + 0.5) * (b << k) * sp[a] - eye[a]);
        return { k, bi, d: Math.hypot(...c) };
      })
      .sort((x, y) => y.k - x.k || x.d - y.d);
    const wanted = [];
    const seen = new Set();
    for (const { k, bi } of cells) {
      const nb = this.scene.levels[k].bricks;
      for (let c = 0; c < 8; c++) {
        const n = [0, 1, 2].map((a) => bi[a] + ((c >> (2 - a)) & 1));
        if (!n.every((x, a) => x < nb[a])) continue;
        for (let v = 0; v < volumes; v++) {
          const e = this.entry(v, k, n);
          if (!seen.has(e)) { seen.add(e); wanted.push(e); }
        }
      }
    }
    return wanted;
  }

  /// Whether brick bi of level k may show in the picture: some of it in front of the camera
  /// and its projection over the screen (the frustum test), inside the clip box.
  onScreen(setup, view, k, bi) {
    const s = this.scene.brick << k, n0 = this.scene.levels[0].shape, sp = this.scene.spacing;
    const box = [0, 1, 2].map((a) => [
      Math.max(Math.min(bi[a] * s, n0[a]) * sp[a], setup.clip[a][0]),
      Math.min(Math.min((bi[a] + 1) * s, n0[a]) * sp[a], setup.clip[a][1]),
    ]);
    if (box.some(([lo, hi]) => lo >= hi)) return false;
    const xs = [], ys = [];
    for (let c = 0; c < 8; c++) {
      const p = project(setup.frame, [0, 1, 2].map((a) => box[a][(c >> a) & 1]), view.width, view.height);
      // A corner behind the camera: keep the brick (it may reach into view).
      if (!p) return true;
      xs.push(p[0]);
      ys.push(p[1]);
    }
    return Math.max(...xs) >= 0 && Math.min(...xs) <= view.width && Math.max(...ys) >= 0 && Math.min(...ys) <= view.height;
  }

  /// How many of the bricks `view` wants are not resident.
  missing(view) {
    return this.wanted(view).filter((e) => this.pool.page[e] === MISSING).length;
  }

  /// Streams in the bricks `view` wants (`wanted`), at most `limit`; resolves to how many.
  async prefetch(view, limit = Infinity) {
    const wanted = this.wanted(view);
    this.tick++;
    this.pool.touch(wanted, this.tick);
    const missing = wanted.filter((e) => this.pool.page[e] === MISSING).slice(0, limit);
    const placed = this.pool.place(missing, this.tick);
    await this.load(placed);
    return placed.length;
  }

  /// The final frame of `view`, ray-guided until no ray waits; false if `stale()` said to stop
  /// (a newer view) before it completed.
  async final(view, stale = () => false) {
    const { tables, volumes, setup } = this.frameSetup(view);
    this.targets(view.width, view.height);
    this.bind(setup, view, tables, volumes, false);
    this.resetRays();
    const kmin = setup.cut.kmin;
    const tiles = [[0, 0, view.width, view.height]];
    const start = { passes: this.stats.passes, fetched: this.stream.fetched, wire: this.stream.wire };
    while (tiles.length) {
      if (stale()) return false;
      const tile = tiles[tiles.length - 1];
      this.tick++;
      const waiting = await this.passes(tile, true);
      this.stats.passes++;
      if (!waiting.length) { tiles.pop(); continue; }
      const demand = new Set();
      for (const w of waiting) for (const e of this.window(kmin + w[3], w, volumes)) demand.add(e);
      const all = [...demand];
      this.pool.touch(all, this.tick);
      const wanted = all.filter((e) => this.pool.page[e] === MISSING);
      if (wanted.length > this.pool.room(this.tick) && (tile[2] - tile[0]) * (tile[3] - tile[1]) > 1) {
        tiles.pop();
        tiles.push(...halves(tile));
        continue;
      }
      const placed = this.pool.place(wanted, this.tick);
      if (!placed.length) {
        throw new Error(`the brick pool (${this.pool.slots} slots of ${this.edge}³) cannot hold the bricks one ray needs: raise the budget`);
      }
      await this.load(placed);
    }
    this.show();
    this.last = {
      level: kmin,
      cells: setup.cut.leaves.length,
      passes: this.stats.passes - start.passes,
      fetched: this.stream.fetched - start.fetched,
      wire: this.stream.wire - start.wire,
      slots: this.pool.slots,
    };
    return true;
  }
}
