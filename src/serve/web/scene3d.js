// A frame's setup for the page's raycaster, the twin of the renderer's on the server so that
// both draw the same picture: the orbit camera's frame (src/render/camera.rs), the LOD cut —
// each region at the coarsest level its pixel footprint admits (src/render/lod.rs) — the TF's
// tables with their summed-area test (src/render/tf.rs), and per level drawn its step, its
// step-corrected table and the bricks the TF leaves any opacity in, by their conservative
// min/max (src/render/setup.rs, scene.rs `BrickRanges`).

import { COLORMAPS } from './colormaps.js';
import { inside } from './tf.js';

export const BINS = 256;
const f32 = Math.fround;
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => { const l = Math.sqrt(dot(a, a)); return a.map((x) => x / l); };

/// The camera's frame in world units (`Frame::new`).
export function cameraFrame(scene, view) {
  const n0 = scene.levels[0].shape;
  const extent = [0, 1, 2].map((a) => n0[a] * scene.spacing[a]);
  const centre = extent.map((e) => e / 2);
  const radius = Math.sqrt(dot(extent, extent)) / 2;
  const c = view.camera;
  const az = (c.azimuth * Math.PI) / 180, el = (c.elevation * Math.PI) / 180;
  const toEye = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), -Math.sin(el)];
  const eye = [0, 1, 2].map((a) => centre[a] + c.distance * radius * toEye[a]);
  const forward = norm([0, 1, 2].map((a) => centre[a] - eye[a]));
  let right = cross(forward, [0, 0, -1]);
  if (dot(right, right) < 1e-12) right = [0, 1, 0];
  right = norm(right);
  return {
    extent, radius, eye, forward, right, up: cross(right, forward),
    tan: Math.tan((c.fov * Math.PI) / 360), aspect: view.width / view.height,
  };
}

/// The pixel a world point projects to (x, y from the top left), or null behind the camera.
export function project(f, p, width, height) {
  const d = [0, 1, 2].map((a) => p[a] - f.eye[a]);
  const z = dot(d, f.forward);
  if (z <= 0) return null;
  const sx = dot(d, f.right) / z / (f.tan * f.aspect), sy = dot(d, f.up) / z / f.tan;
  return [((sx + 1) / 2) * width, ((1 - sy) / 2) * height];
}

/// The coarsest level in `allowed` whose voxels are no larger than the footprint at `distance`.
function footprintLevel(fp, distance, allowed) {
  const vmax = Math.max(...fp.spacing);
  const footprint = distance * fp.pixel * fp.quality;
  for (let k = allowed[1]; k >= allowed[0]; k--) if (vmax * 2 ** k <= footprint) return k;
  return allowed[0];
}

function boxDistance(fp, v) {
  let s = 0;
  for (let a = 0; a < 3; a++) {
    const g = Math.max(v[a][0] * fp.spacing[a] - fp.eye[a], fp.eye[a] - v[a][1] * fp.spacing[a], 0);
    s += g * g;
  }
  return Math.sqrt(s);
}

export const unflatten = (f, n) => [Math.floor(f / (n[1] * n[2])), Math.floor(f / n[2]) % n[1], f % n[2]];
export const flatten = (b, n) => (b[0] * n[1] + b[1]) * n[2] + b[2];

/// A brick's level-0 voxel box.
function voxels(scene, k, b) {
  const s = scene.brick << k, n0 = scene.levels[0].shape;
  return [0, 1, 2].map((a) => [Math.min(b[a] * s, n0[a]), Math.min((b[a] + 1) * s, n0[a])]);
}

/// The cut's cells as (level, brick) pairs: from the coarsest allowed level down, a brick is a
/// cell when the footprint admits its level (`Cut::by_footprint`), or when `refine` says its
/// children cannot be drawn yet (the page's interim frames: only what is resident). Every
/// brick the descent passed, cells and their ancestors, goes to `visited`.
function cutLeaves(scene, fp, allowed, refine = () => true, visited = []) {
  const leaves = [];
  const top = allowed[1];
  const stack = [];
  const nt = scene.levels[top].bricks;
  for (let i = 0; i < nt[0] * nt[1] * nt[2]; i++) stack.push([top, unflatten(i, nt)]);
  while (stack.length) {
    const [k, b] = stack.pop();
    visited.push([k, b]);
    const distance = boxDistance(fp, voxels(scene, k, b));
    if (k === allowed[0] || footprintLevel(fp, distance, allowed) >= k || !refine(k, b)) {
      leaves.push([k, b]);
      continue;
    }
    const nb = scene.levels[k - 1].bricks;
    for (let c = 0; c < 8; c++) {
      const child = [0, 1, 2].map((a) => 2 * b[a] + ((c >> (2 - a)) & 1));
      if (child.every((x, a) => x < nb[a])) stack.push([k - 1, child]);
    }
  }
  return leaves;
}

