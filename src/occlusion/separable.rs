//! Separable sums: a 3D box (or Gaussian) as three 1D passes, sample axis first.
//!
//! Box: a running sum per axis, O(1) per voxel whatever the radius. On fixed-point input
//! (integers held in f64, below 2^53) every addition is exact, so the result is independent of
//! where a row starts: bit-identical across bricking and threads, and equal to the brute force
//! on the same integers. Gaussian (and the distance-weighted numerator): a direct 1D
//! convolution per axis, O(r) per voxel, summed in a fixed order per output, so also
//! independent of bricking.
//!
//! Each pass shrinks its axis by 2r: the input carries a full halo, the output is the interior.
//! The y and x passes run over whole rows or planes at a time, so they vectorise.

use rayon::prelude::*;

use super::box_sweep::running_rows;
use super::scratch;

/// One 1D operation along an axis.
#[derive(Clone, Copy)]
pub enum Pass<'a> {
    /// Window sums of width 2r+1.
    Running(usize),
    /// Weighted sums with these 2r+1 weights (centre in the middle).
    Conv(&'a [f64]),
}

impl Pass<'_> {
    fn radius(&self) -> usize {
        match self {
            Pass::Running(r) => *r,
            Pass::Conv(w) => w.len() / 2,
        }
    }
}

/// Applies `passes` (x, y, z) to `field` of `shape`; returns the interior, of shape
/// `shape[a] − 2·r_a`.
pub fn separable(field: &[f64], shape: [usize; 3], passes: [Pass; 3]) -> (Vec<f64>, [usize; 3]) {
    let (a, s1) = pass_z(field, shape, passes[2]);
    let (b, s2) = pass_y(&a, s1, passes[1]);
    scratch::give(a);
    let out = pass_x(&b, s2, passes[0]);
    scratch::give(b);
    out
}

/// Along the sample axis, row by row: four rows at a time (the sweep's own row sums), so that
/// the running sums' four dependency chains overlap.
fn pass_z(f: &[f64], shape: [usize; 3], p: Pass) -> (Vec<f64>, [usize; 3]) {
    let r = p.radius();
    let n = shape[2];
    let m = n - 2 * r;
    let rows = shape[0] * shape[1];
    let mut out = match p {
        Pass::Running(_) => scratch::take(rows * m),
        Pass::Conv(_) => scratch::zeroed(rows * m),
    };
    if m == 0 {
        return (out, [shape[0], shape[1], 0]);
    }
    const G: usize = 4;
    out.par_chunks_mut(m * G)
        .zip(f.par_chunks(n * G))
        .for_each(|(o, inp)| match p {
            Pass::Running(r) => running_rows(inp, n, o.len() / m, r, o),
            Pass::Conv(w) => {
                for (o, row) in o.chunks_mut(m).zip(inp.chunks(n)) {
                    for (d, &wd) in w.iter().enumerate() {
                        for (ok, &v) in o.iter_mut().zip(&row[d..d + m]) {
                            *ok += wd * v;
                        }
                    }
                }
            }
        });
    (out, [shape[0], shape[1], m])
}

/// Rows of `len` values: o += a, o += a − b, o = a.
#[inline]
fn add(o: &mut [f64], a: &[f64]) {
    for (o, a) in o.iter_mut().zip(a) {
        *o += a;
    }
}

#[inline]
fn add_sub(o: &mut [f64], prev: &[f64], a: &[f64], b: &[f64]) {
    for (((o, p), a), b) in o.iter_mut().zip(prev).zip(a).zip(b) {
        *o = p + (a - b);
    }
}

#[inline]
fn axpy(o: &mut [f64], w: f64, a: &[f64]) {
    for (o, a) in o.iter_mut().zip(a) {
        *o += w * a;
    }
}

/// Along the crossline axis: per inline, over whole sample rows.
fn pass_y(f: &[f64], shape: [usize; 3], p: Pass) -> (Vec<f64>, [usize; 3]) {
    let r = p.radius();
    let [nx, ny, nz] = shape;
    let my = ny - 2 * r;
    let mut out = match p {
        Pass::Running(_) => scratch::take(nx * my * nz),
        Pass::Conv(_) => scratch::zeroed(nx * my * nz),
    };
    if my == 0 || nz == 0 {
        return (out, [nx, my, nz]);
    }
    out.par_chunks_mut(my * nz)
        .zip(f.par_chunks(ny * nz))
        .for_each(|(o, plane)| lines(o, plane, nz, my, p));
    (out, [nx, my, nz])
}

