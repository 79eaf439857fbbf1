//! The bilateral box kernel as one sweep of local histograms: the CPU's fast kernel for a
//! bilateral box mask without a distance weight (`Algorithm::Histogram`).
//!
//! Each valid voxel y is splatted onto the B cubic B-splines of `bilateral_basis.rs`: weights
//! φ_k(S(y)), four of them non-zero. The box sums of those weights are a local histogram
//! H_k(x) = Σ_y φ_k(S(y)), and with the range weight's least-squares coefficients a_k(t) and
//! n_k(t) (w_r(s − t) ≈ Σ_k φ_k(s)·a_k(t), s·w_r(s − t) ≈ Σ_k φ_k(s)·n_k(t)),
//!
//! Σ_y w_r(S(y) − t)·M(S(y)) ≈ Σ_k G_k(x)·a_k(t),   Σ_y w_r(S(y) − t) ≈ Σ_k H_k(x)·a_k(t),
//!
//! at the centre's own intensity t = S(x), where G_k = Σ_y φ_k(S(y))·M(S(y)) (for the linear
//! mapping the numerator is Σ_k H_k(x)·n_k(t), so only H is summed). The error is the fit's
//! (about (h/σr)⁴, h = 1/(B − 3)), the linear interpolation of its coefficients between the
//! table's rows (`TABLE_STEPS`) and the rounding of the splat weights.
//!
//! The sums run as the box sweep does (`box_sweep.rs`): a running sum across inline planes
//! gains plane p and loses plane p − 2rx − 1 (each voxel's four weights, splatted again from
//! its amplitude), then running sums along the crosslines (whole rows of histograms, vectorised)
//! and along the samples, and at each voxel the two dot products with the coefficients. Work
//! runs in blocks of crosslines × samples whose histograms stay in L2; nothing of the tile's
//! size is written. The weights are integers round(φ·2^k), summed in wrapping i32 (only the
//! final box sums need to fit, and do: see [`fixed_scale`]), so the sums are the same integers
//! on any bricking and the result the same bits.

use ndarray::{ArrayView3, ArrayViewMut3};
use rayon::prelude::*;

use super::bilateral_basis::{fit, weights};
use super::bilateral_lanes::{reduce, step, Parts, Weights};
use super::box_sweep::{
    interior, prefetch, row_mut, split_strips, with_padded, Padded, PREFETCH_ROWS,
};
use super::mapping::{Mapping, Normalisation};
use super::prepare::{is_linear, is_valid};

/// The most bins the kernel takes (a block's histograms grow with them).
pub const MAX_BINS: usize = 256;

/// The smallest fixed-point scale the kernel accepts: each weight rounds by at most 2^-16 of
/// a voxel's weight.
const MIN_SCALE_BITS: i32 = 15;

/// The largest box the kernel takes: (2/3)·2^15 + 1 per voxel inside an i32 (radius 22 on every
/// axis is 91 125 voxels, 23 is too many).
pub const MAX_VOXELS: u64 = i32::MAX as u64 * 3 / ((2 << MIN_SCALE_BITS) + 3);

/// The fixed-point scale 2^k for a box of `voxels`: the largest with every box sum of weights
/// (φ_k ≤ 2/3 per voxel, and the valid count) inside an i32; `None` when that is below
/// 2^15 (boxes above [`MAX_VOXELS`]), which the level kernel takes.
pub fn fixed_scale(voxels: u64) -> Option<f64> {
    if voxels > MAX_VOXELS {
        return None;
    }
    let fits =
        |bits: i32| 2.0 / 3.0 * voxels as f64 * 2f64.powi(bits) + voxels as f64 <= i32::MAX as f64;
    let bits = (MIN_SCALE_BITS..=30).take_while(|&b| fits(b)).last()?;
    Some(2f64.powi(bits))
}

/// What the sweep needs besides the data.
pub struct HistogramSpec<'a> {
    pub norm: Normalisation,
    pub mapping: &'a Mapping,
    pub radii: [usize; 3],
    /// The range weight's σr (normalised intensity).
    pub sigma: f64,
    /// B: the basis functions (4..=[`MAX_BINS`]).
    pub bins: usize,
    /// The `zero` boundary: invalid neighbours weigh 1 in the divisor.
    pub zero: bool,
    /// The fixed-point scale ([`fixed_scale`] of the box).
    pub scale: f64,
}

