//! The box kernel as one cache-friendly sweep: a running sum across inline planes, then
//! running sums along the crosslines and the samples of each plane — O(1) per voxel whatever
//! the radius, with amplitudes mapped and results divided on the fly, so that no field of the
//! tile's size is ever written.
//!
//! Per input plane p: the running sum X over the last 2rx + 1 planes of the fixed-point visibility
//! gains plane p and loses plane p − 2rx − 1, both mapped from their amplitudes as they are read
//! (mapping a plane twice costs less than keeping 2rx + 2 planes of sums, which outgrow the caches
//! for wide masks; for narrow masks the two cost about the same). Once X spans 2rx + 1 planes, its
//! rows are summed along the crosslines (vectorised along the samples) and then along the samples
//! (four rows at a time, so the running sums' dependency chains overlap), and divided into one
//! output plane. All sums are integers below 2^53, equal to every other exact kernel's whatever
//! their order, and independent of bricking; with a constant divisor the final step is a
//! multiplication by its reciprocal (at most an f64 ulp from the others' division, invisible in the
//! f32 result but at rounding ties). Work splits into crossline strips (each with its own halo
//! rows) when a tile runs alone.

use ndarray::{Array3, ArrayView3, ArrayViewMut3};
use rayon::prelude::*;

use super::divide::{divided, scaled};
use super::mapping::{Mapping, Normalisation};
use super::prepare::{is_linear, is_valid, round_fixed, visibility_of};
use super::scratch;

/// What the sweep needs besides the data.
pub struct SweepSpec<'a> {
    pub norm: Normalisation,
    pub mapping: &'a Mapping,
    /// The fixed-point scale 2^k.
    pub scale: f64,
    pub radii: [usize; 3],
    /// The divisor: `None` for per-voxel valid counts (summed alongside), or a constant.
    pub divisor: Divisor<'a>,
}

/// How the sweep divides.
pub enum Divisor<'a> {
    /// The full mask weight (`zero`), or counts that do not vary (no invalid voxel).
    Constant(f64),
    /// Per-axis in-volume counts, multiplied (`normalized` without invalid voxels inside).
    Separable(&'a [Vec<f64>; 3]),
    /// Valid voxels counted by the same sweep (`normalized` with invalid voxels).
    Counted,
}

/// Crosslines per strip, about.
const STRIP_ROWS: usize = 128;

/// The box sums' interior: `data` seen with `lo[a]` voxels of invalid halo before it and `hi[a]`
/// after it on axis a (virtual: never stored, summed as zeros), computed in `strips` crossline
/// strips. Returns the output (the haloed shape less 2·radii) and its invalid centres.
pub fn box_sweep(
    data: ArrayView3<f32>,
    lo: [usize; 3],
    hi: [usize; 3],
    spec: &SweepSpec,
    strips: usize,
) -> (Array3<f32>, u64) {
    let n = interior(&data, lo, hi, spec.radii);
    let mut out = scratch::output_zeros(n);
    let invalid = box_sweep_into(data, lo, hi, spec, strips, out.view_mut());
    (out, invalid)
}

/// [`box_sweep`] into `out` (of the output's shape; its rows contiguous along the samples).
pub fn box_sweep_into(
    data: ArrayView3<f32>,
    lo: [usize; 3],
    hi: [usize; 3],
    spec: &SweepSpec,
    strips: usize,
    out: ArrayViewMut3<f32>,
) -> u64 {
    let n = interior(&data, lo, hi, spec.radii);
    debug_assert_eq!(out.shape(), n);
    if n.contains(&0) {
        return 0;
    }
    // Strips of about STRIP_ROWS crosslines keep a strip's running sums in the core's L2, at
    // the cost of their halo rows; wide masks get wider strips, as halo rows cost more.
    let rows = STRIP_ROWS.max(8 * spec.radii[1]);
    let views = split_strips(out, rows, strips);
    with_padded(data, lo, hi, |view| {
        views
            .into_par_iter()
            .map(|(y0, y1, part)| strip(view, spec, y0, y1, part))
            .sum()
    })
}

/// The output shape of a box sweep of radii `r` over `data` with `lo` and `hi` voxels of
/// virtual halo: the haloed shape less 2r (0 where the halo is wider).
pub(super) fn interior(
    data: &ArrayView3<f32>,
    lo: [usize; 3],
    hi: [usize; 3],
    r: [usize; 3],
) -> [usize; 3] {
    [0, 1, 2].map(|a| (data.shape()[a] + lo[a] + hi[a]).saturating_sub(2 * r[a]))
}

