//! The box kernel as one cache-friendly sweep: running sums along the samples and the
//! crosslines of each inline plane, then a running sum across planes through a ring of plane
//! sums — O(1) per voxel whatever the radius, with amplitudes mapped and results divided on
//! the fly, so that no field of the tile's size is ever written.
//!
//! Per input plane p: each row is mapped to fixed-point visibility and summed along the
//! samples (four rows at a time, so the running sums' dependency chains overlap); the rows are
//! summed along the crosslines into the plane sum B_p, kept in a ring of 2rx + 2 slots; the
//! running total S = Σ B over the last 2rx + 1 planes gains B_p and loses B_{p−2rx−1}, and
//! once full it is one output plane. All sums are integers below 2^53, equal to every other
//! exact kernel's and independent of bricking; with a constant divisor the final step is a
//! multiplication by its reciprocal (at most an f64 ulp from the others' division, invisible in
//! the f32 result but at rounding ties). Work splits into crossline strips (each with its own
//! halo rows) when a tile runs alone.

use ndarray::{Array3, ArrayView3, ArrayViewMut3};
use rayon::prelude::*;

use super::mapping::{Mapping, Normalisation};
use super::prepare::{is_linear, is_valid, visibility_of};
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
    let r = spec.radii;
    let n = [0, 1, 2].map(|a| (data.shape()[a] + lo[a] + hi[a]).saturating_sub(2 * r[a]));
    let mut out = Array3::zeros(n);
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
    let r = spec.radii;
    let n = [0, 1, 2].map(|a| (data.shape()[a] + lo[a] + hi[a]).saturating_sub(2 * r[a]));
    debug_assert_eq!(out.shape(), n);
    if n.contains(&0) {
        return 0;
    }
    // Strips of about STRIP_ROWS crosslines keep a plane's ring of sums in the core's L2
    // (measured: 20% faster at 256³ than whole planes), at the cost of their halo rows.
    // A multiple of the strips asked for, so that threads finish together.
    // Wide masks get wider strips: their ring outgrows L2 anyway, and halo rows cost more.
    let rows = STRIP_ROWS.max(4 * spec.radii[1]);
    let per = n[1].div_ceil(rows).div_ceil(strips.max(1));
    let strips = (strips.max(1) * per).clamp(1, n[1]);
    let mut views = Vec::new();
    let mut rest = out;
    let mut y0 = 0;
    for i in 0..strips {
        let y1 = (i + 1) * n[1] / strips;
        let (part, tail) = rest.split_at(ndarray::Axis(1), y1 - y0);
        views.push((y0, y1, part));
        rest = tail;
        y0 = y1;
    }
    let dims = [data.shape()[0], data.shape()[1], data.shape()[2]];
    // Rows are read in place wherever the samples are contiguous (a tile's view of a larger
    // volume included); anything else is copied to standard layout first.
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
    let view = Padded {
        data: slice,
        strides,
        dims,
        lo,
        hi,
    };
    views
        .into_par_iter()
        .filter(|(a, b, _)| a < b)
        .map(|(y0, y1, part)| strip(&view, spec, y0, y1, part))
        .sum()
}

/// A view with a virtual invalid halo: haloed coordinate h is data coordinate h − lo. Row
/// (i, j) of the data starts at element i·strides[0] + j·strides[1] and is contiguous (rows
/// found by index: per-row ndarray slicing costs more than a row's work).
struct Padded<'a> {
    data: &'a [f32],
    strides: [usize; 2],
    dims: [usize; 3],
    lo: [usize; 3],
    hi: [usize; 3],
}

