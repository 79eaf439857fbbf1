//! CPU twin of `shaders/occlusion_box.wgsl`: window sums of width 2r + 1 along one axis of a
//! grid, one line per invocation, and three passes (samples, then crosslines, then inlines)
//! that make the box sums of the fixed-point visibility. The GPU host builds its passes'
//! uniforms here ([`passes`]), so the device and this twin run the same passes over the same
//! layouts; sums are u64, as the shader's emulated 64-bit integers, and exact.

/// One pass, word for word the shader's `Pass` uniform: invocation i handles line
/// (u, v) = (i % lines_u, i / lines_u), whose k-th input is u·in_u + v·in_v + k·in_axis and
/// k-th output u·out_u + v·out_v + k·out_axis, `len_out` outputs of window radius `r`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pass {
    pub lines_u: u32,
    pub lines_v: u32,
    pub in_u: u32,
    pub in_v: u32,
    pub in_axis: u32,
    pub out_u: u32,
    pub out_v: u32,
    pub out_axis: u32,
    pub len_out: u32,
    pub r: u32,
}

impl Pass {
    /// The uniform's words, in the shader's field order.
    pub fn words(&self) -> [u32; 10] {
        [
            self.lines_u,
            self.lines_v,
            self.in_u,
            self.in_v,
            self.in_axis,
            self.out_u,
            self.out_v,
            self.out_axis,
            self.len_out,
            self.r,
        ]
    }

    /// Invocations (lines) of the pass.
    pub fn lines(&self) -> usize {
        self.lines_u as usize * self.lines_v as usize
    }
}

/// The three passes over a grid of `dims` (C order) with radii `r`, each with the number of
/// values it writes: along the samples, then the crosslines, then the inlines, each axis
/// shrunk by 2r in turn. The last pass writes dims − 2r values.
pub fn passes(dims: [usize; 3], r: [usize; 3]) -> [(Pass, usize); 3] {
    let out = [0, 1, 2].map(|a| dims[a] - 2 * r[a]);
    let z = [dims[0], dims[1], out[2]];
    let y = [dims[0], out[1], out[2]];
    [(dims, 2, z), (z, 1, y), (y, 0, out)].map(|(gi, axis, go)| {
        let si = [gi[1] * gi[2], gi[2], 1];
        let so = [go[1] * go[2], go[2], 1];
        let others: Vec<usize> = (0..3).filter(|&d| d != axis).collect();
        let (u, v) = (others[1], others[0]); // u the faster of the two
        let pass = Pass {
            lines_u: gi[u] as u32,
            lines_v: gi[v] as u32,
            in_u: si[u] as u32,
            in_v: si[v] as u32,
            in_axis: si[axis] as u32,
            out_u: so[u] as u32,
            out_v: so[v] as u32,
            out_axis: so[axis] as u32,
            len_out: go[axis] as u32,
            r: r[axis] as u32,
        };
        (pass, go.iter().product())
    })
}

/// Invocation `line` of `pass`: the shader's `running_sum`, step for step.
pub fn running_sum(pass: &Pass, line: usize, src: &[u64], dst: &mut [u64]) {
    let at = |x: u32| x as usize;
    let (u, v) = (line % at(pass.lines_u), line / at(pass.lines_u));
    let i0 = u * at(pass.in_u) + v * at(pass.in_v);
    let o0 = u * at(pass.out_u) + v * at(pass.out_v);
    let (step_in, r) = (at(pass.in_axis), at(pass.r));
    let mut s = 0u64;
    for t in 0..=2 * r {
        s = s.wrapping_add(src[i0 + t * step_in]);
    }
    dst[o0] = s;
    for k in 1..at(pass.len_out) {
        s = s
            .wrapping_add(src[i0 + (k + 2 * r) * step_in])
            .wrapping_sub(src[i0 + (k - 1) * step_in]);
        dst[o0 + k * at(pass.out_axis)] = s;
    }
}

/// The box sums of radii `r` of `values` (C order, `dims`): dims − 2r of them, by the three
/// passes as the GPU runs them.
pub fn box_sums(values: &[u64], dims: [usize; 3], r: [usize; 3]) -> Vec<u64> {
    let mut src = values.to_vec();
    for (pass, len) in passes(dims, r) {
        let mut dst = vec![0u64; len];
        if len > 0 {
            for line in 0..pass.lines() {
                running_sum(&pass, line, &src, &mut dst);
            }
        }
        src = dst;
    }
    src
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_passes_give_the_box_sums() {
        let dims = [7, 6, 9];
        let values: Vec<u64> = (0..7 * 6 * 9)
            .map(|i| (i * 37 % 101) as u64 * 1000)
            .collect();
        for r in [[0, 0, 0], [1, 2, 3], [3, 2, 4]] {
            let sums = box_sums(&values, dims, r);
            let n = [0, 1, 2].map(|a| dims[a] - 2 * r[a]);
            assert_eq!(sums.len(), n.iter().product::<usize>());
            for x in 0..n[0] {
                for y in 0..n[1] {
                    for z in 0..n[2] {
                        let mut want = 0;
                        for i in x..=x + 2 * r[0] {
                            for j in y..=y + 2 * r[1] {
                                for k in z..=z + 2 * r[2] {
                                    want += values[(i * dims[1] + j) * dims[2] + k];
                                }
                            }
                        }
                        assert_eq!(
                            sums[(x * n[1] + y) * n[2] + z],
                            want,
                            "{r:?} at {x},{y},{z}"
                        );
                    }
                }
            }
        }
    }
}
