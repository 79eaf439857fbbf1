// Gaussian (and distance-weighted) occlusion sums on the GPU: a weighted window sum of width
// 2r + 1 along one axis of a 3D grid, in f32; three dispatches (samples, crosslines, inlines)
// make the separable 3D sums. The passes' layout is the box kernel's (occlusion_box.wgsl, the
// same uniform, built by src/occlusion/occlusion_box.rs); each output is summed in the same
// order, d = 0 ..= 2r, so it does not depend on where a tile starts. Not exact (the CPU's
// separable convolution is f64): the error is measured in tests/occlusion_gpu.rs.
// CPU twin: src/occlusion/occlusion_conv.rs.

// #include shared/axis_pass.wgsl

@group(0) @binding(0) var<uniform> pass_: Pass;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
// The pass's 2r + 1 weights, the centre in the middle.
@group(0) @binding(3) var<storage, read> weights: array<f32>;

@compute @workgroup_size(64)
fn convolve(@builtin(global_invocation_id) id: vec3<u32>) {
    let line = id.x + id.y * 65535u * 64u;
    if (line >= pass_.lines_u * pass_.lines_v) {
        return;
    }
    let u = line % pass_.lines_u;
    let v = line / pass_.lines_u;
    let i0 = u * pass_.in_u + v * pass_.in_v;
    let o0 = u * pass_.out_u + v * pass_.out_v;
    for (var k = 0u; k < pass_.len_out; k++) {
        var s = 0.0;
        for (var d = 0u; d <= 2u * pass_.r; d++) {
            s += weights[d] * src[i0 + (k + d) * pass_.in_axis];
        }
        dst[o0 + k * pass_.out_axis] = s;
    }
}