/// Lanes of a histogram cell: H_0..H_{B−1}, then G_0..G_{B−1} (non-linear mappings), then the
/// valid count (the `zero` boundary), padded to a multiple of 8 (one AVX2 vector).
struct Layout {
    bins: usize,
    /// Whether G is summed (the mapping is not linear).
    weighted: bool,
    lanes: usize,
    count: usize,
    /// Per row i (t = i·h/Q, i = 0..=(B − 3)·Q + 1) each lane's factor in the divisor, then in
    /// the numerator (0 past the basis): interpolated linearly between rows ([`TABLE_STEPS`]).
    table: Vec<f32>,
    rows: usize,
    full: f32,
}

/// Rows of the coefficients' table per interval of the basis: their linear interpolation errs
/// by about h²/(8Q²σr²) of the peak weight, 1.2e-4 at h = σr/2. Each voxel reads two rows at
/// random, so the table is kept small enough to stay in L2 (190 KiB at B = 40).
const TABLE_STEPS: usize = 16;

impl Layout {
    fn new(spec: &HistogramSpec) -> Layout {
        let b = spec.bins;
        let weighted = !is_linear(spec.mapping);
        let count = if weighted { 2 * b } else { b };
        // The valid count's lane only where the `zero` boundary reads it.
        let lanes = (count + spec.zero as usize).div_ceil(8) * 8;
        let fit = fit(b, spec.sigma, TABLE_STEPS);
        let rows = fit.rows;
        let mut table = vec![0f32; rows * 2 * lanes];
        for (i, row) in table.chunks_exact_mut(2 * lanes).enumerate() {
            let (den, num) = row.split_at_mut(lanes);
            let (a, n) = (&fit.den[i * b..(i + 1) * b], &fit.num[i * b..(i + 1) * b]);
            for k in 0..b {
                den[k] = a[k] as f32;
                if weighted {
                    num[b + k] = a[k] as f32;
                } else {
                    num[k] = n[k] as f32;
                }
            }
        }
        let full = spec.radii.iter().map(|&r| (2 * r + 1) as f32).product();
        Layout {
            bins: b,
            weighted,
            lanes,
            count,
            table,
            rows,
            full,
        }
    }

    /// A row's splats into `out`: per sample its first function and four weights
    /// round(`sign`·φ·2^k) (rounding is symmetric: the same integers negated), zeros where the
    /// sample is invalid. Branch-free f32 arithmetic, so that it vectorises.
    #[inline(always)]
    fn splat_weights(&self, spec: &HistogramSpec, row: &[f32], sign: i32, out: &mut RowSplats) {
        let n = row.len();
        let top = (self.bins - 3) as f32;
        let scale = (sign as f64 * spec.scale) as f32;
        let norm = Norm32::new(spec.norm);
        let [q0, q1, q2, q3] = &mut out.q;
        let items = row
            .iter()
            .zip(&mut out.first[..n])
            .zip(q0[..n].iter_mut().zip(&mut q1[..n]))
            .zip(q2[..n].iter_mut().zip(&mut q3[..n]));
        for (((&a, first), (q0, q1)), (q2, q3)) in items {
            let valid = a.is_finite();
            let u = if valid { norm.apply(a) * top } else { 0.0 };
            // Interval f of the basis (functions f..f + 4), at position v in it.
            let f = u.floor().min(top - 1.0);
            let w = weights(u - f);
            // SAFETY: |φ·2^k| ≤ (2/3)·2^30 and 0 ≤ f ≤ B − 4 are finite and in range.
            let q = w.map(|w| {
                let q = unsafe { (w * scale).round_ties_even().to_int_unchecked::<i32>() };
                if valid {
                    q
                } else {
                    0
                }
            });
            (*q0, *q1, *q2, *q3) = (q[0], q[1], q[2], q[3]);
            *first = unsafe { f.to_int_unchecked::<u32>() };
        }
    }

    /// `cells` (one per sample of `row`) gain (`sign` 1) or lose (−1) the row's splats.
    #[inline(always)]
    fn splat_row(
        &self,
        spec: &HistogramSpec,
        cells: &mut [i32],
        row: &[f32],
        sign: i32,
        buf: &mut RowSplats,
    ) {
        self.splat_weights(spec, row, sign, buf);
        let b = self.bins;
        // Only the `zero` boundary reads the valid counts.
        let counted = spec.zero;
        for (i, (cell, &a)) in cells.chunks_exact_mut(self.lanes).zip(row).enumerate() {
            let first = buf.first[i] as usize;
            let q = [buf.q[0][i], buf.q[1][i], buf.q[2][i], buf.q[3][i]];
            for (c, &q) in cell[first..first + 4].iter_mut().zip(&q) {
                *c = c.wrapping_add(q);
            }
            let valid = is_valid(a);
            if self.weighted && valid {
                let m = spec.mapping.visibility(spec.norm.apply(a as f64));
                for (c, &q) in cell[b + first..b + first + 4].iter_mut().zip(&q) {
                    *c = c.wrapping_add(round_signed(q as f64 * m));
                }
            }
            if counted {
                cell[self.count] = cell[self.count].wrapping_add(sign * valid as i32);
            }
        }
    }

