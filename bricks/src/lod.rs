//! The LOD pyramid's arithmetic: halving a region (mean of the existing, valid voxels of each
//! 2×2×2 block, in f64, rounded once to f32) and per-brick statistics.

use ndarray::{s, Array3, ArrayView3};

/// Halves every axis of `src` (an even-aligned region of a level; NaN = invalid). A partial block
/// at an odd edge averages the voxels that exist; a block with no valid voxel is NaN.
///
/// Works trace by trace: each output trace averages up to four input traces (contiguous along
/// the last axis) pairwise, in f64, rounded once to f32.
pub fn halve(src: ArrayView3<f32>) -> Array3<f32> {
    let [a, b, c] = [src.shape()[0], src.shape()[1], src.shape()[2]];
    let src = src.as_standard_layout();
    let (oa, ob, oc) = (a.div_ceil(2), b.div_ceil(2), c.div_ceil(2));
    let mut out = Array3::from_elem([oa, ob, oc], f32::NAN);
    let mut sum = vec![0f64; oc];
    let mut count = vec![0u32; oc];
    for i in 0..oa {
        for j in 0..ob {
            sum.iter_mut().for_each(|s| *s = 0.0);
            count.iter_mut().for_each(|n| *n = 0);
            for x in 2 * i..(2 * i + 2).min(a) {
                for y in 2 * j..(2 * j + 2).min(b) {
                    let t = src.slice(s![x, y, ..]);
                    let t = t.as_slice().expect("standard layout");
                    let (pairs, odd) = t.split_at(c - c % 2);
                    add_valid_pairs(pairs, &mut sum, &mut count);
                    if let Some(&v) = odd.first() {
                        if !v.is_nan() {
                            sum[oc - 1] += v as f64;
                            count[oc - 1] += 1;
                        }
                    }
                }
            }
            let o = out
                .slice_mut(s![i, j, ..])
                .into_slice()
                .expect("standard layout");
            for ((o, s), n) in o.iter_mut().zip(&sum).zip(&count) {
                if *n > 0 {
                    *o = (s / *n as f64) as f32;
                }
            }
        }
    }
    out
}

/// Halves one brick (brick³ values, C order, NaN = invalid or outside the volume) into `out`
/// (brick/2 on every axis): the same values [`halve`] gives for the brick's part of a region,
/// summed in the same order, so that a column halved brick by brick equals the column halved
/// whole.
pub fn halve_brick(brick: &[f32], n: usize, out: ndarray::ArrayViewMut3<f32>) {
    let valid: Vec<bool> = brick
        .chunks_exact(n)
        .map(|t| !t.iter().fold(false, |a, v| a | v.is_nan()))
        .collect();
    halve_brick_known(brick, n, out, &valid);
}

/// [`halve_brick`] where the caller knows which of the brick's traces are wholly valid
/// (`valid[x·n + y]`: trace (x, y) holds no NaN), as ingest does from the traces' statistics
/// taken just before: the brick is then not scanned for NaN again. `out` may hold fewer
/// than brick/2 × brick/2 traces, the first ones (a brick at the volume's edge, whose other
/// halves are outside it): only those are computed.
pub fn halve_brick_known(
    brick: &[f32],
    n: usize,
    mut out: ndarray::ArrayViewMut3<f32>,
    valid: &[bool],
) {
    let h = n / 2;
    let (hx, hy) = (out.shape()[0], out.shape()[1]);
    assert!(brick.len() == n * n * n && valid.len() == n * n);
    assert!(
        hx <= h && hy <= h && out.shape()[2] == h,
        "halve_brick_known: output shape"
    );
    let mut sum = vec![0f64; h];
    let mut count = vec![0u32; h];
    // Output traces in (i, j) order, taken row by row rather than sliced one by one (a slice
    // per trace costs more than walking the rows).
    let mut rows = out.rows_mut().into_iter();
    for i in 0..hx {
        for j in 0..hy {
            let trace = |x: usize, y: usize| &brick[(x * n + y) * n..][..n];
            let t = [
                trace(2 * i, 2 * j),
                trace(2 * i, 2 * j + 1),
                trace(2 * i + 1, 2 * j),
                trace(2 * i + 1, 2 * j + 1),
            ];
            let mut o = rows.next().expect("hx × hy output traces");
            let o = o.as_slice_mut().expect("a contiguous trace");
            let row = |x: usize, y: usize| valid[x * n + y];
            if row(2 * i, 2 * j)
                && row(2 * i, 2 * j + 1)
                && row(2 * i + 1, 2 * j)
                && row(2 * i + 1, 2 * j + 1)
            {
                halve_full(&t, o);
                continue;
            }
            sum.iter_mut().for_each(|s| *s = 0.0);
            count.iter_mut().for_each(|c| *c = 0);
            for t in &t {
                add_valid_pairs(t, &mut sum, &mut count);
            }
            for ((o, s), c) in o.iter_mut().zip(&sum).zip(&count) {
                *o = if *c > 0 {
                    (s / *c as f64) as f32
                } else {
                    f32::NAN
                };
            }
        }
    }
}

