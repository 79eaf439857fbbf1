//! CPU twin of `shaders/occlusion_conv.wgsl`: weighted window sums of width 2r + 1 along one
//! axis in f32, one line per invocation, over the box kernel's passes
//! ([`super::occlusion_box::passes`]: samples, then crosslines, then inlines). Three passes with
//! a Gaussian's (or a distance weight's) 1D weights make the separable 3D sums of
//! [`super::separable`], which sums in f64: the two differ by f32 rounding only.

use super::occlusion_box::{passes, Pass};

/// Invocation `line` of the shader's `convolve`, step for step.
pub fn convolve(pass: &Pass, line: usize, weights: &[f32], src: &[f32], dst: &mut [f32]) {
    let at = |x: u32| x as usize;
    let (u, v) = (line % at(pass.lines_u), line / at(pass.lines_u));
    let i0 = u * at(pass.in_u) + v * at(pass.in_v);
    let o0 = u * at(pass.out_u) + v * at(pass.out_v);
    let (step_in, r) = (at(pass.in_axis), at(pass.r));
    for k in 0..at(pass.len_out) {
        let mut s = 0f32;
        for (d, &w) in weights[..=2 * r].iter().enumerate() {
            s += w * src[i0 + (k + d) * step_in];
        }
        dst[o0 + k * at(pass.out_axis)] = s;
    }
}

/// The separable sums of `values` (C order, `dims`) with the 1D `weights` of each axis (x, y,
/// z; 2r + 1 each): dims − 2r of them, by the three passes as the GPU runs them.
pub fn conv_sums(values: &[f32], dims: [usize; 3], weights: [&[f32]; 3]) -> Vec<f32> {
    let r = weights.map(|w| w.len() / 2);
    let mut src = values.to_vec();
    for ((pass, len), axis) in passes(dims, r).into_iter().zip([2, 1, 0]) {
        let mut dst = vec![0f32; len];
        if len > 0 {
            for line in 0..pass.lines() {
                convolve(&pass, line, weights[axis], &src, &mut dst);
            }
        }
        src = dst;
    }
    src
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occlusion::separable::{separable, Pass as Cpu};

    #[test]
    fn the_twin_is_the_cpu_convolution_within_f32_rounding() {
        let dims = [7, 8, 11];
        let field: Vec<f64> = (0..dims.iter().product::<usize>())
            .map(|i| (i * 7919 % 101) as f64 / 100.0)
            .collect();
        let w: [Vec<f64>; 3] = [1, 2, 3].map(|r: isize| {
            (-r..=r)
                .map(|d| (-(d * d) as f64 / 4.5).exp())
                .collect::<Vec<_>>()
        });
        let (want, _) = separable(&field, dims, [0, 1, 2].map(|a| Cpu::Conv(&w[a])));
        let w32 = w
            .clone()
            .map(|w| w.iter().map(|&x| x as f32).collect::<Vec<_>>());
        let v32: Vec<f32> = field.iter().map(|&x| x as f32).collect();
        let got = conv_sums(&v32, dims, [&w32[0][..], &w32[1][..], &w32[2][..]]);
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (*g as f64 - w).abs() <= 1e-6 * w.abs().max(1.0),
                "{g} vs {w}"
            );
        }
    }
}