    /// A row's centres into `at`: per sample its table row and the fraction past it (NaN where
    /// the centre is invalid). Branch-free f32 arithmetic, so that it vectorises.
    #[inline(always)]
    fn centres(&self, spec: &HistogramSpec, row: &[f32], at: &mut RowCentres) {
        let norm = Norm32::new(spec.norm);
        let steps = ((self.bins - 3) * TABLE_STEPS) as f32;
        let last = (self.rows - 2) as f32;
        for ((i, f), &a) in at.row.iter_mut().zip(&mut at.frac).zip(row) {
            let uq = norm.apply(a) * steps;
            let r = uq.floor().min(last);
            // SAFETY: 0 ≤ r ≤ rows − 2 where a is finite; 0 otherwise.
            *i = unsafe { if a.is_finite() { r } else { 0.0 }.to_int_unchecked::<u32>() };
            *f = if a.is_finite() { uq - r } else { f32::NAN };
        }
    }

    /// One voxel along the samples: `acc` (the box sums of the previous voxel) gains `enter`
    /// and loses `leave`; then at a valid centre (table row `i`, fraction `f`) its unreduced
    /// sums into `parts` and the valid count.
    #[inline(always)]
    fn step_at(
        &self,
        acc: &mut [i32],
        (enter, leave): (&[i32], &[i32]),
        (i, f): (usize, f32),
        (parts, avx2): (&mut Parts, bool),
    ) -> i32 {
        if f.is_nan() {
            step(acc, enter, leave, None, parts, avx2);
            return 0;
        }
        let l = 2 * self.lanes;
        let w = Weights {
            t0: &self.table[i * l..(i + 1) * l],
            t1: &self.table[(i + 1) * l..(i + 2) * l],
            f,
        };
        step(acc, enter, leave, Some(&w), parts, avx2);
        // The valid count's lane, where there is one (the `zero` boundary).
        acc.get(self.count).copied().unwrap_or(0)
    }

    /// O at a centre from its sums (NaN where invalid or where nothing weighs).
    #[inline(always)]
    fn divide(&self, valid: bool, (den, num): &Parts, count: i32, zero: bool, scale: f32) -> f32 {
        let mut d = reduce(*den);
        let n = reduce(*num);
        if zero {
            d += (self.full - count as f32) * scale;
        }
        if valid && d > 0.0 {
            (n / d).clamp(0.0, 1.0)
        } else {
            f32::NAN
        }
    }
}

/// The normalisation in f32, as the splats and the centres take it.
#[derive(Clone, Copy)]
struct Norm32 {
    lo: f32,
    k: f32,
    step: bool,
}

impl Norm32 {
    fn new(norm: Normalisation) -> Norm32 {
        let (lo, hi) = (norm.lo as f32, norm.hi as f32);
        Norm32 {
            lo,
            k: if hi > lo { 1.0 / (hi - lo) } else { 0.0 },
            step: hi <= lo,
        }
    }

    /// S(a) in [0, 1] (any value for a non-finite a).
    #[inline(always)]
    fn apply(self, a: f32) -> f32 {
        if self.step {
            (a >= self.lo) as u8 as f32
        } else {
            ((a - self.lo) * self.k).clamp(0.0, 1.0)
        }
    }
}

/// A row's centres (`Layout::centres`), its sums and valid counts, reused from row to row.
struct RowCentres {
    row: Vec<u32>,
    frac: Vec<f32>,
    parts: Vec<Parts>,
    counts: Vec<i32>,
}

impl RowCentres {
    fn new(len: usize) -> RowCentres {
        RowCentres {
            row: vec![0; len],
            frac: vec![0.0; len],
            parts: vec![([0.0; 8], [0.0; 8]); len],
            counts: vec![0; len],
        }
    }
}

/// A row's splats (`Layout::splat_weights`), reused from row to row.
struct RowSplats {
    first: Vec<u32>,
    q: [Vec<i32>; 4],
}

impl RowSplats {
    fn new(len: usize) -> RowSplats {
        RowSplats {
            first: vec![0; len],
            q: std::array::from_fn(|_| vec![0; len]),
        }
    }
}

