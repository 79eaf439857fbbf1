// Ellipsoid and sphere occlusion sums on the GPU, exact: the mask as columns along the sample
// axis, each column's sum two lookups in a prefix sum of its trace. Two dispatches:
// `prefix_sum` (one invocation per trace of the haloed input: p[k] = Σ_{j<k} v[j], az + 1
// values a trace) and `column_sum` (one invocation per output voxel: Σ over the mask's columns
// of p[z + rz + h + 1] − p[z + rz − h]). Sums are emulated 64-bit integers that wrap as u64
// (shared/int64.wgsl): differences of wrapping prefix sums are exact, so the result is the
// same integers as every exact CPU kernel. CPU twin: src/occlusion/occlusion_columns.rs.

// #include shared/int64.wgsl

struct Columns {
    // The haloed input's shape (inlines, crosslines, samples).
    ax: u32,
    ay: u32,
    az: u32,
    // The output's shape: the input less 2·r on each axis.
    nx: u32,
    ny: u32,
    nz: u32,
    rx: u32,
    ry: u32,
    rz: u32,
    // Columns in `cols`.
    count: u32,
}

@group(0) @binding(0) var<uniform> u: Columns;
@group(0) @binding(1) var<storage, read> src: array<vec2<u32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec2<u32>>;
// Each column: (its trace's offset dx·ay + dy from the centre's, its half height h).
@group(0) @binding(3) var<storage, read> cols: array<vec2<i32>>;

fn invocation(id: vec3<u32>) -> u32 {
    return id.x + id.y * 65535u * 64u;
}

@compute @workgroup_size(64)
fn prefix_sum(@builtin(global_invocation_id) id: vec3<u32>) {
    let row = invocation(id);
    if (row >= u.ax * u.ay) {
        return;
    }
    let i0 = row * u.az;
    let o0 = row * (u.az + 1u);
    var s = vec2<u32>(0u, 0u);
    dst[o0] = s;
    for (var k = 0u; k < u.az; k++) {
        s = add64(s, src[i0 + k]);
        dst[o0 + k + 1u] = s;
    }
}

@compute @workgroup_size(64)
fn column_sum(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = invocation(id);
    if (i >= u.nx * u.ny * u.nz) {
        return;
    }
    let z = i % u.nz;
    let y = (i / u.nz) % u.ny;
    let x = i / (u.nz * u.ny);
    let centre = i32((x + u.rx) * u.ay + y + u.ry);
    let stride = u.az + 1u;
    var acc = vec2<u32>(0u, 0u);
    for (var c = 0u; c < u.count; c++) {
        let col = cols[c];
        let h = u32(col.y);
        let p0 = u32(centre + col.x) * stride + z + u.rz;
        acc = add64(acc, sub64(src[p0 + h + 1u], src[p0 - h]));
    }
    dst[i] = acc;
}
