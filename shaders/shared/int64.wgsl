// Unsigned 64-bit integers emulated in vec2<u32> (low word, high word), so that no kernel needs
// SHADER_INT64. The occlusion kernels' sums are integers below 2^53 (the fixed-point visibility
// of src/occlusion/prepare.rs); their CPU twins add the same integers in f64 or u64, exactly.
// Kernels include it by an include line, resolved by src/gpu/shaders.rs.

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    let carry = select(0u, 1u, lo < a.x);
    return vec2<u32>(lo, a.y + b.y + carry);
}

fn sub64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let borrow = select(0u, 1u, a.x < b.x);
    return vec2<u32>(a.x - b.x, a.y - b.y - borrow);
}