/// The nearest integer of |x| < 2^51 (ties to even) as i32, without a libm call.
#[inline(always)]
fn round_signed(x: f64) -> i32 {
    const BIG: f64 = 6_755_399_441_055_744.0; // 1.5·2^52
    ((x + BIG) - BIG) as i32
}

/// Bytes a block's histograms may take (they are swept once per plane: L2 and L3 hold them).
const BLOCK_BYTES: usize = 2 << 20;

/// The bilateral box sums of `data` seen with `lo[a]` voxels of invalid halo before it and
/// `hi[a]` after it (virtual), divided into `out` (the haloed shape less 2·radii), in
/// blocks of crosslines × samples over `strips` threads. Returns the invalid centres.
pub fn histogram_sweep_into(
    data: ArrayView3<f32>,
    lo: [usize; 3],
    hi: [usize; 3],
    spec: &HistogramSpec,
    strips: usize,
    out: ArrayViewMut3<f32>,
) -> u64 {
    let r = spec.radii;
    let n = interior(&data, lo, hi, r);
    debug_assert_eq!(out.shape(), n);
    if n.contains(&0) {
        return 0;
    }
    let layout = Layout::new(spec);
    // Blocks of about as many haloed rows as haloed samples whose histograms fill BLOCK_BYTES,
    // or for wide boxes 12 radii a side, so that the halo costs at most (12/10)² more splats
    // (for those, fewer splats are worth more than histograms that stay in L2).
    let side = ((BLOCK_BYTES / (layout.lanes * 4)) as f64).sqrt() as usize;
    let side = side.max(12 * r[1].max(r[2]));
    let rows = side.saturating_sub(2 * r[1]).max(8);
    let samples = side.saturating_sub(2 * r[2]).max(8);
    let mut blocks = Vec::new();
    for (y0, y1, part) in split_strips(out, rows, strips) {
        let chunks = n[2].div_ceil(samples);
        let (mut rest, mut z0) = (part, 0);
        for i in 0..chunks {
            let z1 = (i + 1) * n[2] / chunks;
            let (block, tail) = rest.split_at(ndarray::Axis(2), z1 - z0);
            blocks.push((y0, y1, z0, block));
            (rest, z0) = (tail, z1);
        }
    }
    with_padded(data, lo, hi, |view| {
        blocks
            .into_par_iter()
            .map(|(y0, y1, z0, block)| strip(view, spec, &layout, [y0, y1, z0], block))
            .sum()
    })
}

/// Output crosslines y0..y1, compiled for AVX2 (chosen at run time) and for baseline x86-64:
/// the same IEEE operations in the same order, so the same bits.
fn strip(
    data: &Padded,
    spec: &HistogramSpec,
    layout: &Layout,
    block: [usize; 3],
    out: ArrayViewMut3<f32>,
) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { strip_avx2(data, spec, layout, block, out) };
    }
    strip_impl(data, spec, layout, block, out, false)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn strip_avx2(
    data: &Padded,
    spec: &HistogramSpec,
    layout: &Layout,
    block: [usize; 3],
    out: ArrayViewMut3<f32>,
) -> u64 {
    strip_impl(data, spec, layout, block, out, true)
}