/// `out` split along the crosslines into strips of about `rows`, a multiple of `strips` of
/// them (so that threads finish together): (first, end, view) each, none empty.
pub(super) fn split_strips(
    out: ArrayViewMut3<f32>,
    rows: usize,
    strips: usize,
) -> Vec<(usize, usize, ArrayViewMut3<f32>)> {
    let n = out.shape()[1];
    let per = n.div_ceil(rows.max(1)).div_ceil(strips.max(1));
    let strips = (strips.max(1) * per).clamp(1, n.max(1));
    let mut views = Vec::new();
    let mut rest = out;
    let mut y0 = 0;
    for i in 0..strips {
        let y1 = (i + 1) * n / strips;
        let (part, tail) = rest.split_at(ndarray::Axis(1), y1 - y0);
        if y0 < y1 {
            views.push((y0, y1, part));
        }
        rest = tail;
        y0 = y1;
    }
    views
}

/// `f` over `data` seen with `lo[a]` voxels of virtual invalid halo before it and `hi[a]` after
/// it on axis a. Rows are read in place wherever the samples are contiguous (a tile's view of
/// a larger volume included); anything else is copied to standard layout first.
pub(super) fn with_padded<R>(
    data: ArrayView3<f32>,
    lo: [usize; 3],
    hi: [usize; 3],
    f: impl FnOnce(&Padded) -> R,
) -> R {
    let dims = [data.shape()[0], data.shape()[1], data.shape()[2]];
    let standard;
    let st = data.strides();
    let (slice, strides) = if st[2] == 1 && st[0] >= 0 && st[1] >= 0 && !dims.contains(&0) {
        let span = (dims[0] - 1) * st[0] as usize + (dims[1] - 1) * st[1] as usize + dims[2];
        // SAFETY: the view's elements all lie in `span` elements from its first (strides are
        // non-negative and the samples contiguous), inside the array it views, borrowed for
        // the view's lifetime; they are only read.
        let all = unsafe { std::slice::from_raw_parts(data.as_ptr(), span) };
        (all, [st[0] as usize, st[1] as usize])
    } else {
        standard = data.as_standard_layout().into_owned();
        (
            standard.as_slice().expect("standard layout"),
            [dims[1] * dims[2], dims[2]],
        )
    };
    f(&Padded {
        data: slice,
        strides,
        dims,
        lo,
        hi,
    })
}

/// A view with a virtual invalid halo: haloed coordinate h is data coordinate h − lo. Row
/// (i, j) of the data starts at element i·strides[0] + j·strides[1] and is contiguous (rows
/// found by index: per-row ndarray slicing costs more than a row's work).
pub(super) struct Padded<'a> {
    data: &'a [f32],
    strides: [usize; 2],
    pub(super) dims: [usize; 3],
    pub(super) lo: [usize; 3],
    hi: [usize; 3],
}

impl Padded<'_> {
    pub(super) fn shape(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.dims[a] + self.lo[a] + self.hi[a])
    }

    /// Haloed row (p, y) of the data, if it lies in the data.
    #[inline(always)]
    pub(super) fn row(&self, p: usize, y: usize) -> Option<&[f32]> {
        let (dp, dy) = (p.checked_sub(self.lo[0])?, y.checked_sub(self.lo[1])?);
        if dp >= self.dims[0] || dy >= self.dims[1] {
            return None;
        }
        let start = dp * self.strides[0] + dy * self.strides[1];
        Some(&self.data[start..start + self.dims[2]])
    }
}

