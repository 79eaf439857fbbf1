// The GPU raycaster: one invocation per pixel marches its ray through the brick pool, exactly
// as the CPU reference does (src/render/raycast.rs, `Tracer::trace`, its CPU twin): through the
// clip box cell by cell of the LOD cut (src/render/lod.rs; `cell_at` here), each cell sampled
// on its level's grid t0 + (k + ½)·step, bricks the TF leaves transparent jumped over to the
// ray's exit from them, trilinear samples with the CPU's corner rules, front-to-back
// compositing with the level's step-corrected table, optional Phong shading from central
// differences, maximum intensity projection, the first crossing of an iso value (placed by
// linear interpolation between the samples either side, always shaded), and the first opaque
// cutting plane.
//
// Ray-guided streaming: the bricks live in a 3D texture atlas of fixed slots (the pool, sized
// by --vram), found through a page table per volume over the bricks of every level the cut
// draws. A sample whose corner lies in a brick that is not resident marks that brick in the
// feedback buffer, and the ray suspends there: its colour, opacity, cell and sample index stay
// in its state. The host streams the marked bricks in (evicting the least recently used) and
// dispatches again; rays resume where they stopped until none is suspended. A pass covers one
// tile of pixels: the host splits the image into smaller tiles when their rays want more
// bricks than the pool holds. The image is the same whatever the pool's size.
//
// Invalid voxels are NaN in the bricks; they are tested by their bits (WGSL may assume floats
// are finite).

// One level the cut draws.
struct Level {
    shape: vec4<u32>,     // voxels per axis; w: bricks in all
    bricks: vec4<u32>,    // bricks per axis; w: its first page entry (and brick flag)
    vs: vec4<f32>,        // voxel size per axis (world units); w: the sample step
}

struct Frame {
    eye: vec4<f32>,       // xyz; w: tan(fov / 2)
    forward: vec4<f32>,   // xyz; w: width / height
    right: vec4<f32>,     // xyz; w: ε, the nudge that finds the cell a ray enters
    up: vec4<f32>,        // xyz; w: intensity offset lo
    clip_lo: vec4<f32>,   // the clip box in world units; w: intensity scale 1 / (hi − lo)
    clip_hi: vec4<f32>,
    spacing: vec4<f32>,   // level-0 voxel size (cutting planes are in level-0 voxels)
    cell: vec4<f32>,      // world size of a brick of the cut's finest level
    cut: vec4<u32>,       // bricks of the cut's finest level per axis; w: levels drawn
    image: vec4<u32>,     // width, height, this pass, number of planes
    flags: vec4<u32>,     // mode (0 composite, 1 MIP, 2 iso), shading, skip, volumes (1 or 2)
    atlas: vec4<u32>,     // slots per atlas axis (x, y, z); w: TF rows (1 or 256)
    tile: vec4<u32>,      // the pixels of this pass: [x0, x1) × [y0, y1) as (x0, y0, x1, y1)
    misc: vec4<u32>,      // x: brick size; y: page entries per volume; z: the iso value's bits;
                          // w: a slot's edge (the brick size, + 1 where bricks have their apron)
    planes: array<vec4<f32>, 8>, // axis (0, 1, 2), position in level-0 voxels
    levels: array<Level, 16>,    // the cut's levels, finest first
}

struct Ray {
    rgba: vec4<f32>,
    k: u32,      // the next sample in the current cell (NEW: the cell's first)
    best: f32,
    done: u32,
    taken: u32,
    skipped: u32,
    ta: f32,     // where the current cell begins (< 0: not started)
    prev_t: f32, // iso: the previous sample's ray parameter (the surface's, once hit)
    side: u32,   // iso: the previous sample's side (NO_SIDE, BELOW, ABOVE; + VALUE_UNKNOWN), or ISO_HIT
}

@group(0) @binding(0) var<uniform> frame: Frame;
// Per level drawn, the TF's rows × 256 RGBA (opacity corrected for its step); then 256 colours
// of the colour map.
@group(0) @binding(1) var<storage, read> tables: array<vec4<f32>>;
// Per brick of every level drawn: visible (0/1; in iso mode its side: BELOW, SPANS, ABOVE,
// EMPTY) and, as bits, its largest intensity (MIP).
@group(0) @binding(2) var<storage, read> brick_info: array<vec2<u32>>;
// Per volume and brick: the slot, or MISSING, or EMPTY (not stored: every voxel invalid).
@group(0) @binding(3) var<storage, read> page: array<u32>;
@group(0) @binding(4) var<storage, read_write> feedback: array<u32>;
@group(0) @binding(5) var<storage, read_write> usage: array<u32>;
@group(0) @binding(6) var<storage, read_write> rays: array<Ray>;
// Rays suspended this pass.
@group(0) @binding(7) var<storage, read_write> suspended: atomic<u32>;
@group(0) @binding(8) var atlas: texture_3d<f32>;
// Per brick of the cut's finest level: the level (less the finest) of the cell holding it.
@group(0) @binding(9) var<storage, read> cut: array<u32>;