/// Adds the valid values of each pair of `t` (t[2k], then t[2k + 1]) to `sum[k]` and counts
/// them in `count[k]`. Branch-free, so that it vectorises: an invalid voxel adds +0.0, which
/// leaves the sum's bits as skipping it would (a sum that starts at +0.0 is never −0.0).
#[inline(always)]
fn add_valid_pairs(t: &[f32], sum: &mut [f64], count: &mut [u32]) {
    for ((p, s), c) in t.chunks_exact(2).zip(sum.iter_mut()).zip(count.iter_mut()) {
        for &v in p {
            let valid = !v.is_nan();
            *s += if valid { v as f64 } else { 0.0 };
            *c += u32::from(valid);
        }
    }
}

/// One output trace of [`halve_brick`] where its four input traces hold no invalid voxel: every
/// block has its 8, summed in the order of the general case (trace after trace, the pair in
/// order), four outputs at a time so that the sums vectorise.
fn halve_full(t: &[&[f32]; 4], o: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { halve_full_avx2(t, o) };
        return;
    }
    halve_full_portable(t, o)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn halve_full_avx2(t: &[&[f32]; 4], o: &mut [f32]) {
    halve_full_portable(t, o)
}

#[inline(always)]
fn halve_full_portable(t: &[&[f32]; 4], o: &mut [f32]) {
    const L: usize = 4;
    let whole = o.len() - o.len() % L;
    for (q, o) in o[..whole].chunks_exact_mut(L).enumerate() {
        let mut s = [0f64; L];
        for t in t {
            let pairs = &t[2 * L * q..][..2 * L];
            for l in 0..L {
                s[l] += pairs[2 * l] as f64;
            }
            for l in 0..L {
                s[l] += pairs[2 * l + 1] as f64;
            }
        }
        for l in 0..L {
            o[l] = (s[l] / 8.0) as f32;
        }
    }
    for k in whole..o.len() {
        let mut s = 0f64;
        for t in t {
            s += t[2 * k] as f64;
            s += t[2 * k + 1] as f64;
        }
        o[k] = (s / 8.0) as f32;
    }
}

/// Statistics of one brick's valid voxels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrickStats {
    pub min: f32,
    pub max: f32,
    /// Valid (non-NaN) voxels.
    pub valid: u64,
    pub sum: f64,
    /// The (min, max) of the brick's lower faces, where known ([`Faces`]): what the trilinear
    /// samples of its lower neighbours read of it. `None`: unknown (a coarse brick, merged from
    /// its children), and then the whole brick's range stands for each.
    pub faces: Option<Faces>,
}

/// The (min, max) of the valid voxels of a brick's lower faces and their meeting lines and
/// corner: entry `c - 1` for `c` in 1..8 covers the voxels whose local index is 0 on every axis
/// whose bit is set in `c` (4: inline, 2: crossline, 1: sample). [+∞, −∞]: none valid.
pub type Faces = [[f32; 2]; 7];

/// Faces with no valid voxel.
pub const NO_FACES: Faces = [[f32::INFINITY, f32::NEG_INFINITY]; 7];

/// Adds trace (i, j)'s segment of a brick (its valid range `whole` and its first voxel `first`)
/// to the faces it lies on.
pub fn add_to_faces(faces: &mut Faces, (i, j): (usize, usize), whole: [f32; 2], first: f32) {
    for c in 1..8usize {
        if (c & 4 != 0 && i != 0) || (c & 2 != 0 && j != 0) {
            continue;
        }
        let [lo, hi] = if c & 1 != 0 {
            if first.is_nan() {
                continue;
            }
            [first, first]
        } else {
            whole
        };
        let f = &mut faces[c - 1];
        *f = [f[0].min(lo), f[1].max(hi)];
    }
}

