//! The reference: every mask voxel of every output voxel, summed in f64 (any mask, any
//! weights). Voxels outside the field are not sampled (they are outside the volume or beyond
//! the halo, and count as invalid).

use rayon::prelude::*;

use super::mask::Mask;
use super::prepare::Window;

/// One row of the mask along the samples: (dx, dy), its first dz, and the weights from there.
struct Row {
    dx: isize,
    dy: isize,
    dz0: isize,
    wn: Vec<f64>,
    wd: Vec<f64>,
}

fn rows(mask: &Mask) -> Vec<Row> {
    let r = mask.radii.map(|r| r as isize);
    let mut out = Vec::new();
    for dx in -r[0]..=r[0] {
        for dy in -r[1]..=r[1] {
            let w: Vec<(isize, f64, f64)> = (-r[2]..=r[2])
                .map(|dz| {
                    let (wn, wd) = mask.weights([dx, dy, dz]);
                    (dz, wn, wd)
                })
                .filter(|w| w.2 > 0.0)
                .collect();
            let (Some(first), Some(last)) = (w.first(), w.last()) else {
                continue;
            };
            let (dz0, dz1) = (first.0, last.0);
            let mut row = Row {
                dx,
                dy,
                dz0,
                wn: vec![0.0; (dz1 - dz0 + 1) as usize],
                wd: vec![0.0; (dz1 - dz0 + 1) as usize],
            };
            for (dz, wn, wd) in w {
                row.wn[(dz - dz0) as usize] = wn;
                row.wd[(dz - dz0) as usize] = wd;
            }
            out.push(row);
        }
    }
    out
}

/// Σ w_n·v and (with `valid`) Σ w_d·valid over the mask, for every voxel of the window.
/// Returns (numerators, divisors or empty, samples taken).
///
/// Rows of the mask are clipped to the field, then summed along the samples into four
/// accumulators chosen by the absolute offset dz (so that the four add chains overlap): a
/// sample the clipping drops would have added an exact zero to its accumulator, so a tile with
/// a halo and the bare volume give the same bits.
pub fn brute_sums(
    v: &[f64],
    valid: Option<&[f64]>,
    shape: [usize; 3],
    window: Window,
    mask: &Mask,
) -> (Vec<f64>, Vec<f64>, u64) {
    let rows = rows(mask);
    let rz = mask.radii[2] as isize;
    let [wx, wy, wz] = window.shape;
    let plane = wy * wz;
    let mut num = vec![0.0; wx * plane];
    let mut den = vec![0.0; if valid.is_some() { wx * plane } else { 0 }];
    let den_planes: Vec<&mut [f64]> = if valid.is_some() {
        den.chunks_mut(plane.max(1)).collect()
    } else {
        (0..wx).map(|_| <&mut [f64]>::default()).collect()
    };
    // The four accumulators stay in registers: the aligned body names them by constant index.
    let sum_row = |field: &[f64],
                   w: &[f64],
                   base: usize,
                   dz_lo: isize,
                   dz_hi: isize,
                   dz0: isize,
                   acc: &mut [f64; 4]| {
        let mut a = *acc;
        let term = |dz: isize| w[(dz - dz0) as usize] * field[(base as isize + dz) as usize];
        let mut dz = dz_lo;
        while dz <= dz_hi && (dz + rz) & 3 != 0 {
            a[((dz + rz) & 3) as usize] += term(dz);
            dz += 1;
        }
        while dz + 3 <= dz_hi {
            a[0] += term(dz);
            a[1] += term(dz + 1);
            a[2] += term(dz + 2);
            a[3] += term(dz + 3);
            dz += 4;
        }
        while dz <= dz_hi {
            a[((dz + rz) & 3) as usize] += term(dz);
            dz += 1;
        }
        *acc = a;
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
                    let (mut n, mut d) = ([0.0f64; 4], [0.0f64; 4]);
                    for row in &rows {
                        let (px, py) = (cx + row.dx, cy + row.dy);
                        if px < 0 || py < 0 || px >= shape[0] as isize || py >= shape[1] as isize {
                            continue;
                        }
                        let len = row.wn.len() as isize;
                        let dz_lo = row.dz0.max(-cz);
                        let dz_hi = (row.dz0 + len - 1).min(shape[2] as isize - 1 - cz);
                        if dz_lo > dz_hi {
                            continue;
                        }
                        let base = (px as usize * shape[1] + py as usize) * shape[2] + cz as usize;
                        taken += (dz_hi - dz_lo + 1) as u64;
                        sum_row(v, &row.wn, base, dz_lo, dz_hi, row.dz0, &mut n);
                        if let Some(valid) = valid {
                            sum_row(valid, &row.wd, base, dz_lo, dz_hi, row.dz0, &mut d);
                        }
                    }
                    nplane[y * wz + z] = (n[0] + n[1]) + (n[2] + n[3]);
                    if valid.is_some() {
                        dplane[y * wz + z] = (d[0] + d[1]) + (d[2] + d[3]);
                    }
                }
            }
            taken
        })
        .sum();
    (num, den, samples)
}
