// The page's brick pool on the host side (the twin of src/render/pool.rs): a fixed number of
// slots in one 3D texture atlas, sized from the GPU-memory budget the user sets; a page table
// over every brick of every level of each volume (a slot, MISSING or EMPTY) that the shader
// reads; and least-recently-used replacement by the tick at which each resident brick was
// last needed. `place` fills free slots first, then the slot needed longest ago, never one
// needed at the current tick (the waiting rays need it for the very sample they wait at) nor
// one placed in the same round. Beside it, `BrickStream`: the workers that fetch and decode
// bricks, with what they cost.

export const MISSING = 0xffffffff;
export const EMPTY = 0xfffffffe;

export class Pool {
  constructor(slots, entries) {
    this.page = new Uint32Array(entries).fill(MISSING);
    this.owner = new Int32Array(slots).fill(-1);
    this.lastUsed = new Uint32Array(slots);
    this.free = [];
    for (let s = slots - 1; s >= 0; s--) this.free.push(s);
  }

  get slots() { return this.owner.length; }

  resident(entry) { return this.page[entry] < EMPTY; }

  /// Marks resident entries needed at `tick`.
  touch(entries, tick) {
    for (const e of entries) if (this.resident(e)) this.lastUsed[this.page[e]] = Math.max(this.lastUsed[this.page[e]], tick);
  }

  /// Slots a round at `tick` may fill.
  room(tick) {
    let n = this.free.length;
    for (let s = 0; s < this.slots; s++) if (this.owner[s] >= 0 && this.lastUsed[s] < tick) n++;
    return n;
  }

  /// Slots for as many of `wanted` (missing entries, in order) as the pool takes at `tick`:
  /// [entry, slot] pairs, their page entries set; evicted entries become missing.
  place(wanted, tick) {
    const victims = [];
    for (let s = 0; s < this.slots; s++) if (this.owner[s] >= 0 && this.lastUsed[s] < tick) victims.push(s);
    victims.sort((a, b) => this.lastUsed[a] - this.lastUsed[b] || a - b);
    let v = 0;
    const placed = [];
    for (const entry of wanted) {
      if (this.page[entry] !== MISSING) continue;
      let slot = this.free.pop();
      if (slot === undefined) {
        if (v >= victims.length) break;
        slot = victims[v++];
        this.page[this.owner[slot]] = MISSING;
      }
      this.owner[slot] = entry;
      this.lastUsed[slot] = tick;
      this.page[entry] = slot;
      placed.push([entry, slot]);
    }
    return placed;
  }

  /// A placed entry the store holds no brick for: empty, its slot freed.
  setEmpty(entry, slot) {
    this.owner[slot] = -1;
    this.free.push(slot);
    this.page[entry] = EMPTY;
  }
}

/// Fetches bricks through workers (a few, each with several requests in flight).
export class BrickStream {
  constructor(workers = Math.min(4, Math.max(1, (navigator.hardwareConcurrency || 2)))) {
    this.workers = [];
    this.waiting = new Map();
    this.next = 0;
    this.fetched = 0;
    this.wire = 0;
    for (let i = 0; i < workers; i++) {
      const w = new Worker('bricks_worker.js');
      w.onmessage = (e) => {
        const { id, values, error, wire } = e.data;
        const p = this.waiting.get(id);
        this.waiting.delete(id);
        if (error) { p.reject(new Error(error)); return; }
        this.fetched++;
        this.wire += wire;
        p.resolve(values);
      };
      this.workers.push(w);
    }
  }

  /// The brick's voxels (Float32Array, brick³), or null when the store holds none there.
  get(url, voxels) {
    const id = this.next++;
    return new Promise((resolve, reject) => {
      this.waiting.set(id, { resolve, reject });
      this.workers[id % this.workers.length].postMessage({ id, url, voxels });
    });
  }
}