#[inline(always)]
fn strip_impl(
    data: &Padded,
    spec: &HistogramSpec,
    layout: &Layout,
    [y0, y1, z0]: [usize; 3],
    mut out: ArrayViewMut3<f32>,
    avx2: bool,
) -> u64 {
    let [rx, ry, rz] = spec.radii;
    let ax = data.shape()[0];
    let nz = out.shape()[2];
    let az = nz + 2 * rz;
    // The block's haloed samples z0..z0 + az hold data samples from..to, at cells from + pz − z0.
    let pz = data.lo[2];
    let from = z0.saturating_sub(pz).min(data.dims[2]);
    let to = (z0 + az).saturating_sub(pz).min(data.dims[2]);
    let (first_cell, len) = (from + pz - z0, to - from);
    let ny = y1 - y0;
    let rows_in = ny + 2 * ry;
    let l = layout.lanes;
    let line_len = az * l;
    // The running sum across planes (a histogram per haloed sample of each row), its sum along
    // the crosslines for the current output row, and that along the samples at one voxel.
    let mut across = vec![0i32; rows_in * line_len];
    let mut ys = vec![0i32; line_len];
    let mut acc = vec![0i32; l];
    let mut splats = RowSplats::new(len);
    let mut at = RowCentres::new(nz);
    let zeros = vec![0i32; l];
    let scale = spec.scale as f32;
    let mut invalid = 0u64;
    for p in 0..ax {
        let old = p.checked_sub(2 * rx + 1);
        for q in 0..rows_in {
            // 1. Row q of the running sum across planes gains plane p and loses plane
            //    p − 2rx − 1, each splatted again from its amplitudes.
            let enter = data.row(p, y0 + q).map(|row| &row[from..to]);
            let leave = old
                .and_then(|o| data.row(o, y0 + q))
                .map(|row| &row[from..to]);
            prefetch(data.row(p, y0 + q + PREFETCH_ROWS));
            if let Some(o) = old {
                prefetch(data.row(o, y0 + q + PREFETCH_ROWS));
            }
            let cells = &mut across[(q * az + first_cell) * l..(q * az + first_cell + len) * l];
            if let Some(row) = enter {
                layout.splat_row(spec, cells, row, 1, &mut splats);
            }
            if let Some(row) = leave {
                layout.splat_row(spec, cells, row, -1, &mut splats);
            }
            if p < 2 * rx || q < 2 * ry {
                continue;
            }
            // 2. Once plane p completes output plane x and row q completes output row j, the
            //    sums along the crosslines (while the 2ry + 1 rows they read are in L2), then
            //    along the samples, and the division, voxel by voxel.
            let (x, j) = (p - 2 * rx, q - 2 * ry);
            let line = |i: usize| &across[i * line_len..(i + 1) * line_len];
            if j == 0 {
                ys.copy_from_slice(line(0));
                for d in 1..=2 * ry {
                    add(&mut ys, line(d));
                }
            } else {
                for ((o, &e), &g) in ys.iter_mut().zip(line(q)).zip(line(j - 1)) {
                    *o = o.wrapping_add(e.wrapping_sub(g));
                }
            }
            acc.fill(0);
            for k in 0..2 * rz {
                add(&mut acc, &ys[k * l..(k + 1) * l]);
            }
            let centres = data
                .row(p - rx, y0 + j + ry)
                .expect("centres lie in the data");
            let centres = &centres[z0 + rz - pz..z0 + rz - pz + nz];
            // Three passes over the row, each a short loop: the centres' table rows, the
            // running sums with their unreduced products, and the divisions.
            layout.centres(spec, centres, &mut at);
            let RowCentres {
                row,
                frac,
                parts,
                counts,
            } = &mut at;
            let items = row
                .iter()
                .zip(frac.iter())
                .zip(parts.iter_mut().zip(counts.iter_mut()));
            for (z, ((&i, &f), (part, count))) in items.enumerate() {
                // The sums of voxel z from those of z − 1: + sample z + 2rz, − sample z − 1
                // (for z = 0, the first 2rz samples are in and sample 2rz enters).
                let enter = &ys[(z + 2 * rz) * l..(z + 2 * rz + 1) * l];
                let leave = if z > 0 {
                    &ys[(z - 1) * l..z * l]
                } else {
                    &zeros[..]
                };
                *count = layout.step_at(&mut acc, (enter, leave), (i as usize, f), (part, avx2));
            }
            let o = row_mut(&mut out, x, j);
            for ((o, &f), (part, &count)) in o
                .iter_mut()
                .zip(&at.frac)
                .zip(at.parts.iter().zip(&at.counts))
            {
                let valid = !f.is_nan();
                invalid += !valid as u64;
                *o = layout.divide(valid, part, count, spec.zero, scale);
            }
        }
    }
    invalid
}

#[inline(always)]
fn add(o: &mut [i32], a: &[i32]) {
    for (o, &a) in o.iter_mut().zip(a) {
        *o = o.wrapping_add(a);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_leaves_every_box_sum_inside_an_i32() {
        for voxels in [1u64, 27, 729, 4913, 35937, MAX_VOXELS] {
            let s = fixed_scale(voxels).expect("a scale");
            assert!(2.0 / 3.0 * voxels as f64 * s + voxels as f64 <= i32::MAX as f64);
            assert!(s >= 2f64.powi(MIN_SCALE_BITS));
        }
        assert_eq!(fixed_scale(MAX_VOXELS + 1), None);
    }

    #[test]
    fn rounding_is_to_nearest_for_both_signs() {
        for (x, want) in [
            (2.4, 2),
            (2.6, 3),
            (-2.4, -2),
            (-2.6, -3),
            (0.0, 0),
            (-0.5, 0),
        ] {
            assert_eq!(round_signed(x), want, "{x}");
        }
    }
}