impl Padded<'_> {
    fn shape(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.dims[a] + self.lo[a] + self.hi[a])
    }

    /// Haloed row (p, y) of the data, if it lies in the data.
    #[inline(always)]
    fn row(&self, p: usize, y: usize) -> Option<&[f32]> {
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
    let slots = 2 * rx + 2;
    let plane = ny * nz;
    // Row sums along the samples, plane sums in a ring, the running total (per lane).
    // Reused buffers (a fresh ring per tile costs a page fault per 4 KiB): each element of
    // these three is written before it is read; `mapped` and `valid` keep zeros in the halo.
    let mut zrows = scratch::take(lanes * rows_in * nz);
    let mut ring = scratch::take(lanes * slots * plane);
    let mut total = scratch::take(lanes * plane);
    let mut mapped = scratch::zeroed(4 * az);
    let mut valid = scratch::zeroed(4 * az);
    let linear = is_linear(spec.mapping);
    // (lo, 1 / (hi − lo)) of a proper range, for the mappings computed inline below.
    let range =
        (spec.norm.hi > spec.norm.lo).then(|| (spec.norm.lo, 1.0 / (spec.norm.hi - spec.norm.lo)));
    let ramp = range.filter(|_| linear);
    let seismic = match spec.mapping {
        Mapping::SeismicRamp { c, s, middle } => Some((*c, *s, middle.unwrap_or(0.5))),
        _ => None,
    };
    let inv = 1.0 / spec.scale;
    let mut invalid = 0u64;
    for p in 0..ax {
        // 1. Map and sum along the samples, four rows at a time.
        for q0 in (0..rows_in).step_by(4) {
            let g = (rows_in - q0).min(4);
            for q in 0..g {
                let (m, v) = (
                    &mut mapped[q * az..(q + 1) * az],
                    &mut valid[q * az..(q + 1) * az],
                );
                let Some(row) = data.row(p, y0 + q0 + q) else {
                    m.fill(0.0);
                    v.fill(0.0);
                    continue;
                };
                let (m, v) = (&mut m[pz..pz + row.len()], &mut v[pz..pz + row.len()]);
                let map = |a: f32| -> f64 {
                    round_fixed(visibility_of(a, spec.norm, spec.mapping, linear) * spec.scale)
                };
                if counted {
                    for ((m, v), &a) in m.iter_mut().zip(v.iter_mut()).zip(row) {
                        *m = map(a);
                        *v = is_valid(a) as u8 as f64;
                    }
                } else if let Some((lo, k)) = ramp {
                    // The linear mapping, branch-free so that it vectorises: the operations of
                    // `visibility_of` in its order (the same bits), invalid amplitudes as 0.
                    for (m, &a) in m.iter_mut().zip(row) {
                        let s = ((a as f64 - lo) * k).clamp(0.0, 1.0);
                        let q = round_fixed(s * spec.scale);
                        *m = if is_valid(a) { q } else { 0.0 };
                    }
                } else if let (Some((lo, k)), Some((c, top, mid))) = (range, seismic) {
                    // The seismic ramp, likewise branch-free.
                    for (m, &a) in m.iter_mut().zip(row) {
                        let s = ((a as f64 - lo) * k).clamp(0.0, 1.0);
                        let v = (((s - mid).abs() - c) / (top - c)).clamp(0.0, 1.0);
                        let q = round_fixed(v * spec.scale);
                        *m = if is_valid(a) { q } else { 0.0 };
                    }
                } else {
                    for (m, &a) in m.iter_mut().zip(row) {
                        *m = map(a);
                    }
                }
            }
            for lane in 0..lanes {
                let src = if lane == 0 { &mapped } else { &valid };
                let dst = &mut zrows[lane * rows_in * nz..(lane + 1) * rows_in * nz];
                running_rows(src, az, g, rz, &mut dst[q0 * nz..(q0 + g) * nz]);
            }
        }
        // 2–4, row by row while each row is in L1: sum the rows along the crosslines into
        // this plane's ring slot, update the running total across planes with it, and once the
        // total spans 2rx + 1 planes, divide it into an output row.
        let slot = p % slots;
        let old_slot = (p > 2 * rx).then(|| (p - 2 * rx - 1) % slots);
        let emit = p >= 2 * rx;
        let x = p.saturating_sub(2 * rx);
        let f = match &spec.divisor {
            Divisor::Constant(d) => inv * (1.0 / d),
            _ => 0.0,
        };
        for j in 0..ny {
            for lane in 0..lanes {
                let z = &zrows[lane * rows_in * nz..(lane + 1) * rows_in * nz];
                let line = |i: usize| &z[i * nz..(i + 1) * nz];
                let ring_at = |s: usize, j: usize| ((lane * slots + s) * ny + j) * nz;
                let at = ring_at(slot, j);
                if j == 0 {
                    let o = &mut ring[at..at + nz];
                    o.copy_from_slice(line(0));
                    for d in 1..=2 * ry {
                        add(o, line(d));
                    }
                } else {
                    // This row from the previous one: + the line entering, − the line leaving.
                    let (before, after) = ring.split_at_mut(at);
                    let prev = &before[at - nz..];
                    for (((o, p), a), b) in after[..nz]
                        .iter_mut()
                        .zip(prev)
                        .zip(line(j + 2 * ry))
                        .zip(line(j - 1))
                    {
                        *o = p + (a - b);
                    }
                }
                let t = &mut total[(lane * ny + j) * nz..(lane * ny + j + 1) * nz];
                let new = &ring[at..at + nz];
                match old_slot {
                    None if p == 0 => t.copy_from_slice(new),
                    None => add(t, new),
                    Some(os) => {
                        let old = &ring[ring_at(os, j)..ring_at(os, j) + nz];
                        for ((t, a), b) in t.iter_mut().zip(new).zip(old) {
                            *t += a - b;
                        }
                    }
                }
            }
            if !emit {
                continue;
            }
            let o = row_mut(&mut out, x, j);
            let c = data
                .row(p - rx, y0 + j + ry)
                .expect("centres lie in the data");
            let c = &c[rz - pz..rz - pz + nz];
            let t = &total[j * nz..(j + 1) * nz];
            let put = |sum: f64, a: f32, d: f64| divided(sum, inv, a, d);
            match &spec.divisor {
                Divisor::Constant(_) => {
                    // One multiplication instead of a division: (sum·2^-k)·(1/d) differs from
                    // (sum·2^-k)/d by at most an f64 ulp, which cannot move an f32 result that
                    // is representable (a constant region stays exact).
                    for ((o, &a), &sum) in o.iter_mut().zip(c).zip(t) {
                        *o = scaled(sum, f, a);
                    }
                }
                Divisor::Separable(cnt) => {
                    let sep = cnt[0][x] * cnt[1][y0 + j];
                    for (((o, &a), &sum), &cz) in o.iter_mut().zip(c).zip(t).zip(&cnt[2]) {
                        *o = put(sum, a, sep * cz);
                    }
                }
                Divisor::Counted => {
                    let n = &total[(ny + j) * nz..(ny + j + 1) * nz];
                    for (((o, &a), &sum), &d) in o.iter_mut().zip(c).zip(t).zip(n) {
                        *o = put(sum, a, d);
                    }
                }
            }
            invalid += c.iter().filter(|a| !is_valid(**a)).count() as u64;
        }
    }
    for b in [zrows, ring, total, mapped, valid] {
        scratch::give(b);
    }
    invalid
}

