// The side panels: the amplitude histogram with the clip range, the occlusion spectrum
// (log10(1 + count), intensity to the right, occlusion upwards, as `seisocc spectrum` draws it)
// with the picks marked at their bins, and the colour bar.

import { COLORMAPS, byte } from './colormaps.js';

/// A histogram's log10(1 + count) bars across the canvas, standing on `base` (pixels from the
/// bottom), at most `height` tall.
export function drawBars(ctx, h, base, height, colour) {
  const W = ctx.canvas.width, H = ctx.canvas.height;
  const max = Math.max(1, ...h.counts.map((c) => Math.log10(1 + c)));
  ctx.fillStyle = colour;
  h.counts.forEach((c, i) => {
    const x0 = Math.floor((i / h.bins) * W), x1 = Math.floor(((i + 1) / h.bins) * W);
    const bar = (Math.log10(1 + c) / max) * height;
    ctx.fillRect(x0, H - base - bar, Math.max(1, x1 - x0), bar);
  });
}

export function drawHistogram(canvas, h, clip) {
  const ctx = canvas.getContext('2d');
  const { width: W, height: H } = canvas;
  ctx.fillStyle = '#111';
  ctx.fillRect(0, 0, W, H);
  if (!h) return;
  const [lo, hi] = h.range;
  drawBars(ctx, h, 12, H - 12, '#8ab');
  ctx.strokeStyle = '#fc3';
  for (const v of clip) {
    const x = Math.round(((v - lo) / (hi - lo)) * W) + 0.5;
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H - 12); ctx.stroke();
  }
  ctx.fillStyle = '#aaa';
  ctx.font = '10px sans-serif';
  ctx.fillText(lo.toPrecision(4), 2, H - 2);
  const t = hi.toPrecision(4);
  ctx.fillText(t, W - ctx.measureText(t).width - 2, H - 2);
}

export function drawSpectrum(canvas, s, picks) {
  const ctx = canvas.getContext('2d');
  const { width: W, height: H } = canvas;
  ctx.fillStyle = '#000';
  ctx.fillRect(0, 0, W, H);
  if (!s) return;
  const n = s.bins;
  const img = ctx.createImageData(n, n);
  const top = Math.log10(1 + Math.max(1, s.max_count));
  for (let j = 0; j < n; j++) {
    for (let i = 0; i < n; i++) {
      const c = s.counts[j * n + i];
      const at = 4 * ((n - 1 - j) * n + i);
      const rgb = c ? COLORMAPS.viridis(Math.log10(1 + c) / top) : [0, 0, 0];
      img.data[at] = byte(rgb[0]); img.data[at + 1] = byte(rgb[1]); img.data[at + 2] = byte(rgb[2]);
      img.data[at + 3] = 255;
    }
  }
  const off = new OffscreenCanvas(n, n);
  off.getContext('2d').putImageData(img, 0, 0);
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(off, 0, 0, W, H);
  ctx.strokeStyle = '#f33';
  ctx.lineWidth = 2;
  for (const p of picks) {
    if (!p.bin || p.bin.bins !== n) continue;
    const x = ((p.bin.intensity_bin + 0.5) / n) * W, y = H - ((p.bin.occlusion_bin + 0.5) / n) * H;
    ctx.beginPath(); ctx.arc(x, y, 5, 0, 2 * Math.PI); ctx.stroke();
  }
}

export function drawColorbar(canvas, name, flip) {
  const ctx = canvas.getContext('2d');
  const map = COLORMAPS[name];
  for (let x = 0; x < canvas.width; x++) {
    const t = x / (canvas.width - 1);
    const c = map(flip ? 1 - t : t).map(byte);
    ctx.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
    ctx.fillRect(x, 0, 1, canvas.height);
  }
}
