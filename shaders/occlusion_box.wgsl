// Box occlusion sums on the GPU: one running window sum of width 2r + 1 along one axis of a
// 3D grid, exact in emulated 64-bit integers (shared/int64.wgsl). Three dispatches (samples,
// crosslines, inlines) give the box sums of the fixed-point visibility; every partial sum is an
// integer below 2^53, the same integers as every exact CPU kernel, which the CPU then divides.
// CPU twin: src/occlusion/occlusion_box.rs (the same passes, built there for both).
//
// Invocation i handles line (u, v) = (i % lines_u, i / lines_u); the line's first input voxel
// is u·in_u + v·in_v, its k-th is that + k·in_axis; outputs likewise with out_*.

// #include shared/int64.wgsl

// #include shared/axis_pass.wgsl

@group(0) @binding(0) var<uniform> pass_: Pass;
@group(0) @binding(1) var<storage, read> src: array<vec2<u32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec2<u32>>;

@compute @workgroup_size(64)
fn running_sum(@builtin(global_invocation_id) id: vec3<u32>) {
    let line = id.x + id.y * 65535u * 64u;
    if (line >= pass_.lines_u * pass_.lines_v) {
        return;
    }
    let u = line % pass_.lines_u;
    let v = line / pass_.lines_u;
    let i0 = u * pass_.in_u + v * pass_.in_v;
    let o0 = u * pass_.out_u + v * pass_.out_v;
    var s = vec2<u32>(0u, 0u);
    for (var t = 0u; t <= 2u * pass_.r; t++) {
        s = add64(s, src[i0 + t * pass_.in_axis]);
    }
    dst[o0] = s;
    for (var k = 1u; k < pass_.len_out; k++) {
        s = sub64(add64(s, src[i0 + (k + 2u * pass_.r) * pass_.in_axis]), src[i0 + (k - 1u) * pass_.in_axis]);
        dst[o0 + k * pass_.out_axis] = s;
    }
}