const MISSING: u32 = 0xffffffffu;
const EMPTY: u32 = 0xfffffffeu;
const BINS: u32 = 256u;
// "No intensity yet" (MIP), below any in [0, 1].
const LOWEST: f32 = -3.0e38;
const NEW: u32 = 0xffffffffu;
// A brick's or a sample's side of the iso value (raycast.rs `IsoSide`); the previous sample's
// value is in `best` unless VALUE_UNKNOWN is added (a skipped brick's side is known without).
const BELOW: u32 = 0u;
const SPANS: u32 = 1u;
const ABOVE: u32 = 2u;
const EMPTY_SIDE: u32 = 3u;
const NO_SIDE: u32 = 4u;
const VALUE_UNKNOWN: u32 = 16u;
const ISO_HIT: u32 = 8u;

const OK: u32 = 0u;
const INVALID: u32 = 1u;
const ABSENT: u32 = 2u;

struct Sample {
    v: f32,
    status: u32,
}

fn finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

fn brick_flat(lv: u32, b: vec3<u32>) -> u32 {
    let n = frame.levels[lv].bricks;
    return (b.x * n.y + b.y) * n.z + b.z;
}

// The slot origin of page entry `slot` in the atlas (x: samples, y: crosslines, z: inlines).
fn slot_origin(slot: u32) -> vec3<u32> {
    let a = frame.atlas;
    return vec3<u32>(slot % a.x, (slot / a.x) % a.y, slot / (a.x * a.y)) * frame.misc.w;
}

// The page entry of brick `b` of level `lv` of volume `vol`, recording its use (or absence).
fn lookup(vol: u32, lv: u32, b: vec3<u32>) -> u32 {
    let entry = vol * frame.misc.y + frame.levels[lv].bricks.w + brick_flat(lv, b);
    let p = page[entry];
    if (p == MISSING) {
        feedback[entry] = 1u;
    } else if (p != EMPTY) {
        usage[entry] = frame.image.z;
    }
    return p;
}

fn texel(p: u32, local: vec3<u32>) -> f32 {
    let o = slot_origin(p) + vec3<u32>(local.z, local.y, local.x);
    return textureLoad(atlas, vec3<i32>(o), 0).x;
}

// One voxel of volume `vol` (level coordinates).
fn voxel(vol: u32, lv: u32, p: vec3<u32>) -> Sample {
    let b = frame.misc.x;
    let idx = p / b;
    let e = lookup(vol, lv, idx);
    if (e == MISSING) {
        return Sample(0.0, ABSENT);
    }
    if (e == EMPTY) {
        return Sample(0.0, INVALID);
    }
    let v = texel(e, p - idx * b);
    if (!finite(v)) {
        return Sample(0.0, INVALID);
    }
    return Sample(v, OK);
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    return a + (b - a) * t;
}

// The trilinear blend of eight corners (index bits: inline, crossline, sample), as the CPU's.
fn trilinear(c: array<f32, 8>, f: vec3<f32>) -> f32 {
    let x0 = lerp(lerp(c[0], c[1], f.z), lerp(c[2], c[3], f.z), f.y);
    let x1 = lerp(lerp(c[4], c[5], f.z), lerp(c[6], c[7], f.z), f.y);
    return lerp(x0, x1, f.x);
}

