//! Ellipsoids and spheres, exactly: the mask as columns along the sample axis, each column's
//! sum two lookups in a prefix sum of its trace.
//!
//! A mask of radii (rx, ry, rz) has about π·rx·ry columns, so a voxel costs 2·π·rx·ry lookups
//! (the brute force: 4/3·π·rx·ry·rz), contiguous along the samples so they vectorise. Prefix
//! sums are u64 on fixed-point input: differences of wrapping u64 sums are exact, so the result
//! is bit-identical to every other exact kernel and independent of bricking.

use rayon::prelude::*;

use super::mask::Mask;
use super::scratch;

/// Sums of `field` (fixed-point integers in f64, full halo of the mask's radii) over the mask
/// around each interior voxel; returns the interior and its shape.
pub fn ellipsoid_sums(field: &[f64], shape: [usize; 3], mask: &Mask) -> (Vec<f64>, [usize; 3]) {
    let [rx, ry, rz] = mask.radii;
    let [ax, ay, az] = shape;
    let n = [ax - 2 * rx, ay - 2 * ry, az - 2 * rz];
    let mut out = scratch::take(n.iter().product());
    if n.contains(&0) {
        return (out, n);
    }
    // Prefix sums per trace: p[row][k] = Σ_{j<k} field[row][j].
    let stride = az + 1;
    let mut prefix = vec![0u64; ax * ay * stride];
    prefix
        .par_chunks_mut(stride)
        .zip(field.par_chunks(az))
        .for_each(|(p, row)| {
            let mut s = 0u64;
            p[0] = 0;
            for (k, &v) in row.iter().enumerate() {
                s = s.wrapping_add(v as u64);
                p[k + 1] = s;
            }
        });
    let columns = mask.columns();
    let [_, ny, nz] = n;
    out.par_chunks_mut(ny * nz)
        .enumerate()
        .for_each(|(x, oplane)| {
            let mut acc = vec![0u64; nz];
            for y in 0..ny {
                acc.iter_mut().for_each(|a| *a = 0);
                for &(dx, dy, h) in &columns {
                    let row =
                        ((x + rx) as isize + dx) as usize * ay + ((y + ry) as isize + dy) as usize;
                    let p = &prefix[row * stride..(row + 1) * stride];
                    // Output z covers field samples z + rz − h ..= z + rz + h.
                    let hi = &p[rz + h + 1..rz + h + 1 + nz];
                    let lo = &p[rz - h..rz - h + nz];
                    for ((a, &h), &l) in acc.iter_mut().zip(hi).zip(lo) {
                        *a = a.wrapping_add(h.wrapping_sub(l));
                    }
                }
                for (o, &a) in oplane[y * nz..(y + 1) * nz].iter_mut().zip(&acc) {
                    *o = a as f64;
                }
            }
        });
    (out, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occlusion::mask::MaskShape;

    #[test]
    fn equals_direct_sums_over_the_sphere() {
        let mask = Mask::new(MaskShape::Ellipsoid, [2, 3, 2]);
        let shape = [8, 9, 10];
        let f: Vec<f64> = (0..shape.iter().product::<usize>())
            .map(|i| ((i * 31) % 17) as f64)
            .collect();
        let (out, n) = ellipsoid_sums(&f, shape, &mask);
        for x in 0..n[0] {
            for y in 0..n[1] {
                for z in 0..n[2] {
                    let mut want = 0.0;
                    for dx in -2isize..=2 {
                        for dy in -3isize..=3 {
                            for dz in -2isize..=2 {
                                if mask.inside_ellipsoid([dx, dy, dz]) {
                                    let (i, j, k) = (
                                        (x as isize + 2 + dx) as usize,
                                        (y as isize + 3 + dy) as usize,
                                        (z as isize + 2 + dz) as usize,
                                    );
                                    want += f[(i * shape[1] + j) * shape[2] + k];
                                }
                            }
                        }
                    }
                    assert_eq!(out[(x * n[1] + y) * n[2] + z], want);
                }
            }
        }
    }
}
