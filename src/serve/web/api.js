// The server's API from the page: JSON, and tiles decoded from their wire form (f32 or u16
// with the quantisation in headers). Requests carry an AbortSignal so that tiles that leave
// the screen are dropped, and the server stops cutting them.

export async function json(url, signal) {
  const r = await fetch(url, { signal });
  const body = await r.json();
  if (!r.ok) throw new Error(body.error || r.statusText);
  return body;
}

/// A tile: { width, height, values: Float32Array, image: [w, h], index, position }.
export async function tile(url, signal) {
  const r = await fetch(url, { signal });
  if (!r.ok) {
    let msg = r.statusText;
    try { msg = (await r.json()).error; } catch (_) { /* not JSON */ }
    throw new Error(msg);
  }
  const buf = await r.arrayBuffer();
  const h = (k) => r.headers.get(k);
  const width = +h('x-seisocc-width'), height = +h('x-seisocc-height');
  let values;
  if (h('x-seisocc-format') === 'u16') {
    const q = new Uint16Array(buf), lo = +h('x-seisocc-lo'), step = +h('x-seisocc-step');
    values = new Float32Array(q.length);
    for (let i = 0; i < q.length; i++) values[i] = q[i] === 0 ? NaN : lo + (q[i] - 1) * step;
  } else {
    values = new Float32Array(buf);
  }
  return {
    width, height, values, bytes: buf.byteLength,
    image: (h('x-seisocc-image') || '0,0').split(',').map(Number),
    index: +h('x-seisocc-index'), position: +h('x-seisocc-position'),
  };
}