// A trilinear sample of level `lv` at continuous voxel coordinates u (voxel centres at
// integers), with the CPU's rules (`Reader::sample`): corners in one brick are all read;
// across bricks a corner of weight 0 is not. Where slots hold bricks with their apron, every
// sample's corners are in the slot of its cell's brick. Every absent brick a corner needs is
// marked before the sample gives up, so that one pass asks for all of them.
fn sample(vol: u32, lv: u32, u: vec3<f32>) -> Sample {
    let n = frame.levels[lv].shape.xyz;
    let b = frame.misc.x;
    var base = vec3<u32>(0u);
    var f = vec3<f32>(0.0);
    for (var a = 0u; a < 3u; a++) {
        let x = clamp(u[a], 0.0, f32(n[a] - 1u));
        let i = min(u32(x), max(n[a], 2u) - 2u);
        base[a] = i;
        if (n[a] > 1u) {
            f[a] = x - f32(i);
        }
    }
    let idx = base / b;
    let hi = base + vec3<u32>(1u);
    let crossing = any(hi >= (idx + vec3<u32>(1u)) * b);
    let apron = frame.misc.w > b;
    let inside = (apron || !crossing) && all(hi < n);
    var c: array<f32, 8>;
    if (inside) {
        let e = lookup(vol, lv, idx);
        if (e == MISSING) {
            return Sample(0.0, ABSENT);
        }
        if (e == EMPTY) {
            return Sample(0.0, INVALID);
        }
        let l = base - idx * b;
        var bad = false;
        for (var k = 0u; k < 8u; k++) {
            let d = vec3<u32>(k >> 2u, (k >> 1u) & 1u, k & 1u);
            let w = (d.x == 0u || f.x > 0.0) && (d.y == 0u || f.y > 0.0) && (d.z == 0u || f.z > 0.0);
            c[k] = 0.0;
            // Across bricks (from the apron) a corner of weight 0 is not read.
            if (w || !crossing) {
                c[k] = texel(e, l + d);
                bad = bad || !finite(c[k]);
            }
        }
        if (bad) {
            return Sample(0.0, INVALID);
        }
        return Sample(trilinear(c, f), OK);
    }
    var status = OK;
    for (var k = 0u; k < 8u; k++) {
        let d = vec3<u32>(k >> 2u, (k >> 1u) & 1u, k & 1u);
        let p = min(base + d, n - vec3<u32>(1u));
        let w = (d.x == 0u || f.x > 0.0) && (d.y == 0u || f.y > 0.0) && (d.z == 0u || f.z > 0.0);
        c[k] = 0.0;
        if (w) {
            let s = voxel(vol, lv, p);
            // An invalid corner makes the sample invalid, whatever the absent ones hold (the
            // CPU stops at it too).
            if (s.status == INVALID) {
                return Sample(0.0, INVALID);
            }
            if (s.status == ABSENT) {
                status = ABSENT;
            }
            c[k] = s.v;
        }
    }
    if (status != OK) {
        return Sample(0.0, status);
    }
    return Sample(trilinear(c, f), OK);
}

fn intensity(v: f32) -> f32 {
    return clamp((v - frame.up.w) * frame.clip_lo.w, 0.0, 1.0);
}

fn bin(x: f32) -> u32 {
    return u32(clamp(i32(x * f32(BINS)), 0, i32(BINS) - 1));
}

// The colour map at t in [0, 1], linear between its 256 entries.
fn colormap(t: f32) -> vec3<f32> {
    let base = frame.cut.w * frame.atlas.w * BINS;
    let x = clamp(t, 0.0, 1.0) * f32(BINS - 1u);
    let i = min(u32(x), BINS - 2u);
    return mix(tables[base + i].xyz, tables[base + i + 1u].xyz, x - f32(i));
}

// The brick of level `lv` holding continuous voxel coordinates u (by the floor, as samples
// read corners).
fn brick_of(lv: u32, u: vec3<f32>) -> vec3<u32> {
    let n = frame.levels[lv].shape.xyz;
    var bi = vec3<u32>(0u);
    for (var a = 0u; a < 3u; a++) {
        let x = clamp(u[a], 0.0, f32(n[a] - 1u));
        bi[a] = min(u32(x) / frame.misc.x, frame.levels[lv].bricks[a] - 1u);
    }
    return bi;
}

// The ray parameter at which it leaves brick bi's region of samples (infinite: never).
fn exit_of(lv: u32, bi: vec3<u32>, eye: vec3<f32>, d: vec3<f32>) -> f32 {
    let b = frame.misc.x;
    let nb = frame.levels[lv].bricks;
    let vs = frame.levels[lv].vs;
    var t = 3.0e38;
    for (var a = 0u; a < 3u; a++) {
        if (abs(d[a]) < 1e-12) {
            continue;
        }
        var edge = -1.0;
        if (d[a] > 0.0) {
            if (bi[a] + 1u < nb[a]) {
                edge = f32((bi[a] + 1u) * b);
            }
        } else if (bi[a] > 0u) {
            edge = f32(bi[a] * b);
        }
        if (edge >= 0.0) {
            t = min(t, ((edge + 0.5) * vs[a] - eye[a]) / d[a]);
        }
    }
    return t;
}

