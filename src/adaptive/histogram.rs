//! Local histograms (thesis §6.1): for a voxel, the counts per intensity bin of the valid
//! voxels in its box neighbourhood of radius r (clipped to the data). Three formulations that
//! give the same integers: brute force per voxel ([`brute`]); the thesis's incremental sweep
//! along a line ([`incremental_line`]: the next voxel's histogram is the previous one plus the
//! difference histogram of the entering and leaving planes); and box-filtered bin indicators
//! over a whole block ([`box_indicators`]: one running box sum per bin, O(1) per voxel and bin).
//!
//! Inputs are bin indices per voxel ([`bin_indices`]), [`INVALID`] where the voxel is not data.

use ndarray::{Array3, ArrayView3};

/// The bin index of a voxel that is not data.
pub const INVALID: u16 = u16::MAX;

/// Bin indices of normalised values `s` (already in [0, 1]; NaN: invalid) over `bins` equal
/// bins of [0, 1].
pub fn bin_of(s: f64, bins: usize) -> u16 {
    if s.is_nan() {
        INVALID
    } else {
        ((s * bins as f64) as usize).min(bins - 1) as u16
    }
}

/// Bin indices of a block of amplitudes, normalised by `norm` (NaN: invalid).
pub fn bin_indices(data: ArrayView3<f32>, norm: impl Fn(f64) -> f64, bins: usize) -> Array3<u16> {
    data.mapv(|a| {
        if a.is_finite() {
            bin_of(norm(a as f64), bins)
        } else {
            INVALID
        }
    })
}

/// The neighbourhood [lo, hi) of `at` along each axis, clipped to `n`.
fn span(at: [usize; 3], r: usize, n: &[usize]) -> [(usize, usize); 3] {
    [0, 1, 2].map(|a| (at[a].saturating_sub(r), (at[a] + r + 1).min(n[a])))
}

/// The local histogram of voxel `at`, by visiting every neighbour.
pub fn brute(idx: &ArrayView3<u16>, bins: usize, r: usize, at: [usize; 3]) -> Vec<u32> {
    let mut h = vec![0u32; bins];
    let n = idx.shape();
    let [(i0, i1), (j0, j1), (k0, k1)] = span(at, r, n);
    match idx.as_slice() {
        // Rows of the box as slices (the usual case: a freshly made block).
        Some(v) => {
            for i in i0..i1 {
                for j in j0..j1 {
                    let row = (i * n[1] + j) * n[2];
                    for &b in &v[row + k0..row + k1] {
                        if b != INVALID {
                            h[b as usize] += 1;
                        }
                    }
                }
            }
        }
        None => {
            for i in i0..i1 {
                for j in j0..j1 {
                    for k in k0..k1 {
                        let b = idx[[i, j, k]];
                        if b != INVALID {
                            h[b as usize] += 1;
                        }
                    }
                }
            }
        }
    }
    h
}

/// Adds (`add`) or removes the plane k of the box around line (i, j).
fn plane(idx: &ArrayView3<u16>, h: &mut [u32], r: usize, at: [usize; 2], k: usize, add: bool) {
    let n = idx.shape();
    let [(i0, i1), (j0, j1), _] = span([at[0], at[1], 0], r, n);
    for i in i0..i1 {
        for j in j0..j1 {
            let b = idx[[i, j, k]];
            if b != INVALID {
                if add {
                    h[b as usize] += 1;
                } else {
                    h[b as usize] -= 1;
                }
            }
        }
    }
}

/// The local histograms of every voxel of line (i, j) along the last axis: the first by brute
/// force, each next one from the previous and the difference histogram (the entering plane
/// added, the leaving one removed), as the thesis builds them.
pub fn incremental_line(
    idx: &ArrayView3<u16>,
    bins: usize,
    r: usize,
    line: [usize; 2],
) -> Vec<Vec<u32>> {
    let nk = idx.shape()[2];
    let mut out = Vec::with_capacity(nk);
    if nk == 0 {
        return out;
    }
    let mut h = brute(idx, bins, r, [line[0], line[1], 0]);
    out.push(h.clone());
    for k in 1..nk {
        if k + r < nk {
            plane(idx, &mut h, r, line, k + r, true);
        }
        if k > r {
            plane(idx, &mut h, r, line, k - r - 1, false);
        }
        out.push(h.clone());
    }
    out
}

/// The local histograms of every voxel of a block as one count volume per bin: each bin's
/// indicator box-summed by running sums along the three axes (clipped to the block).
pub fn box_indicators(idx: &ArrayView3<u16>, bins: usize, r: usize) -> Vec<Array3<u32>> {
    let n = [idx.shape()[0], idx.shape()[1], idx.shape()[2]];
    (0..bins)
        .map(|b| {
            let mut v = idx.mapv(|x| (x as usize == b) as u32);
            for (axis, len) in n.iter().enumerate() {
                running_box(&mut v, axis, r, *len);
            }
            v
        })
        .collect()
}

/// Replaces each line along `axis` by its clipped window sums of radius r.
fn running_box(v: &mut Array3<u32>, axis: usize, r: usize, len: usize) {
    let mut line = vec![0u32; len];
    for mut lane in v.lanes_mut(ndarray::Axis(axis)) {
        for (l, x) in line.iter_mut().zip(lane.iter()) {
            *l = *x;
        }
        let mut sum: u32 = line.iter().take(r.min(len)).sum();
        for (k, out) in lane.iter_mut().enumerate() {
            if k + r < len {
                sum += line[k + r];
            }
            if k > r {
                sum -= line[k - r - 1];
            }
            *out = sum;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded block of bin indices with some invalid voxels.
    fn block(n: [usize; 3], bins: usize) -> Array3<u16> {
        let mut state = 0x9e3779b97f4a7c15u64;
        Array3::from_shape_fn(n, |_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            if state % 11 == 0 {
                INVALID
            } else {
                (state % bins as u64) as u16
            }
        })
    }

    #[test]
    fn the_three_formulations_give_the_same_counts() {
        for (n, r, bins) in [([9, 7, 13], 2, 8), ([5, 6, 20], 3, 16), ([4, 4, 4], 5, 3)] {
            let b = block(n, bins);
            let v = b.view();
            let boxed = box_indicators(&v, bins, r);
            for i in 0..n[0] {
                for j in 0..n[1] {
                    let line = incremental_line(&v, bins, r, [i, j]);
                    for (k, h) in line.iter().enumerate() {
                        let want = brute(&v, bins, r, [i, j, k]);
                        assert_eq!(h, &want, "incremental at {:?}, r {r}", [i, j, k]);
                        let got: Vec<u32> = boxed.iter().map(|a| a[[i, j, k]]).collect();
                        assert_eq!(got, want, "box indicators at {:?}, r {r}", [i, j, k]);
                    }
                }
            }
        }
    }

    #[test]
    fn bins_cover_the_unit_interval_and_nan_is_invalid() {
        assert_eq!(bin_of(0.0, 4), 0);
        assert_eq!(bin_of(0.2499, 4), 0);
        assert_eq!(bin_of(0.25, 4), 1);
        assert_eq!(bin_of(1.0, 4), 3);
        assert_eq!(bin_of(f64::NAN, 4), INVALID);
    }
}
