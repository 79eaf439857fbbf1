//! The reference: every mask voxel of every output voxel, summed in f64 (any mask, any
//! weights). Voxels outside the field are not sampled (they are outside the volume or beyond
//! the halo, and count as invalid).

use rayon::prelude::*;

use super::mask::Mask;

/// Output window: voxel (0,0,0) of the output is voxel `offset` of the field; `shape` voxels.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    pub offset: [usize; 3],
    pub shape: [usize; 3],
}

/// The mask as (dx, dy, dz, numerator weight, divisor weight), zero weights dropped.
pub fn offsets(mask: &Mask) -> Vec<([isize; 3], f64, f64)> {
    let r = mask.radii.map(|r| r as isize);
    let mut out = Vec::new();
    for dx in -r[0]..=r[0] {
        for dy in -r[1]..=r[1] {
            for dz in -r[2]..=r[2] {
                let (wn, wd) = mask.weights([dx, dy, dz]);
                if wd > 0.0 {
                    out.push(([dx, dy, dz], wn, wd));
                }
            }
        }
    }
    out
}

/// Σ w_n·v and (with `valid`) Σ w_d·valid over the mask, for every voxel of the window.
/// Returns (numerators, divisors or empty, samples taken).
pub fn brute_sums(
    v: &[f64],
    valid: Option<&[f64]>,
    shape: [usize; 3],
    window: Window,
    mask: &Mask,
) -> (Vec<f64>, Vec<f64>, u64) {
    let offs = offsets(mask);
    let [wx, wy, wz] = window.shape;
    let plane = wy * wz;
    let mut num = vec![0.0; wx * plane];
    let mut den = vec![0.0; if valid.is_some() { wx * plane } else { 0 }];
    let den_planes: Vec<&mut [f64]> = if valid.is_some() {
        den.chunks_mut(plane.max(1)).collect()
    } else {
        (0..wx).map(|_| <&mut [f64]>::default()).collect()
    };
    let samples: u64 = num
        .par_chunks_mut(plane.max(1))
        .zip(den_planes.into_par_iter())
        .enumerate()
        .map(|(x, (nplane, dplane))| {
            let mut taken = 0u64;
            let cx = (window.offset[0] + x) as isize;
            for y in 0..wy {
                let cy = (window.offset[1] + y) as isize;
                for z in 0..wz {
                    let cz = (window.offset[2] + z) as isize;
                    let (mut n, mut d) = (0.0f64, 0.0f64);
                    for &(o, wn, wd) in &offs {
                        let p = [cx + o[0], cy + o[1], cz + o[2]];
                        if (0..3).any(|a| p[a] < 0 || p[a] >= shape[a] as isize) {
                            continue;
                        }
                        let i =
                            (p[0] as usize * shape[1] + p[1] as usize) * shape[2] + p[2] as usize;
                        taken += 1;
                        n += wn * v[i];
                        if let Some(valid) = valid {
                            d += wd * valid[i];
                        }
                    }
                    nplane[y * wz + z] = n;
                    if valid.is_some() {
                        dplane[y * wz + z] = d;
                    }
                }
            }
            taken
        })
        .sum();
    (num, den, samples)
}
