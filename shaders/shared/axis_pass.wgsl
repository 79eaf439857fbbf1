// One pass along one axis of a 3D grid, as the box and convolution kernels run it (built on the
// CPU by src/occlusion/occlusion_box.rs `passes`): invocation i handles line
// (u, v) = (i % lines_u, i / lines_u); the line's first input voxel is u·in_u + v·in_v, its
// k-th is that + k·in_axis; outputs likewise with out_*; len_out outputs of window radius r.

struct Pass {
    lines_u: u32,
    lines_v: u32,
    in_u: u32,
    in_v: u32,
    in_axis: u32,
    out_u: u32,
    out_v: u32,
    out_axis: u32,
    len_out: u32,
    r: u32,
}
