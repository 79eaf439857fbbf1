#version 300 es
// The page's raycaster (WebGL2, GLSL ES 3.0): one fragment per pixel marches its ray through
// the page's brick pool exactly as `raycast.wgsl` does, step for step, and as its CPU twin
// `src/render/raycast.rs` (`Tracer::trace`): through the clip box cell by cell of the LOD cut
// (`cell_at`, the CPU's `Cut::cell_at`), each cell sampled on its level's grid
// t0 + (k + ½)·step, bricks the TF leaves transparent jumped over, trilinear samples with the
// CPU's corner rules, front-to-back compositing with the level's step-corrected table, Phong
// shading from central differences, maximum intensity projection, the first crossing of an
// iso value, and the first opaque cutting plane.
//
// A fragment cannot scatter, so the ray's state lives in three RGBA32F textures drawn in
// ping-pong: each pass reads the previous state and writes the next. A sample that needs a
// brick that is not resident suspends the ray (`uFlags.w` 0) and writes the level-voxel
// position of that sample to the feedback target; the page streams in every brick of the
// 6-voxel window around it (what the sample, its normal and the iso crossing before it read)
// and draws again, until no ray is suspended. In an interim frame (`uFlags.w` 1, drawn while
// bricks stream or the camera moves) a missing brick is read as invalid instead, so one pass
// completes every ray at the levels that are resident.
//
// Invalid voxels are NaN in the bricks, tested by their bits.
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp usampler2D;
precision highp sampler3D;

uniform sampler3D uAtlas;      // the pool: slots of brick³ voxels (x samples, y crosslines, z inlines)
uniform usampler2D uPage;      // per volume and brick of every level: the slot, MISSING or EMPTY
uniform sampler2D uInfo;       // per amplitude brick of every level: (flag, largest intensity)
uniform usampler2D uCut;       // per brick of the cut's finest level: its cell's level less the finest
uniform sampler2D uTables;     // 256 wide: per level drawn its TF rows, then the colour map
uniform sampler2D uState0;     // rgba
uniform sampler2D uState1;     // ta (< 0: not started), k (< 0: NEW), best, prev_t
uniform sampler2D uState2;     // side, done, taken, skipped

uniform vec4 uEye;             // xyz; w: tan(fov / 2)
uniform vec4 uForward;         // xyz; w: width / height
uniform vec4 uRight;           // xyz; w: ε, the nudge that finds the cell a ray enters
uniform vec4 uUp;              // xyz; w: intensity offset lo
uniform vec4 uClipLo;          // the clip box in world units; w: intensity scale
uniform vec4 uClipHi;
uniform vec4 uSpacing;         // level-0 voxel size; w: the iso value
uniform vec4 uCell;            // world size of a brick of the cut's finest level
uniform uvec4 uCutN;           // bricks of the cut's finest level per axis; w: levels drawn
uniform uvec4 uImage;          // width, height, -, number of planes
uniform uvec4 uFlags;          // mode (0 composite, 1 MIP, 2 iso), shading, skip, interim
uniform uvec4 uAtlasN;         // slots per atlas axis; w: TF rows (1 or 256)
uniform uvec4 uTile;           // the pixels of this pass: [x0, x1) × [y0, y1) as (x0, y0, x1, y1)
uniform uvec4 uMisc;           // x: brick size; y: page entries per volume; z: volumes (1 or 2);
                               // w: a slot's edge (the brick size, + 1 with the bricks' apron)
uniform vec4 uPlanes[8];       // axis, position in level-0 voxels
uniform uvec4 uLvShape[16];    // the cut's levels, finest first: voxels per axis
uniform uvec4 uLvBricks[16];   // bricks per axis; w: the level's first page entry
uniform vec4 uLvVs[16];        // voxel size per axis; w: the sample step

layout(location = 0) out vec4 oRgba;
layout(location = 1) out vec4 oS1;
layout(location = 2) out vec4 oS2;
layout(location = 3) out vec4 oFeedback;

const uint MISSING = 0xffffffffu;
const uint EMPTY = 0xfffffffeu;
const uint BINS = 256u;
const float LOWEST = -3.0e38;
const uint NEW = 0xffffffffu;
const uint BELOW = 0u;
const uint SPANS = 1u;
const uint ABOVE = 2u;
const uint EMPTY_SIDE = 3u;
const uint NO_SIDE = 4u;
const uint VALUE_UNKNOWN = 16u;
const uint ISO_HIT = 8u;
const uint OK = 0u;
const uint INVALID = 1u;
const uint ABSENT = 2u;
// Table rows are this wide (2D textures hold linear arrays).
const uint ROW = 2048u;

