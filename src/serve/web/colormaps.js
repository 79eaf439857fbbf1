// Colour maps over [0, 1], the same formulas as the render stage's (src/util/colormap.rs):
// seismic, greys, viridis; and a few more for attributes (hot, phase).

const VIRIDIS = [[68, 1, 84], [72, 36, 117], [65, 68, 135], [53, 95, 141], [42, 120, 142],
  [33, 145, 140], [34, 168, 132], [68, 191, 112], [122, 209, 81], [189, 223, 38], [253, 231, 37]];

function table(points, t) {
  const x = t * (points.length - 1);
  const i = Math.min(Math.floor(x), points.length - 2);
  const f = x - i;
  // Rounded to bytes before scaling, as src/util/colormap.rs does.
  return points[i].map((c, k) => Math.round(c + (points[i + 1][k] - c) * f) / 255);
}

export const COLORMAPS = {
  seismic(t) {
    if (t < 0.5) { const u = t / 0.5; return [u, u, 0.55 + 0.45 * u]; }
    const u = (t - 0.5) / 0.5;
    return [1 - 0.45 * u, 1 - u, 1 - u];
  },
  greys: (t) => [t, t, t],
  viridis: (t) => table(VIRIDIS, t),
  hot: (t) => [Math.min(1, 3 * t), Math.min(1, Math.max(0, 3 * t - 1)), Math.max(0, 3 * t - 2)],
  phase: (t) => [0.5 + 0.5 * Math.cos(2 * Math.PI * t), 0.5 + 0.5 * Math.cos(2 * Math.PI * (t - 1 / 3)),
    0.5 + 0.5 * Math.cos(2 * Math.PI * (t - 2 / 3))],
};

/// A byte, as the render stage rounds: round(c · 255) clamped.
export function byte(c) {
  return Math.max(0, Math.min(255, Math.round(c * 255)));
}

export const INVALID = [128, 128, 128];

/// A function value → [r, g, b] bytes for a map, clip range and flip.
export function painter(name, lo, hi, flip) {
  const map = COLORMAPS[name] || COLORMAPS.seismic;
  const n = 4096;
  const lut = new Uint8Array(3 * n);
  for (let i = 0; i < n; i++) {
    const t = i / (n - 1);
    const c = map(flip ? 1 - t : t);
    for (let k = 0; k < 3; k++) lut[3 * i + k] = byte(c[k]);
  }
  const span = hi > lo ? hi - lo : 0;
  return function paint(v, out, at) {
    if (!Number.isFinite(v)) { out[at] = 128; out[at + 1] = 128; out[at + 2] = 128; out[at + 3] = 255; return; }
    const t = span > 0 ? Math.min(1, Math.max(0, (v - lo) / span)) : 0.5;
    const i = 3 * Math.round(t * (n - 1));
    out[at] = lut[i]; out[at + 1] = lut[i + 1]; out[at + 2] = lut[i + 2]; out[at + 3] = 255;
  };
}
