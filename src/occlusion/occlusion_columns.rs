//! CPU twin of `shaders/occlusion_columns.wgsl`: ellipsoid and sphere sums as columns along the
//! sample axis, each column two lookups in its trace's prefix sum — `prefix_sum` one trace per
//! invocation, `column_sum` one output voxel per invocation, as the shader runs them. The GPU
//! host builds its uniform and column list here ([`Columns`]), so the device and this twin
//! read the same layout; sums are wrapping u64, as the shader's emulated 64-bit integers, and
//! exact: the same integers as [`super::ellipsoid`], the CPU's fast kernel.

use super::mask::Mask;

/// The shader's `Columns` uniform and its column list.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Columns {
    /// The haloed input's shape.
    pub dims: [usize; 3],
    /// The mask's radii (the output is `dims − 2·radii`).
    pub radii: [usize; 3],
    /// Per column: (dx·ay + dy, h), the trace's offset from the centre's and the half height.
    pub cols: Vec<[i32; 2]>,
}

impl Columns {
    /// The columns of `mask` over an input of shape `dims` (which carries the mask's halo).
    pub fn new(dims: [usize; 3], mask: &Mask) -> Columns {
        let ay = dims[1] as isize;
        let cols = mask
            .columns()
            .into_iter()
            .map(|(dx, dy, h)| [(dx * ay + dy) as i32, h as i32])
            .collect();
        Columns {
            dims,
            radii: mask.radii,
            cols,
        }
    }

    /// The output's shape.
    pub fn out(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.dims[a] - 2 * self.radii[a])
    }

    /// The uniform's words, in the shader's field order.
    pub fn words(&self) -> [u32; 10] {
        let [ax, ay, az] = self.dims;
        let [nx, ny, nz] = self.out();
        let [rx, ry, rz] = self.radii;
        [ax, ay, az, nx, ny, nz, rx, ry, rz, self.cols.len()].map(|w| w as u32)
    }

    /// Traces of the input (`prefix_sum`'s invocations).
    pub fn rows(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// Values of the prefix sums: `az + 1` a trace.
    pub fn prefix_len(&self) -> usize {
        self.rows() * (self.dims[2] + 1)
    }
}

/// Invocation `row` of the shader's `prefix_sum`.
pub fn prefix_sum(c: &Columns, row: usize, src: &[u64], dst: &mut [u64]) {
    let az = c.dims[2];
    let (i0, o0) = (row * az, row * (az + 1));
    let mut s = 0u64;
    dst[o0] = s;
    for k in 0..az {
        s = s.wrapping_add(src[i0 + k]);
        dst[o0 + k + 1] = s;
    }
}

/// Invocation `i` (an output voxel) of the shader's `column_sum`, step for step.
pub fn column_sum(c: &Columns, i: usize, prefix: &[u64], dst: &mut [u64]) {
    let [_, ay, az] = c.dims;
    let [_, ny, nz] = c.out();
    let [rx, ry, rz] = c.radii;
    let (z, y, x) = (i % nz, (i / nz) % ny, i / (nz * ny));
    let centre = ((x + rx) * ay + y + ry) as isize;
    let stride = az + 1;
    let mut acc = 0u64;
    for &[offset, h] in &c.cols {
        let h = h as usize;
        let p0 = (centre + offset as isize) as usize * stride + z + rz;
        acc = acc.wrapping_add(prefix[p0 + h + 1].wrapping_sub(prefix[p0 - h]));
    }
    dst[i] = acc;
}

/// The mask's sums of `values` (C order, `c.dims`): `c.out()` of them, by the two dispatches
/// as the GPU runs them.
pub fn column_sums(values: &[u64], c: &Columns) -> Vec<u64> {
    let mut prefix = vec![0u64; c.prefix_len()];
    for row in 0..c.rows() {
        prefix_sum(c, row, values, &mut prefix);
    }
    let n: usize = c.out().iter().product();
    let mut out = vec![0u64; n];
    for i in 0..n {
        column_sum(c, i, &prefix, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occlusion::ellipsoid::ellipsoid_sums;
    use crate::occlusion::mask::MaskShape;

    #[test]
    fn the_twin_gives_the_cpu_kernel_integers() {
        for radii in [[2, 3, 2], [0, 2, 4], [3, 3, 0], [1, 1, 1]] {
            let mask = Mask::new(MaskShape::Ellipsoid, radii);
            let dims = [0, 1, 2].map(|a| 5 + 2 * radii[a]);
            let values: Vec<u64> = (0..dims.iter().product::<usize>())
                .map(|i| (i as u64 * 7919 % 1013) << 40)
                .collect();
            let field: Vec<f64> = values.iter().map(|&v| v as f64).collect();
            let (want, n) = ellipsoid_sums(&field, dims, &mask);
            let c = Columns::new(dims, &mask);
            assert_eq!(c.out(), n);
            let got = column_sums(&values, &c);
            assert!(
                got.iter().zip(&want).all(|(g, w)| *g as f64 == *w),
                "{radii:?}"
            );
        }
    }
}