/// The cut from its leaves: its finest level, and per brick of that level its cell's level
/// less the finest (`Cut::from_leaves`).
function cutOf(scene, leaves) {
  const kmin = Math.min(...leaves.map((l) => l[0]));
  const kmax = Math.max(...leaves.map((l) => l[0]));
  const bricks = scene.levels[kmin].bricks;
  const leaf = new Uint32Array(bricks[0] * bricks[1] * bricks[2]);
  for (const [k, b] of leaves) {
    const s = 1 << (k - kmin);
    for (let i = b[0] * s; i < Math.min((b[0] + 1) * s, bricks[0]); i++) {
      for (let j = b[1] * s; j < Math.min((b[1] + 1) * s, bricks[1]); j++) {
        for (let l = b[2] * s; l < Math.min((b[2] + 1) * s, bricks[2]); l++) leaf[flatten([i, j, l], bricks)] = k - kmin;
      }
    }
  }
  const cell = scene.spacing.map((sp) => (scene.brick << kmin) * sp);
  return { kmin, views: kmax - kmin + 1, bricks, leaf, cell, leaves };
}

/// Per brick (min, max) from brick statistics (min, max, valid, sum per brick, f64), each
/// joined with its upper neighbours' (`BrickRanges::from_own`); NaN where nothing is valid.
export function brickRanges(stats, n) {
  const count = n[0] * n[1] * n[2];
  const own = new Float32Array(2 * count);
  for (let i = 0; i < count; i++) {
    const valid = stats[4 * i + 2] > 0;
    own[2 * i] = valid ? stats[4 * i] : NaN;
    own[2 * i + 1] = valid ? stats[4 * i + 1] : NaN;
  }
  const out = new Float32Array(2 * count).fill(NaN);
  for (let i = 0; i < n[0]; i++) for (let j = 0; j < n[1]; j++) for (let k = 0; k < n[2]; k++) {
    let lo = Infinity, hi = -Infinity;
    for (let c = 0; c < 8; c++) {
      const a = i + (c >> 2), b = j + ((c >> 1) & 1), d = k + (c & 1);
      if (a < n[0] && b < n[1] && d < n[2]) {
        const f = flatten([a, b, d], n);
        if (!Number.isNaN(own[2 * f])) { lo = Math.min(lo, own[2 * f]); hi = Math.max(hi, own[2 * f + 1]); }
      }
    }
    if (lo <= hi) { const f = flatten([i, j, k], n); out[2 * f] = lo; out[2 * f + 1] = hi; }
  }
  return out;
}

function opacityAt(p, x) {
  if (x <= p[0][0]) return p[0][1];
  for (let w = 1; w < p.length; w++) {
    const [x0, a0] = p[w - 1], [x1, a1] = p[w];
    if (x <= x1) return x1 > x0 ? a0 + ((a1 - a0) * (x - x0)) / (x1 - x0) : a1;
  }
  return p[p.length - 1][1];
}

/// The TF's tables (`TransferFunction::bake`): RGBA per (occlusion row, intensity bin), one
/// row without polygons, and the summed-area table of "has opacity".
export function bake(tf) {
  const polygons = tf.polygons || [];
  const rows = polygons.length ? BINS : 1;
  const map = COLORMAPS[tf.colormap] || COLORMAPS.seismic;
  const opacity = tf.opacity || [[0, 0.3], [0.3, 0], [0.7, 0], [1, 0.3]];
  const rgba = new Float32Array(rows * BINS * 4);
  const centre = (i) => (i + 0.5) / BINS;
  for (let o = 0; o < rows; o++) {
    for (let i = 0; i < BINS; i++) {
      const x = centre(i), at = 4 * (o * BINS + i);
      let c = [0, 0, 0, 0];
      if (polygons.length) {
        const y = centre(o);
        for (let p = polygons.length - 1; p >= 0; p--) {
          if (inside(polygons[p].points, x, y)) { c = [...polygons[p].color, polygons[p].opacity ?? 1]; break; }
        }
      } else {
        c = [...map(x), opacityAt(opacity, x)];
      }
      rgba.set(c, at);
    }
  }
  const w = BINS + 1;
  const sat = new Uint32Array((rows + 1) * w);
  for (let o = 0; o < rows; o++) for (let i = 0; i < BINS; i++) {
    sat[(o + 1) * w + i + 1] = (rgba[4 * (o * BINS + i) + 3] > 0 ? 1 : 0) + sat[o * w + i + 1] + sat[(o + 1) * w + i] - sat[o * w + i];
  }
  const colours = new Float32Array(BINS * 4);
  for (let i = 0; i < BINS; i++) colours.set([...map(i / (BINS - 1)), 1], 4 * i);
  return { rgba, rows, sat, colours };
}