/// Output crosslines y0..y1 (interior coordinates), all inlines and samples, into `out`;
/// returns the invalid centres. Compiled twice, for AVX2 (chosen at run time) and for
/// baseline x86-64: both do the same IEEE operations in the same order (Rust never fuses a
/// multiply and an add), so they give the same bits.
fn strip(data: &Padded, spec: &SweepSpec, y0: usize, y1: usize, out: ArrayViewMut3<f32>) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { strip_avx2(data, spec, y0, y1, out) };
    }
    strip_impl(data, spec, y0, y1, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn strip_avx2(
    data: &Padded,
    spec: &SweepSpec,
    y0: usize,
    y1: usize,
    out: ArrayViewMut3<f32>,
) -> u64 {
    strip_impl(data, spec, y0, y1, out)
}

#[inline(always)]
fn strip_impl(
    data: &Padded,
    spec: &SweepSpec,
    y0: usize,
    y1: usize,
    mut out: ArrayViewMut3<f32>,
) -> u64 {
    let [rx, ry, rz] = spec.radii;
    let [ax, _, az] = data.shape();
    let pz = data.lo[2];
    let nz = az - 2 * rz;
    let ny = y1 - y0;
    let rows_in = ny + 2 * ry;
    let counted = matches!(spec.divisor, Divisor::Counted);
    let lanes = if counted { 2 } else { 1 };
    let lane_len = rows_in * az;
    // The running sum across planes of the mapped rows (haloed; its halo columns stay zero),
    // four rows' sums along the crosslines, and then along the samples (per lane). Reused
    // buffers: `ysums` and `zsums` are written before they are read.
    let mut across = scratch::zeroed(lanes * lane_len);
    let mut ysums = scratch::take(lanes * 4 * az);
    let mut zsums = scratch::take(lanes * 4 * nz);
    // Invalid centres per output row of the last rx + 1 planes, counted as a plane enters.
    let centre_slots = rx + 1;
    let mut centre_bad = vec![0u32; centre_slots * ny];
    let linear = is_linear(spec.mapping);
    // (lo, 1 / (hi − lo)) of a proper range, for the mappings computed inline below.
    let range =
        (spec.norm.hi > spec.norm.lo).then(|| (spec.norm.lo, 1.0 / (spec.norm.hi - spec.norm.lo)));
    let ramp = range.filter(|_| linear);
    let seismic = match spec.mapping {
        Mapping::SeismicRamp { c, s, middle } => Some((*c, *s, middle.unwrap_or(0.5))),
        _ => None,
    };
    let scale = spec.scale;
    let inv = 1.0 / scale;
    let f = match &spec.divisor {
        Divisor::Constant(d) => inv * (1.0 / d),
        _ => 0.0,
    };
    let mut invalid = 0u64;
    for p in 0..ax {
        // 1. The running sum across planes gains plane p and loses plane p − 2rx − 1, each
        //    mapped again from its amplitudes (cheaper than keeping 2rx + 1 planes of sums,
        //    which outgrow the caches).
        let old = p.checked_sub(2 * rx + 1);
        let (values, valids) = across.split_at_mut(lane_len);
        for q in 0..rows_in {
            let enter = data.row(p, y0 + q);
            let leave = old.and_then(|o| data.row(o, y0 + q));
            if enter.is_none() && leave.is_none() {
                continue;
            }
            // Rows ahead are fetched: a row is a short run of pages, and the hardware
            // prefetcher starts afresh at each one.
            prefetch(data.row(p, y0 + q + PREFETCH_ROWS));
            if let Some(o) = old {
                prefetch(data.row(o, y0 + q + PREFETCH_ROWS));
            }
            let len = data.dims[2];
            if let (Some(row), true) = (enter, (ry..ry + ny).contains(&q)) {
                let c = &row[rz - pz..rz - pz + nz];
                centre_bad[p % centre_slots * ny + q - ry] =
                    c.iter().filter(|a| !is_valid(**a)).count() as u32;
            }
            let x = &mut values[q * az + pz..q * az + pz + len];
            if let Some((lo, k)) = ramp {
                // The linear mapping, branch-free so that it vectorises: the operations of
                // `visibility_of` in its order (the same bits), invalid amplitudes as 0.
                accumulate(x, enter, leave, |a| {
                    let s = ((a as f64 - lo) * k).clamp(0.0, 1.0);
                    let q = round_fixed(s * scale);
                    if is_valid(a) {
                        q
                    } else {
                        0.0
                    }
                });
            } else if let (Some((lo, k)), Some((c, top, mid))) = (range, seismic) {
                // The seismic ramp, likewise branch-free.
                accumulate(x, enter, leave, |a| {
                    let s = ((a as f64 - lo) * k).clamp(0.0, 1.0);
                    let v = (((s - mid).abs() - c) / (top - c)).clamp(0.0, 1.0);
                    let q = round_fixed(v * scale);
                    if is_valid(a) {
                        q
                    } else {
                        0.0
                    }
                });
            } else {
                accumulate(x, enter, leave, |a| {
                    round_fixed(visibility_of(a, spec.norm, spec.mapping, linear) * scale)
                });
            }
            if counted {
                let v = &mut valids[q * az + pz..q * az + pz + len];
                accumulate(v, enter, leave, |a| is_valid(a) as u8 as f64);
            }
        }
        if p < 2 * rx {
            continue;
        }
        // 2–4, four output rows at a time while they are in L1: sum the running sums along
        // the crosslines (vectorised along the samples), those along the samples (four
        // independent running sums), and divide them into output rows.
        let x = p - 2 * rx;
        for j0 in (0..ny).step_by(4) {
            let g = (ny - j0).min(4);
            for lane in 0..lanes {
                let src = &across[lane * lane_len..(lane + 1) * lane_len];
                let line = |i: usize| &src[i * az..(i + 1) * az];
                let ys = &mut ysums[lane * 4 * az..(lane + 1) * 4 * az];
                for q in 0..g {
                    let j = j0 + q;
                    if j == 0 {
                        let o = &mut ys[..az];
                        o.copy_from_slice(line(0));
                        for d in 1..=2 * ry {
                            add(o, line(d));
                        }
                        continue;
                    }
                    // This row from the previous one: + the line entering, − the line leaving.
                    let prev = if q == 0 { 3 } else { q - 1 };
                    let (o, before) = pair_mut(ys, az, q, prev);
                    for (((o, b), e), l) in o
                        .iter_mut()
                        .zip(before)
                        .zip(line(j + 2 * ry))
                        .zip(line(j - 1))
                    {
                        *o = b + (e - l);
                    }
                }
                let zs = &mut zsums[lane * 4 * nz..(lane + 1) * 4 * nz];
                running_rows(ys, az, g, rz, &mut zs[..g * nz]);
            }
            for q in 0..g {
                let j = j0 + q;
                let o = row_mut(&mut out, x, j);
                let t = &zsums[q * nz..(q + 1) * nz];
                let n = counted.then(|| &zsums[(4 + q) * nz..(5 + q) * nz]);
                let bad = centre_bad[(p - rx) % centre_slots * ny + j];
                if bad == 0 {
                    // No invalid centre in this row: its amplitudes need not be read again.
                    emit_row(o, std::iter::repeat(1.0), t, n, spec, f, inv, x, y0 + j);
                } else {
                    let c = data
                        .row(p - rx, y0 + j + ry)
                        .expect("centres lie in the data");
                    let c = &c[rz - pz..rz - pz + nz];
                    emit_row(o, c.iter().copied(), t, n, spec, f, inv, x, y0 + j);
                    invalid += bad as u64;
                }
            }
        }
    }
    for b in [across, ysums, zsums] {
        scratch::give(b);
    }
    invalid
}

/// `x` += map(enter) − map(leave), elementwise, for the rows present (of x's length).
#[inline(always)]
fn accumulate(
    x: &mut [f64],
    enter: Option<&[f32]>,
    leave: Option<&[f32]>,
    map: impl Fn(f32) -> f64,
) {
    match (enter, leave) {
        (Some(e), Some(l)) => {
            for ((x, &e), &l) in x.iter_mut().zip(e).zip(l) {
                *x += map(e) - map(l);
            }
        }
        (Some(e), None) => {
            for (x, &e) in x.iter_mut().zip(e) {
                *x += map(e);
            }
        }
        (None, Some(l)) => {
            for (x, &l) in x.iter_mut().zip(l) {
                *x -= map(l);
            }
        }
        (None, None) => {}
    }
}

/// One output row from its box sums `t` (fixed point) and the centre amplitudes (`n`: the
/// valid counts when the sweep counts them), dividing as `spec` says: (x, y) is the row's
/// inline and crossline, for separable counts.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn emit_row(
    o: &mut [f32],
    centres: impl Iterator<Item = f32>,
    t: &[f64],
    n: Option<&[f64]>,
    spec: &SweepSpec,
    f: f64,
    inv: f64,
    x: usize,
    y: usize,
) {
    match (&spec.divisor, n) {
        (Divisor::Constant(_), _) => {
            // One multiplication instead of a division: (sum·2^-k)·(1/d) differs from
            // (sum·2^-k)/d by at most an f64 ulp, which cannot move an f32 result that is
            // representable (a constant region stays exact).
            for ((o, a), &sum) in o.iter_mut().zip(centres).zip(t) {
                *o = scaled(sum, f, a);
            }
        }
        (Divisor::Separable(cnt), _) => {
            let sep = cnt[0][x] * cnt[1][y];
            for (((o, a), &sum), &cz) in o.iter_mut().zip(centres).zip(t).zip(&cnt[2]) {
                *o = divided(sum, inv, a, sep * cz);
            }
        }
        (Divisor::Counted, Some(n)) => {
            for (((o, a), &sum), &d) in o.iter_mut().zip(centres).zip(t).zip(n) {
                *o = divided(sum, inv, a, d);
            }
        }
        (Divisor::Counted, None) => unreachable!("a counting sweep passes its counts"),
    }
}