fn voxel_of(lv: u32, w: vec3<f32>) -> vec3<f32> {
    return w / frame.levels[lv].vs.xyz - vec3<f32>(0.5);
}

// A cell of the LOD cut: its level (less the finest) and its box in world units.
struct Cell {
    lv: u32,
    lo: vec3<f32>,
    hi: vec3<f32>,
}

// How far to nudge coordinate (or ray parameter) x: ε and 2^-20 of its magnitude (eight ulps,
// so that the nudge moves it however far from the origin it is), as the CPU's `lod::nudge`.
fn nudge(x: f32) -> f32 {
    return frame.right.w + abs(x) * (1.0 / 1048576.0);
}

// The cell holding world point p, nudged along d (so that a ray at a face gets the cell
// it enters), as the CPU's `Cut::cell_at`.
fn cell_at(p: vec3<f32>, d: vec3<f32>) -> Cell {
    let nb = frame.cut.xyz;
    var i = vec3<u32>(0u);
    for (var a = 0u; a < 3u; a++) {
        let q = p[a] + nudge(p[a]) * sign(d[a]);
        i[a] = min(u32(max(floor(q / frame.cell[a]), 0.0)), nb[a] - 1u);
    }
    let lv = cut[(i.x * nb.y + i.y) * nb.z + i.z];
    let size = frame.cell.xyz * f32(1u << lv);
    let b = vec3<f32>(i >> vec3<u32>(lv));
    return Cell(lv, b * size, (b + vec3<f32>(1.0)) * size);
}

// Where a ray from eye along d leaves cell c.
fn cell_exit(c: Cell, eye: vec3<f32>, d: vec3<f32>) -> f32 {
    var t = 3.0e38;
    for (var a = 0u; a < 3u; a++) {
        if (abs(d[a]) < 1e-12) {
            continue;
        }
        var face = c.lo[a];
        if (d[a] > 0.0) {
            face = c.hi[a];
        }
        t = min(t, (face - eye[a]) / d[a]);
    }
    return t;
}

// Two-sided Phong with a headlight: ambient, diffuse, specular.
fn phong(c: vec4<f32>, n: vec3<f32>) -> vec4<f32> {
    let nl = abs(dot(n, -frame.forward.xyz));
    let f = 0.3 + 0.7 * nl;
    let spec = 0.25 * pow(nl, 24.0);
    return vec4<f32>(min(c.xyz * f + vec3<f32>(spec), vec3<f32>(1.0)), c.w);
}

struct Normal {
    n: vec3<f32>,
    // OK: n is the unit gradient; INVALID: flat or invalid (unshaded); ABSENT: a brick is missing.
    status: u32,
}

// The unit gradient of the amplitude of level `lv` at u (central differences). As on the
// CPU, an invalid neighbour leaves the sample unshaded; absent bricks are all marked before
// giving up.
fn normal(lv: u32, u: vec3<f32>) -> Normal {
    var g = vec3<f32>(0.0);
    var absent = false;
    for (var a = 0u; a < 3u; a++) {
        var lo = u;
        var hi = u;
        lo[a] -= 1.0;
        hi[a] += 1.0;
        let l = sample(0u, lv, lo);
        if (l.status == INVALID) {
            return Normal(g, INVALID);
        }
        let h = sample(0u, lv, hi);
        if (h.status == INVALID) {
            return Normal(g, INVALID);
        }
        if (l.status == ABSENT || h.status == ABSENT) {
            absent = true;
        } else {
            g[a] = (h.v - l.v) / (2.0 * frame.levels[lv].vs[a]);
        }
    }
    if (absent) {
        return Normal(g, ABSENT);
    }
    let len = length(g);
    if (len > 0.0) {
        return Normal(g / len, OK);
    }
    return Normal(g, INVALID);
}

// Stops the ray until the host has streamed in what it marked: it resumes at sample k of the
// cell that begins at ta.
fn suspend(id: u32, ray: Ray, k: u32, ta: f32) {
    var r = ray;
    r.k = k;
    r.ta = ta;
    rays[id] = r;
    atomicAdd(&suspended, 1u);
}

// The first sample of a grid (origin t0, spacing step) at or past t.
fn first(t: f32, t0: f32, step: f32) -> u32 {
    return u32(max(ceil((t - t0) / step - 0.5), 0.0));
}