struct Sample { float v; uint status; };

// The ray's state as it marches.
vec4 rgba;
float best;
float prevT;
uint side;
float taken;
float skipped;
// The position (level voxels) and level of the sample a suspended ray waits at.
vec4 waiting;

bool finite_(float v) {
    return (floatBitsToUint(v) & 0x7f800000u) != 0x7f800000u;
}

ivec2 linear(uint i) {
    return ivec2(int(i % ROW), int(i / ROW));
}

uint brickFlat(uint lv, uvec3 b) {
    uvec4 n = uLvBricks[lv];
    return (b.x * n.y + b.y) * n.z + b.z;
}

ivec3 slotOrigin(uint slot) {
    uvec4 a = uAtlasN;
    return ivec3(uvec3(slot % a.x, (slot / a.x) % a.y, slot / (a.x * a.y)) * uMisc.w);
}

// The page entry of brick b of level lv of volume vol.
uint lookup(uint vol, uint lv, uvec3 b) {
    uint entry = vol * uMisc.y + uLvBricks[lv].w + brickFlat(lv, b);
    uint p = texelFetch(uPage, linear(entry), 0).x;
    // An interim frame reads what is missing as invalid.
    if (p == MISSING && uFlags.w != 0u) {
        return EMPTY;
    }
    return p;
}

float texel(uint p, uvec3 l) {
    return texelFetch(uAtlas, slotOrigin(p) + ivec3(l.z, l.y, l.x), 0).x;
}

Sample voxel(uint vol, uint lv, uvec3 p) {
    uint b = uMisc.x;
    uvec3 idx = p / b;
    uint e = lookup(vol, lv, idx);
    if (e == MISSING) return Sample(0.0, ABSENT);
    if (e == EMPTY) return Sample(0.0, INVALID);
    float v = texel(e, p - idx * b);
    if (!finite_(v)) return Sample(0.0, INVALID);
    return Sample(v, OK);
}

float trilinear(float c[8], vec3 f) {
    float x0 = mix(mix(c[0], c[1], f.z), mix(c[2], c[3], f.z), f.y);
    float x1 = mix(mix(c[4], c[5], f.z), mix(c[6], c[7], f.z), f.y);
    return mix(x0, x1, f.x);
}

// A trilinear sample of level lv at continuous voxel coordinates u, with the CPU's rules
// (`Reader::sample`); absent when a corner's brick is not resident (and `waiting` says where).
// Where slots hold bricks with their apron, every sample's corners are in its cell's slot.
Sample sampleAt(uint vol, uint lv, vec3 u) {
    uvec3 n = uLvShape[lv].xyz;
    uint b = uMisc.x;
    uvec3 base = uvec3(0u);
    vec3 f = vec3(0.0);
    for (int a = 0; a < 3; a++) {
        float x = clamp(u[a], 0.0, float(n[a] - 1u));
        uint i = min(uint(x), max(n[a], 2u) - 2u);
        base[a] = i;
        if (n[a] > 1u) f[a] = x - float(i);
    }
    uvec3 idx = base / b;
    uvec3 hi = base + uvec3(1u);
    bool crossing = any(greaterThanEqual(hi, (idx + uvec3(1u)) * b));
    bool inside = (uMisc.w > b || !crossing) && all(lessThan(hi, n));
    float c[8];
    Sample s = Sample(0.0, OK);
    if (inside) {
        uint e = lookup(vol, lv, idx);
        if (e == MISSING) s.status = ABSENT;
        else if (e == EMPTY) return Sample(0.0, INVALID);
        else {
            uvec3 l = base - idx * b;
            for (uint k = 0u; k < 8u; k++) {
                uvec3 d = uvec3(k >> 2u, (k >> 1u) & 1u, k & 1u);
                bool w = (d.x == 0u || f.x > 0.0) && (d.y == 0u || f.y > 0.0) && (d.z == 0u || f.z > 0.0);
                c[k] = 0.0;
                // Across bricks (from the apron) a corner of weight 0 is not read.
                if (!w && crossing) continue;
                c[k] = texel(e, l + d);
                if (!finite_(c[k])) return Sample(0.0, INVALID);
            }
        }
    } else {
        for (uint k = 0u; k < 8u; k++) {
            uvec3 d = uvec3(k >> 2u, (k >> 1u) & 1u, k & 1u);
            uvec3 p = min(base + d, n - uvec3(1u));
            bool w = (d.x == 0u || f.x > 0.0) && (d.y == 0u || f.y > 0.0) && (d.z == 0u || f.z > 0.0);
            c[k] = 0.0;
            if (w) {
                Sample v = voxel(vol, lv, p);
                if (v.status == INVALID) return Sample(0.0, INVALID);
                if (v.status == ABSENT) s.status = ABSENT;
                c[k] = v.v;
            }
        }
    }
    if (s.status == ABSENT) {
        waiting = vec4(u, float(lv));
        return s;
    }
    return Sample(trilinear(c, f), OK);
}