function bin(x) {
  return Math.max(0, Math.min(BINS - 1, Math.trunc(f32(x * BINS))));
}

/// Whether any bin over [i0, i1] × [o0, o1] has opacity (`Tables::any_opacity`).
function anyOpacity(t, i, o) {
  const [c0, c1] = [bin(i[0]), bin(i[1])];
  const [r0, r1] = t.rows === 1 ? [0, 0] : [bin(o[0]), bin(o[1])];
  const w = BINS + 1, s = (r, c) => t.sat[r * w + c];
  return s(r1 + 1, c1 + 1) - s(r0, c1 + 1) - s(r1 + 1, c0) + s(r0, c0) > 0;
}

/// The table corrected for a step of `steps` level-0 voxels: 1 − (1 − α)^steps.
function corrected(t, steps) {
  const rgba = Float32Array.from(t.rgba);
  for (let i = 3; i < rgba.length; i += 4) rgba[i] = 1 - (1 - Math.min(rgba[i], 1)) ** steps;
  return rgba;
}

/// Normalised intensity of an amplitude, in f32 as the renderers compute it.
function intensityOf(scene, a) {
  const [lo, inv] = scene.intensity;
  return Math.min(1, Math.max(0, f32(f32(a - lo) * inv)));
}

/// Iso sides as the shader reads them (raycast.rs `IsoSide`).
const SIDE = { below: 0, spans: 1, above: 2, empty: 3 };

/// Per brick of level k (amplitude ranges `amp`, occlusion ranges `occ` or null): the flag the
/// shader reads (visible 0/1; in iso mode the brick's side of the iso value) and its largest
/// intensity (MIP).
export function brickFlags(scene, tables, view, amp, occ) {
  const count = amp.length / 2;
  const out = new Float32Array(2 * count);
  const iso = f32(view.iso);
  for (let i = 0; i < count; i++) {
    const lo = amp[2 * i], hi = amp[2 * i + 1];
    let flag;
    if (view.mode === 'iso') {
      flag = Number.isNaN(lo) ? SIDE.empty : hi < iso ? SIDE.below : lo >= iso ? SIDE.above : SIDE.spans;
    } else if (Number.isNaN(lo) || (occ && Number.isNaN(occ[2 * i]))) {
      flag = 0;
    } else {
      const ia = [intensityOf(scene, lo), intensityOf(scene, hi)];
      const io = occ ? [Math.min(1, Math.max(0, occ[2 * i])), Math.min(1, Math.max(0, occ[2 * i + 1]))] : [0, 0];
      flag = anyOpacity(tables, ia, io) ? 1 : 0;
    }
    out[2 * i] = flag;
    out[2 * i + 1] = Number.isNaN(hi) ? -3.4e38 : intensityOf(scene, hi);
  }
  return out;
}

/// Everything a frame's shader passes share beside the pool: camera, cut, per level drawn its
/// voxel size, step and corrected table, the clip box, the planes.
export function setupFrame(scene, view, tables, occlusion) {
  const frame = cameraFrame(scene, view);
  const top = scene.levels.length - 1;
  const allowed = occlusion ? scene.occlusion.levels : [0, top];
  const fp = { eye: frame.eye, spacing: scene.spacing, pixel: (2 * frame.tan) / view.height, quality: view.quality };
  const visited = [];
  const leaves = view.level != null
    ? (() => { const n = scene.levels[view.level].bricks, l = []; for (let i = 0; i < n[0] * n[1] * n[2]; i++) l.push([view.level, unflatten(i, n)]); return l; })()
    : cutLeaves(scene, fp, allowed, view.refine, visited);
  const cut = cutOf(scene, leaves);
  cut.visited = view.level != null ? leaves : visited;
  const vmin = Math.min(...scene.spacing);
  const levels = [];
  for (let k = cut.kmin; k < cut.kmin + cut.views; k++) {
    const step = (vmin * 2 ** k) / view.samples;
    levels.push({ level: k, vs: scene.spacing.map((s) => s * 2 ** k), step, rgba: corrected(tables, f32(step / vmin)) });
  }
  const n0 = scene.levels[0].shape;
  const clip = view.clip
    ? [0, 1, 2].map((a) => [view.clip[a][0] * scene.spacing[a], Math.min(view.clip[a][1] + 1, n0[a]) * scene.spacing[a]])
    : [0, 1, 2].map((a) => [0, frame.extent[a]]);
  return { frame, fp, cut, levels, clip, eps: 1e-3 * vmin, allowed };
}