/// Rows ahead of the one being read that are fetched into cache.
pub(super) const PREFETCH_ROWS: usize = 2;

/// Asks for a row's cache lines (a hint; nothing on other targets).
#[inline(always)]
pub(super) fn prefetch(row: Option<&[f32]>) {
    #[cfg(target_arch = "x86_64")]
    if let Some(row) = row {
        for line in row.chunks(16) {
            // SAFETY: SSE is part of x86-64; a prefetch has no effect on memory.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    line.as_ptr() as *const i8
                )
            };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// Row `a` of `buf` (rows of `len`) mutably and row `b` (≠ a) shared.
#[inline(always)]
fn pair_mut(buf: &mut [f64], len: usize, a: usize, b: usize) -> (&mut [f64], &[f64]) {
    debug_assert_ne!(a, b);
    if a < b {
        let (lo, hi) = buf.split_at_mut(b * len);
        (&mut lo[a * len..(a + 1) * len], &hi[..len])
    } else {
        let (lo, hi) = buf.split_at_mut(a * len);
        (&mut hi[..len], &lo[b * len..(b + 1) * len])
    }
}

/// Output row (x, y) of a strip's view (rows are contiguous: the view splits only crosslines).
#[inline(always)]
pub(super) fn row_mut<'a>(out: &'a mut ArrayViewMut3<f32>, x: usize, y: usize) -> &'a mut [f32] {
    let (st, nz) = (out.strides().to_vec(), out.shape()[2]);
    debug_assert_eq!(st[2], 1);
    let offset = x as isize * st[0] + y as isize * st[1];
    // SAFETY: (x, y) lies in the view (callers loop over its shape), the row's nz values are
    // contiguous (stride 1 along the samples), and the borrow of `out` is held for 'a.
    unsafe { std::slice::from_raw_parts_mut(out.as_mut_ptr().offset(offset), nz) }
}