float intensity(float v) {
    return clamp((v - uUp.w) * uClipLo.w, 0.0, 1.0);
}

uint binOf(float x) {
    return uint(clamp(int(x * float(BINS)), 0, int(BINS) - 1));
}

vec4 table(uint i) {
    return texelFetch(uTables, ivec2(int(i % BINS), int(i / BINS)), 0);
}

// The colour map at t in [0, 1], linear between its 256 entries.
vec3 colormap(float t) {
    uint base = uCutN.w * uAtlasN.w * BINS;
    float x = clamp(t, 0.0, 1.0) * float(BINS - 1u);
    uint i = min(uint(x), BINS - 2u);
    return mix(table(base + i).xyz, table(base + i + 1u).xyz, x - float(i));
}

uvec3 brickOf(uint lv, vec3 u) {
    uvec3 n = uLvShape[lv].xyz;
    uvec3 bi = uvec3(0u);
    for (int a = 0; a < 3; a++) {
        float x = clamp(u[a], 0.0, float(n[a] - 1u));
        bi[a] = min(uint(x) / uMisc.x, uLvBricks[lv][a] - 1u);
    }
    return bi;
}

float exitOf(uint lv, uvec3 bi, vec3 eye, vec3 d) {
    uint b = uMisc.x;
    uvec4 nb = uLvBricks[lv];
    vec4 vs = uLvVs[lv];
    float t = 3.0e38;
    for (int a = 0; a < 3; a++) {
        if (abs(d[a]) < 1e-12) continue;
        float edge = -1.0;
        if (d[a] > 0.0) {
            if (bi[a] + 1u < nb[a]) edge = float((bi[a] + 1u) * b);
        } else if (bi[a] > 0u) {
            edge = float(bi[a] * b);
        }
        if (edge >= 0.0) t = min(t, ((edge + 0.5) * vs[a] - eye[a]) / d[a]);
    }
    return t;
}

vec3 voxelOf(uint lv, vec3 w) {
    return w / uLvVs[lv].xyz - vec3(0.5);
}

struct Cell { uint lv; vec3 lo; vec3 hi; };

float nudge(float x) {
    return uRight.w + abs(x) * (1.0 / 1048576.0);
}

Cell cellAt(vec3 p, vec3 d) {
    uvec3 nb = uCutN.xyz;
    uvec3 i = uvec3(0u);
    for (int a = 0; a < 3; a++) {
        float q = p[a] + nudge(p[a]) * sign(d[a]);
        i[a] = min(uint(max(floor(q / uCell[a]), 0.0)), nb[a] - 1u);
    }
    uint lv = texelFetch(uCut, linear((i.x * nb.y + i.y) * nb.z + i.z), 0).x;
    vec3 size = uCell.xyz * float(1u << lv);
    vec3 b = vec3(i >> uvec3(lv));
    return Cell(lv, b * size, (b + vec3(1.0)) * size);
}

float cellExit(Cell c, vec3 eye, vec3 d) {
    float t = 3.0e38;
    for (int a = 0; a < 3; a++) {
        if (abs(d[a]) < 1e-12) continue;
        float face = d[a] > 0.0 ? c.hi[a] : c.lo[a];
        t = min(t, (face - eye[a]) / d[a]);
    }
    return t;
}

vec4 phong(vec4 c, vec3 n) {
    float nl = abs(dot(n, -uForward.xyz));
    float f = 0.3 + 0.7 * nl;
    float spec = 0.25 * pow(nl, 24.0);
    return vec4(min(c.xyz * f + vec3(spec), vec3(1.0)), c.w);
}