@compute @workgroup_size(8, 8)
fn trace(@builtin(global_invocation_id) local: vec3<u32>) {
    let w = frame.image.x;
    let h = frame.image.y;
    let gid = local.xy + frame.tile.xy;
    if (gid.x >= frame.tile.z || gid.y >= frame.tile.w) {
        return;
    }
    let id = gid.y * w + gid.x;
    var ray = rays[id];
    if (ray.done != 0u) {
        return;
    }
    let eye = frame.eye.xyz;
    let tan_half = frame.eye.w;
    let aspect = frame.forward.w;
    let sx = (2.0 * (f32(gid.x) + 0.5) / f32(w) - 1.0) * tan_half * aspect;
    let sy = (1.0 - 2.0 * (f32(gid.y) + 0.5) / f32(h)) * tan_half;
    let d = normalize(frame.forward.xyz + sx * frame.right.xyz + sy * frame.up.xyz);
    // The ray against the clip box.
    var t0 = 0.0;
    var t1 = 3.0e38;
    var outside = false;
    for (var a = 0u; a < 3u; a++) {
        let lo = frame.clip_lo[a];
        let hi = frame.clip_hi[a];
        if (abs(d[a]) < 1e-12) {
            if (eye[a] < lo || eye[a] >= hi) {
                outside = true;
            }
            continue;
        }
        let ta = (lo - eye[a]) / d[a];
        let tb = (hi - eye[a]) / d[a];
        t0 = max(t0, min(ta, tb));
        t1 = min(t1, max(ta, tb));
    }
    if (outside || t1 <= t0) {
        ray.done = 1u;
        rays[id] = ray;
        return;
    }
    // The first cutting plane the ray meets inside the box ends it.
    var plane = -1.0;
    for (var p = 0u; p < frame.image.w; p++) {
        let axis = u32(frame.planes[p].x);
        let wp = (frame.planes[p].y + 0.5) * frame.spacing[axis];
        let t = (wp - eye[axis]) / d[axis];
        if (abs(d[axis]) > 1e-12 && t >= t0 && t < t1 && (plane < 0.0 || t < plane)) {
            plane = t;
        }
    }
    var t_end = t1;
    if (plane >= 0.0) {
        t_end = plane;
    }
    let mip = frame.flags.x == 1u;
    let iso = frame.flags.x == 2u;
    let iso_v = bitcast<f32>(frame.misc.z);
    let two = frame.flags.w == 2u;
    let rows = frame.atlas.w;
    var ta = ray.ta;
    if (ta < 0.0) {
        ta = t0;
    }
    var k = ray.k;
    var opaque = false;
    // Cell by cell: [ta, tb) in one cell of the cut, sampled on its level's grid.
    loop {
        if (ta >= t_end || opaque) {
            break;
        }
        let cell = cell_at(eye + ta * d, d);
        let lv = cell.lv;
        let step = frame.levels[lv].vs.w;
        // At least a nudge on, so that every cell moves the ray on.
        let tb = min(max(cell_exit(cell, eye, d), ta + nudge(ta)), t_end);
        if (k == NEW) {
            k = first(ta, t0, step);
        }
        let end = first(tb, t0, step);
        loop {
            if (k >= end) {
                break;
            }
            let t = t0 + (f32(k) + 0.5) * step;
            let u = voxel_of(lv, eye + t * d);
            let bi = brick_of(lv, u);
            let info = brick_info[frame.levels[lv].bricks.w + brick_flat(lv, bi)];
            var skippable = info.x == 0u;
            if (mip) {
                skippable = bitcast<f32>(info.y) <= ray.best;
            }
            if (iso) {
                // Not where the ray crosses into it: that crossing is sampled.
                let prev = ray.side % VALUE_UNKNOWN;
                skippable = info.x == EMPTY_SIDE
                    || (info.x != SPANS && (prev == NO_SIDE || prev == info.x));
            }
            if (frame.flags.z != 0u && skippable) {
                // The first sample at or past the exit (rounding that leaves it inside lands
                // here again and moves on by one).
                let ex = exit_of(lv, bi, eye, d);
                var next = end;
                if (ex < 1.0e38) {
                    next = max(first(ex, t0, step), k + 1u);
                }
                next = min(next, end);
                ray.skipped += next - k;
                if (iso) {
                    if (info.x == EMPTY_SIDE) {
                        ray.side = NO_SIDE;
                    } else {
                        ray.side = info.x + VALUE_UNKNOWN;
                        ray.prev_t = t0 + (f32(next - 1u) + 0.5) * step;
                    }
                }
                k = next;
                continue;
            }
            let a = sample(0u, lv, u);
            if (a.status == ABSENT) {
                suspend(id, ray, k, ta);
                return;
            }
            if (a.status == INVALID) {
                ray.taken += 1u;
                k += 1u;
                if (iso) {
                    ray.side = NO_SIDE;
                }
                continue;
            }
            if (iso) {
                var side = BELOW;
                if (a.v >= iso_v) {
                    side = ABOVE;
                }
                let prev = ray.side % VALUE_UNKNOWN;
                if (prev != NO_SIDE && prev != side) {
                    // Crossed: between the previous sample and this one, by linear
                    // interpolation (the previous value read now if the ray skipped past it).
                    var pv = ray.best;
                    var known = ray.side < VALUE_UNKNOWN;
                    if (!known) {
                        let ps = sample(0u, lv, voxel_of(lv, eye + ray.prev_t * d));
                        if (ps.status == ABSENT) {
                            suspend(id, ray, k, ta);
                            return;
                        }
                        known = ps.status == OK;
                        pv = ps.v;
                    }
                    var hit = t;
                    if (known && pv != a.v) {
                        hit = ray.prev_t + clamp((iso_v - pv) / (a.v - pv), 0.0, 1.0) * (t - ray.prev_t);
                    }
                    var c = vec4<f32>(colormap(intensity(iso_v)), 1.0);
                    let nr = normal(lv, voxel_of(lv, eye + hit * d));
                    if (nr.status == ABSENT) {
                        suspend(id, ray, k, ta);
                        return;
                    }
                    if (nr.status == OK) {
                        c = phong(c, nr.n);
                    }
                    ray.taken += 1u;
                    ray.rgba = c;
                    ray.prev_t = hit;
                    ray.side = ISO_HIT;
                    opaque = true;
                    break;
                }
                ray.best = a.v;
                ray.prev_t = t;
                ray.side = side;
                ray.taken += 1u;
                k += 1u;
                continue;
            }
            let i = intensity(a.v);
            if (mip) {
                ray.best = max(ray.best, i);
                ray.taken += 1u;
                k += 1u;
                continue;
            }
            var o = 0.0;
            if (two) {
                let s = sample(1u, lv, u);
                if (s.status == ABSENT) {
                    suspend(id, ray, k, ta);
                    return;
                }
                if (s.status == INVALID) {
                    ray.taken += 1u;
                    k += 1u;
                    continue;
                }
                o = clamp(s.v, 0.0, 1.0);
            }
            var row = 0u;
            if (rows > 1u) {
                row = bin(o);
            }
            var c = tables[(lv * rows + row) * BINS + bin(i)];
            if (c.w > 0.0 && frame.flags.y != 0u) {
                let nr = normal(lv, u);
                if (nr.status == ABSENT) {
                    suspend(id, ray, k, ta);
                    return;
                }
                if (nr.status == OK) {
                    c = phong(c, nr.n);
                }
            }
            ray.taken += 1u;
            k += 1u;
            if (c.w <= 0.0) {
                continue;
            }
            let weight = (1.0 - ray.rgba.w) * c.w;
            ray.rgba = vec4<f32>(ray.rgba.xyz + weight * c.xyz, ray.rgba.w + weight);
            if (ray.rgba.w > 0.995) {
                opaque = true;
                break;
            }
        }
        if (!opaque) {
            ta = tb;
            k = NEW;
        }
    }
    ray.k = k;
    ray.ta = ta;
    if (mip) {
        if (ray.best > -1.0e38) {
            ray.rgba = vec4<f32>(colormap(ray.best), 1.0);
        }
    } else if (plane >= 0.0 && !opaque) {
        // The cutting plane, opaque, coloured by its amplitude (at the level of its cell).
        let pp = eye + plane * d;
        let lv = cell_at(pp, d).lv;
        let a = sample(0u, lv, voxel_of(lv, pp));
        if (a.status == ABSENT) {
            suspend(id, ray, k, ta);
            return;
        }
        if (a.status == OK) {
            let cm = colormap(intensity(a.v));
            let weight = 1.0 - ray.rgba.w;
            ray.rgba = vec4<f32>(ray.rgba.xyz + weight * cm, 1.0);
        }
    }
    ray.done = 1u;
    rays[id] = ray;
}