/// Window sums of width 2r+1 along `g` rows of `src` (rows of `len`), into rows of len − 2r.
#[inline(always)]
pub(super) fn running_rows(src: &[f64], len: usize, g: usize, r: usize, dst: &mut [f64]) {
    let m = len - 2 * r;
    if g == 4 {
        // Rows cut to exactly the lengths read, so that the loop has no bounds checks:
        // entering values (from 2r + 1 on), leaving values, and outputs from the second on.
        let w = m - 1;
        let rows: [&[f64]; 4] = std::array::from_fn(|q| &src[q * len..(q + 1) * len]);
        let enter: [&[f64]; 4] = rows.map(|row| &row[2 * r + 1..][..w]);
        let leave: [&[f64]; 4] = rows.map(|row| &row[..w]);
        let mut s: [f64; 4] = rows.map(|row| row[..2 * r + 1].iter().sum());
        let (d0, rest) = dst.split_at_mut(m);
        let (d1, rest) = rest.split_at_mut(m);
        let (d2, d3) = rest.split_at_mut(m);
        let d = [d0, d1, d2, &mut d3[..m]];
        for q in 0..4 {
            d[q][0] = s[q];
        }
        let [o0, o1, o2, o3] = d.map(|d| &mut d[1..][..w]);
        for k in 0..w {
            s[0] += enter[0][k] - leave[0][k];
            s[1] += enter[1][k] - leave[1][k];
            s[2] += enter[2][k] - leave[2][k];
            s[3] += enter[3][k] - leave[3][k];
            o0[k] = s[0];
            o1[k] = s[1];
            o2[k] = s[2];
            o3[k] = s[3];
        }
    } else {
        for q in 0..g {
            let row = &src[q * len..(q + 1) * len];
            let o = &mut dst[q * m..(q + 1) * m];
            let mut s: f64 = row[..2 * r + 1].iter().sum();
            o[0] = s;
            for k in 1..m {
                s += row[k + 2 * r] - row[k - 1];
                o[k] = s;
            }
        }
    }
}

#[inline(always)]
fn add(o: &mut [f64], a: &[f64]) {
    for (o, a) in o.iter_mut().zip(a) {
        *o += a;
    }
}