// The unit gradient at u (central differences): status OK, INVALID (flat or invalid:
// unshaded) or ABSENT.
uint normalAt(uint lv, vec3 u, out vec3 n) {
    vec3 g = vec3(0.0);
    bool absent = false;
    n = g;
    for (int a = 0; a < 3; a++) {
        vec3 lo = u;
        vec3 hi = u;
        lo[a] -= 1.0;
        hi[a] += 1.0;
        Sample l = sampleAt(0u, lv, lo);
        if (l.status == INVALID) return INVALID;
        Sample h = sampleAt(0u, lv, hi);
        if (h.status == INVALID) return INVALID;
        if (l.status == ABSENT || h.status == ABSENT) absent = true;
        else g[a] = (h.v - l.v) / (2.0 * uLvVs[lv][a]);
    }
    if (absent) return ABSENT;
    float len = length(g);
    if (len > 0.0) {
        n = g / len;
        return OK;
    }
    return INVALID;
}

uint firstAt(float t, float t0, float step) {
    return uint(max(ceil((t - t0) / step - 0.5), 0.0));
}

void save(float ta, uint k, float done) {
    oRgba = rgba;
    oS1 = vec4(ta, k == NEW ? -1.0 : float(k), best, prevT);
    oS2 = vec4(float(side), done, taken, skipped);
    oFeedback = waiting;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    // Rows from the top, as the CPU's image.
    uvec2 gid = uvec2(uint(px.x), uImage.y - 1u - uint(px.y));
    rgba = texelFetch(uState0, px, 0);
    vec4 s1 = texelFetch(uState1, px, 0);
    vec4 s2 = texelFetch(uState2, px, 0);
    best = s1.z;
    prevT = s1.w;
    side = uint(s2.x);
    taken = s2.z;
    skipped = s2.w;
    waiting = vec4(-1.0);
    uint k = s1.y < 0.0 ? NEW : uint(s1.y);
    bool inTile = gid.x >= uTile.x && gid.y >= uTile.y && gid.x < uTile.z && gid.y < uTile.w;
    if (s2.y != 0.0 || !inTile) {
        save(s1.x, k, s2.y);
        return;
    }
    vec3 eye = uEye.xyz;
    float sx = (2.0 * (float(gid.x) + 0.5) / float(uImage.x) - 1.0) * uEye.w * uForward.w;
    float sy = (1.0 - 2.0 * (float(gid.y) + 0.5) / float(uImage.y)) * uEye.w;
    vec3 d = normalize(uForward.xyz + sx * uRight.xyz + sy * uUp.xyz);
    float t0 = 0.0;
    float t1 = 3.0e38;
    bool outside = false;
    for (int a = 0; a < 3; a++) {
        float lo = uClipLo[a];
        float hi = uClipHi[a];
        if (abs(d[a]) < 1e-12) {
            if (eye[a] < lo || eye[a] >= hi) outside = true;
            continue;
        }
        float ta = (lo - eye[a]) / d[a];
        float tb = (hi - eye[a]) / d[a];
        t0 = max(t0, min(ta, tb));
        t1 = min(t1, max(ta, tb));
    }
    if (outside || t1 <= t0) {
        save(s1.x, k, 1.0);
        return;
    }
    float plane = -1.0;
    for (uint p = 0u; p < uImage.w; p++) {
        uint axis = uint(uPlanes[p].x);
        float wp = (uPlanes[p].y + 0.5) * uSpacing[axis];
        float t = (wp - eye[axis]) / d[axis];
        if (abs(d[axis]) > 1e-12 && t >= t0 && t < t1 && (plane < 0.0 || t < plane)) plane = t;
    }
    float tEnd = plane >= 0.0 ? plane : t1;
    bool mip = uFlags.x == 1u;
    bool iso = uFlags.x == 2u;
    float isoV = uSpacing.w;
    bool two = uMisc.z == 2u;
    uint rows = uAtlasN.w;
    float ta = s1.x < 0.0 ? t0 : s1.x;
    bool opaque = false;
    for (int guard = 0; guard < 1000000; guard++) {
        if (ta >= tEnd || opaque) break;
        Cell cell = cellAt(eye + ta * d, d);
        uint lv = cell.lv;
        float step = uLvVs[lv].w;
        float tb = min(max(cellExit(cell, eye, d), ta + nudge(ta)), tEnd);
        if (k == NEW) k = firstAt(ta, t0, step);
        uint end = firstAt(tb, t0, step);
        while (k < end) {
            float t = t0 + (float(k) + 0.5) * step;
            vec3 u = voxelOf(lv, eye + t * d);
            uvec3 bi = brickOf(lv, u);
            vec4 info = texelFetch(uInfo, linear(uLvBricks[lv].w + brickFlat(lv, bi)), 0);
            uint flag = uint(info.x);
            bool skippable = flag == 0u;
            if (mip) skippable = info.y <= best;
            if (iso) {
                uint prev = side % VALUE_UNKNOWN;
                skippable = flag == EMPTY_SIDE || (flag != SPANS && (prev == NO_SIDE || prev == flag));
            }
            if (uFlags.z != 0u && skippable) {
                float ex = exitOf(lv, bi, eye, d);
                uint next = end;
                if (ex < 1.0e38) next = max(firstAt(ex, t0, step), k + 1u);
                next = min(next, end);
                skipped += float(next - k);
                if (iso) {
                    if (flag == EMPTY_SIDE) side = NO_SIDE;
                    else {
                        side = flag + VALUE_UNKNOWN;
                        prevT = t0 + (float(next - 1u) + 0.5) * step;
                    }
                }
                k = next;
                continue;
            }
            Sample a = sampleAt(0u, lv, u);
            if (a.status == ABSENT) {
                save(ta, k, 0.0);
                return;
            }
            if (a.status == INVALID) {
                taken += 1.0;
                k += 1u;
                if (iso) side = NO_SIDE;
                continue;
            }
            if (iso) {
                uint sd = a.v >= isoV ? ABOVE : BELOW;
                uint prev = side % VALUE_UNKNOWN;
                if (prev != NO_SIDE && prev != sd) {
                    float pv = best;
                    bool known = side < VALUE_UNKNOWN;
                    if (!known) {
                        Sample ps = sampleAt(0u, lv, voxelOf(lv, eye + prevT * d));
                        if (ps.status == ABSENT) {
                            save(ta, k, 0.0);
                            return;
                        }
                        known = ps.status == OK;
                        pv = ps.v;
                    }
                    float hit = t;
                    if (known && pv != a.v) hit = prevT + clamp((isoV - pv) / (a.v - pv), 0.0, 1.0) * (t - prevT);
                    vec4 c = vec4(colormap(intensity(isoV)), 1.0);
                    vec3 nr;
                    uint ns = normalAt(lv, voxelOf(lv, eye + hit * d), nr);
                    if (ns == ABSENT) {
                        save(ta, k, 0.0);
                        return;
                    }
                    if (ns == OK) c = phong(c, nr);
                    taken += 1.0;
                    rgba = c;
                    prevT = hit;
                    side = ISO_HIT;
                    opaque = true;
                    break;
                }
                best = a.v;
                prevT = t;
                side = sd;
                taken += 1.0;
                k += 1u;
                continue;
            }
            float i = intensity(a.v);
            if (mip) {
                best = max(best, i);
                taken += 1.0;
                k += 1u;
                continue;
            }
            float o = 0.0;
            if (two) {
                Sample s = sampleAt(1u, lv, u);
                if (s.status == ABSENT) {
                    save(ta, k, 0.0);
                    return;
                }
                if (s.status == INVALID) {
                    taken += 1.0;
                    k += 1u;
                    continue;
                }
                o = clamp(s.v, 0.0, 1.0);
            }
            uint row = rows > 1u ? binOf(o) : 0u;
            vec4 c = table((lv * rows + row) * BINS + binOf(i));
            if (c.w > 0.0 && uFlags.y != 0u) {
                vec3 nr;
                uint ns = normalAt(lv, u, nr);
                if (ns == ABSENT) {
                    save(ta, k, 0.0);
                    return;
                }
                if (ns == OK) c = phong(c, nr);
            }
            taken += 1.0;
            k += 1u;
            if (c.w <= 0.0) continue;
            float weight = (1.0 - rgba.w) * c.w;
            rgba = vec4(rgba.xyz + weight * c.xyz, rgba.w + weight);
            if (rgba.w > 0.995) {
                opaque = true;
                break;
            }
        }
        if (!opaque) {
            ta = tb;
            k = NEW;
        }
    }
    if (mip) {
        if (best > -1.0e38) rgba = vec4(colormap(best), 1.0);
    } else if (plane >= 0.0 && !opaque) {
        vec3 pp = eye + plane * d;
        uint lv = cellAt(pp, d).lv;
        Sample a = sampleAt(0u, lv, voxelOf(lv, pp));
        if (a.status == ABSENT) {
            save(ta, k, 0.0);
            return;
        }
        if (a.status == OK) {
            vec3 cm = colormap(intensity(a.v));
            float weight = 1.0 - rgba.w;
            rgba = vec4(rgba.xyz + weight * cm, 1.0);
        }
    }
    save(ta, k, 1.0);
}