/// O of a centre amplitude `a` from its box sum (fixed point) with a constant divisor:
/// `f` = 2^-k / divisor, one multiplication; NaN where the centre is invalid.
#[inline(always)]
pub(super) fn scaled(sum: f64, f: f64, a: f32) -> f32 {
    if is_valid(a) {
        (sum * f) as f32
    } else {
        f32::NAN
    }
}

/// O of a centre amplitude `a` from its box sum (fixed point, `inv` = 2^-k) and its own
/// divisor `d` (valid weight); NaN where the centre is invalid or nothing valid is around it.
#[inline(always)]
pub(super) fn divided(sum: f64, inv: f64, a: f32, d: f64) -> f32 {
    if is_valid(a) && d > 0.0 {
        ((sum * inv) / d) as f32
    } else {
        f32::NAN
    }
}

/// Output row (x, y) of a strip's view (rows are contiguous: the view splits only crosslines).
#[inline(always)]
fn row_mut<'a>(out: &'a mut ArrayViewMut3<f32>, x: usize, y: usize) -> &'a mut [f32] {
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
        let mut s = [0.0f64; 4];
        for (q, s) in s.iter_mut().enumerate() {
            *s = src[q * len..q * len + 2 * r + 1].iter().sum();
            dst[q * m] = *s;
        }
        for k in 1..m {
            for q in 0..4 {
                s[q] += src[q * len + k + 2 * r] - src[q * len + k - 1];
                dst[q * m + k] = s[q];
            }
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

/// Nearest integer of a value in [0, 2^52) (ties to even), without a libm call.
#[inline]
pub fn round_fixed(x: f64) -> f64 {
    const BIG: f64 = 4503599627370496.0; // 2^52
    (x + BIG) - BIG
}
