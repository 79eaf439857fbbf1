// The thesis's cached occlusion on the GPU (ch. 5.2), the baseline the box kernel is measured
// against: per-slice workgroups, each an 8×8 tile of output columns (crosslines × samples)
// swept along the inlines. At each step the workgroup loads the tile's entering and leaving
// sub-slices, with their halo, into workgroup memory (the visibility already mapped and
// quantised once, on the CPU, in f64), and every invocation carries its cached sum between
// slices: s += Σ entering face − Σ leaving face, each face (2ry + 1)·(2rz + 1) samples, O(r²)
// per voxel. Sums are emulated 64-bit integers (shared/int64.wgsl), the same integers as the
// CPU twin, the Integer cached sweep of src/occlusion/occlusion_cached.rs, so the CPU divides
// them into the same bits.
//
// Input: the haloed grid (ax, ay, az) in C order; output: (nx, ny, nz) = haloed − 2r. Faces
// larger than workgroup memory (r > 12) are summed from storage by `cached_sweep_global`.

// #include shared/int64.wgsl

struct Sweep {
    ax: u32,
    ay: u32,
    az: u32,
    nx: u32,
    ny: u32,
    nz: u32,
    rx: u32,
    ry: u32,
    rz: u32,
}

@group(0) @binding(0) var<uniform> sw: Sweep;
@group(0) @binding(1) var<storage, read> src: array<vec2<u32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec2<u32>>;

const TILE: u32 = 8u;
// One face of (TILE + 2r)² samples: r ≤ 12 fits. Entering face at 0, leaving at FACE.
const FACE: u32 = 1024u;
var<workgroup> faces: array<vec2<u32>, 2048>;

fn at(x: u32, y: u32, z: u32) -> u32 {
    return (x * sw.ay + y) * sw.az + z;
}

@compute @workgroup_size(8, 8, 1)
fn cached_sweep(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_id) l: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let z0 = wg.x * TILE;
    let y0 = wg.y * TILE;
    let oz = z0 + l.x;
    let oy = y0 + l.y;
    let live = oz < sw.nz && oy < sw.ny;
    let fw = TILE + 2u * sw.rz;
    let size = fw * (TILE + 2u * sw.ry);
    let span = 2u * sw.rx;
    var s = vec2<u32>(0u, 0u);
    for (var p = 0u; p < sw.ax; p++) {
        workgroupBarrier();
        for (var i = li; i < size; i += TILE * TILE) {
            let gy = y0 + i / fw;
            let gz = z0 + i % fw;
            var e = vec2<u32>(0u, 0u);
            var o = vec2<u32>(0u, 0u);
            if (gy < sw.ay && gz < sw.az) {
                e = src[at(p, gy, gz)];
                if (p > span) {
                    o = src[at(p - span - 1u, gy, gz)];
                }
            }
            faces[i] = e;
            faces[FACE + i] = o;
        }
        workgroupBarrier();
        if (live) {
            var add = vec2<u32>(0u, 0u);
            var sub = vec2<u32>(0u, 0u);
            for (var dy = 0u; dy <= 2u * sw.ry; dy++) {
                let row = (l.y + dy) * fw + l.x;
                for (var dz = 0u; dz <= 2u * sw.rz; dz++) {
                    add = add64(add, faces[row + dz]);
                    sub = add64(sub, faces[FACE + row + dz]);
                }
            }
            s = sub64(add64(s, add), sub);
            if (p >= span) {
                dst[((p - span) * sw.ny + oy) * sw.nz + oz] = s;
            }
        }
    }
}

// The same sweep with the faces read from storage: for masks whose faces outgrow workgroup
// memory.
@compute @workgroup_size(8, 8, 1)
fn cached_sweep_global(@builtin(global_invocation_id) g: vec3<u32>) {
    let oz = g.x;
    let oy = g.y;
    if (oz >= sw.nz || oy >= sw.ny) {
        return;
    }
    let span = 2u * sw.rx;
    var s = vec2<u32>(0u, 0u);
    for (var p = 0u; p < sw.ax; p++) {
        var add = vec2<u32>(0u, 0u);
        var sub = vec2<u32>(0u, 0u);
        for (var dy = 0u; dy <= 2u * sw.ry; dy++) {
            for (var dz = 0u; dz <= 2u * sw.rz; dz++) {
                add = add64(add, src[at(p, oy + dy, oz + dz)]);
                if (p > span) {
                    sub = add64(sub, src[at(p - span - 1u, oy + dy, oz + dz)]);
                }
            }
        }
        s = sub64(add64(s, add), sub);
        if (p >= span) {
            dst[((p - span) * sw.ny + oy) * sw.nz + oz] = s;
        }
    }
}