impl BrickStats {
    pub const EMPTY: BrickStats = BrickStats {
        min: f32::INFINITY,
        max: f32::NEG_INFINITY,
        valid: 0,
        sum: 0.0,
        faces: None,
    };

    /// What face `c` (1..8, as [`Faces`]) of this brick holds: its recorded range, else the
    /// whole brick's (conservative). [+∞, −∞]: nothing valid.
    pub fn face(&self, c: usize) -> [f32; 2] {
        match &self.faces {
            Some(f) => f[c - 1],
            None => [self.min, self.max],
        }
    }

    pub fn of(values: impl IntoIterator<Item = f32>) -> BrickStats {
        let mut s = BrickStats::EMPTY;
        for v in values {
            if !v.is_nan() {
                s.min = s.min.min(v);
                s.max = s.max.max(v);
                s.valid += 1;
                s.sum += v as f64;
            }
        }
        s
    }

    /// Combines two bricks' statistics (a coarse brick's min/max bound its children's; its
    /// faces are unknown: they average the children's first planes and more).
    pub fn merge(self, o: BrickStats) -> BrickStats {
        BrickStats {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
            valid: self.valid + o.valid,
            sum: self.sum + o.sum,
            faces: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_halved_brick_by_brick_equals_it_halved_whole() {
        // A partial column (13 × 16 × 37 of 16 × 16 × 48), some invalid voxels (in the first 8
        // inlines only a 2 × 2 block of invalid traces, so that both of halve_brick's paths run),
        // values of mixed magnitude so that summation order would show.
        let n = 16;
        let extent = [13, 16, 37];
        let mut column = Array3::from_elem([n, n, 48], f32::NAN);
        for ((x, y, z), v) in column.indexed_iter_mut() {
            if x < extent[0]
                && y < extent[1]
                && z < extent[2]
                && !((4..6).contains(&x) && (4..6).contains(&y))
                && (x < 8 || (x + y + z) % 11 != 0)
            {
                *v = ((x * 31 + y * 17 + z * 7) as f32).sin() * 10f32.powi((z % 9) as i32 - 4);
            }
        }
        let whole = halve(column.slice(s![..extent[0], ..extent[1], ..extent[2]]));
        let mut halves = Array3::from_elem([n / 2, n / 2, 24], f32::NAN);
        for z in 0..3 {
            let brick = column.slice(s![.., .., z * n..(z + 1) * n]).to_owned();
            let brick = brick.as_slice().unwrap();
            halve_brick(brick, n, halves.slice_mut(s![.., .., z * 8..(z + 1) * 8]));
        }
        let part = halves.slice(s![..7, ..8, ..19]);
        assert_eq!(whole.shape(), part.shape());
        for (a, b) in whole.iter().zip(part.iter()) {
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{a} vs {b}"
            );
        }
        assert!(whole.iter().any(|v| v.is_nan()) && whole.iter().any(|v| !v.is_nan()));
        // Into only the halves inside the volume (7 × 8 of 8 × 8 traces): the same values.
        let mut inside = Array3::from_elem([7, 8, 24], f32::NAN);
        for z in 0..3 {
            let brick = column.slice(s![.., .., z * n..(z + 1) * n]).to_owned();
            let brick = brick.as_slice().unwrap();
            let valid: Vec<bool> = brick
                .chunks_exact(n)
                .map(|t| t.iter().all(|v| !v.is_nan()))
                .collect();
            let out = inside.slice_mut(s![.., .., z * 8..(z + 1) * 8]);
            halve_brick_known(brick, n, out, &valid);
        }
        for (a, b) in inside.iter().zip(halves.slice(s![..7, .., ..]).iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn halving_averages_existing_valid_voxels() {
        let mut v = Array3::from_shape_fn([3, 2, 2], |(x, y, z)| (x * 4 + y * 2 + z) as f32);
        v[[0, 0, 0]] = f32::NAN;
        let h = halve(v.view());
        assert_eq!(h.shape(), &[2, 1, 1]);
        assert_eq!(
            h[[0, 0, 0]],
            (1.0 + 2.0 + 3.0 + 4.0 + 5.0 + 6.0 + 7.0) / 7.0
        );
        assert_eq!(h[[1, 0, 0]], (8.0 + 9.0 + 10.0 + 11.0) / 4.0);
        let all_nan = Array3::from_elem([2, 2, 2], f32::NAN);
        assert!(halve(all_nan.view())[[0, 0, 0]].is_nan());
    }
}
