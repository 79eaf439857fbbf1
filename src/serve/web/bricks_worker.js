// A worker that fetches bricks (`/api/…/brick/…`: the zstd frame as stored, or for display as
// u16 over the array's range, which the browser decodes as the response's content encoding)
// and undoes the byte shuffle and the quantisation off the page's thread: each answer is the brick's voxels as f32, NaN where
// invalid, in C order (inline, crossline, sample), with the bytes that crossed the wire.

/// Undoes a byte shuffle of `element`-byte values (byte b of value i was at b·n + i).
function unshuffle(bytes, element) {
  if (element <= 1) return bytes;
  const n = bytes.length / element;
  const out = new Uint8Array(bytes.length);
  for (let b = 0; b < element; b++) {
    const from = b * n;
    for (let i = 0; i < n; i++) out[i * element + b] = bytes[from + i];
  }
  return out;
}

/// The voxels of a brick's unshuffled bytes under its encoding (bricks/src/quantise.rs).
function decode(bytes, encoding) {
  const type = encoding.type || 'float32';
  if (type === 'u16') {
    // For display: 0 invalid, q ≥ 1 is lo + (q − 1)·step (src/serve/tiles.rs `Quantised`).
    const q = new Uint16Array(bytes.buffer, bytes.byteOffset, bytes.length / 2);
    const out = new Float32Array(q.length);
    for (let i = 0; i < q.length; i++) out[i] = q[i] === 0 ? NaN : encoding.lo + (q[i] - 1) * encoding.step;
    return out;
  }
  if (type === 'float32') return new Float32Array(bytes.buffer, bytes.byteOffset, bytes.length / 4).slice();
  const q = type === 'int16' ? new Int16Array(bytes.buffer, bytes.byteOffset, bytes.length / 2) : new Int8Array(bytes.buffer, bytes.byteOffset, bytes.length);
  const invalid = type === 'int16' ? -32768 : -128;
  const scale = encoding.scale_factor, offset = encoding.add_offset;
  const out = new Float32Array(q.length);
  for (let i = 0; i < q.length; i++) out[i] = q[i] === invalid ? NaN : q[i] * scale + offset;
  return out;
}

self.onmessage = async (e) => {
  const { id, url, voxels } = e.data;
  try {
    const r = await fetch(url);
    if (r.status === 204) {
      self.postMessage({ id, values: null, wire: 0 });
      return;
    }
    if (!r.ok) {
      let msg = r.statusText;
      try { msg = (await r.json()).error; } catch (_) { /* not JSON */ }
      throw new Error(msg);
    }
    const bytes = new Uint8Array(await r.arrayBuffer());
    const encoding = JSON.parse(r.headers.get('x-seisocc-encoding') || '{}');
    const values = decode(unshuffle(bytes, +r.headers.get('x-seisocc-shuffle') || 0), encoding);
    if (values.length !== voxels) throw new Error(`${url}: ${values.length} voxels, expected ${voxels}`);
    const wire = +(r.headers.get('content-length') || bytes.length);
    self.postMessage({ id, values, wire }, [values.buffer]);
  } catch (err) {
    self.postMessage({ id, error: String(err.message || err) });
  }
};