/// `out` holds `m` lines of `len`, `inp` holds m + 2r lines: the 1D operation over lines.
fn lines(out: &mut [f64], inp: &[f64], len: usize, m: usize, p: Pass) {
    let line = |i: usize| &inp[i * len..(i + 1) * len];
    match p {
        Pass::Running(r) => {
            let (first, _) = out.split_at_mut(len);
            first.fill(0.0);
            for d in 0..=2 * r {
                add(first, line(d));
            }
            for j in 1..m {
                let (done, rest) = out.split_at_mut(j * len);
                add_sub(
                    &mut rest[..len],
                    &done[(j - 1) * len..],
                    line(j + 2 * r),
                    line(j - 1),
                );
            }
        }
        Pass::Conv(w) => {
            for j in 0..m {
                let o = &mut out[j * len..(j + 1) * len];
                for (d, &wd) in w.iter().enumerate() {
                    axpy(o, wd, line(j + d));
                }
            }
        }
    }
}

/// Along the inline axis: planes, split into column blocks so that threads share the work.
fn pass_x(f: &[f64], shape: [usize; 3], p: Pass) -> (Vec<f64>, [usize; 3]) {
    let r = p.radius();
    let [nx, ny, nz] = shape;
    let mx = nx - 2 * r;
    let plane = ny * nz;
    let mut out = match p {
        Pass::Running(_) => scratch::take(mx * plane),
        Pass::Conv(_) => scratch::zeroed(mx * plane),
    };
    if mx == 0 || plane == 0 {
        return (out, [mx, ny, nz]);
    }
    // Blocks of the plane (4096 values: a cache-friendly strip), each swept along x.
    const BLOCK: usize = 4096;
    let blocks = plane.div_ceil(BLOCK);
    let out_ptr = SendPtr(out.as_mut_ptr());
    (0..blocks).into_par_iter().for_each(|b| {
        let lo = b * BLOCK;
        let hi = (lo + BLOCK).min(plane);
        let len = hi - lo;
        // SAFETY: blocks are disjoint column ranges of every output plane.
        let optr = out_ptr;
        let oline =
            |i: usize| unsafe { std::slice::from_raw_parts_mut(optr.0.add(i * plane + lo), len) };
        let iline = |i: usize| &f[i * plane + lo..i * plane + hi];
        match p {
            Pass::Running(r) => {
                let first = oline(0);
                first.fill(0.0);
                for d in 0..=2 * r {
                    add(first, iline(d));
                }
                for i in 1..mx {
                    let prev: &[f64] = oline(i - 1);
                    add_sub(oline(i), prev, iline(i + 2 * r), iline(i - 1));
                }
            }
            Pass::Conv(w) => {
                for i in 0..mx {
                    let o = oline(i);
                    for (d, &wd) in w.iter().enumerate() {
                        axpy(o, wd, iline(i + d));
                    }
                }
            }
        }
    });
    (out, [mx, ny, nz])
}

#[derive(Clone, Copy)]
struct SendPtr(*mut f64);
unsafe impl Send for SendPtr {}
unsafe impl Sync for SendPtr {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_box_equals_direct_sums() {
        let shape = [7, 6, 9];
        let f: Vec<f64> = (0..shape.iter().product::<usize>())
            .map(|i| ((i * 7919) % 101) as f64)
            .collect();
        let r = [1, 2, 3];
        let (out, s) = separable(
            &f,
            shape,
            [Pass::Running(1), Pass::Running(2), Pass::Running(3)],
        );
        assert_eq!(s, [5, 2, 3]);
        for x in 0..s[0] {
            for y in 0..s[1] {
                for z in 0..s[2] {
                    let mut want = 0.0;
                    for dx in 0..=2 * r[0] {
                        for dy in 0..=2 * r[1] {
                            for dz in 0..=2 * r[2] {
                                want += f[((x + dx) * shape[1] + y + dy) * shape[2] + z + dz];
                            }
                        }
                    }
                    assert_eq!(out[(x * s[1] + y) * s[2] + z], want);
                }
            }
        }
        let w = [0.5, 1.0, 0.5];
        let (g, _) = separable(&f, shape, [Pass::Conv(&w), Pass::Conv(&w), Pass::Conv(&w)]);
        let (b, _) = separable(&f, shape, [Pass::Running(1); 3]);
        assert!(g.iter().zip(&b).all(|(g, b)| g <= b));
    }
}
