//! The histogram sweep's intensity basis (`bilateral_sweep.rs`): B uniform cubic B-splines on
//! [0, 1], and the range weight's least-squares coefficients in that basis.
//!
//! Function k (k = 0..B) is β(s/h − k + 1), centred at (k − 1)·h with h = 1/(B − 3), where β is
//! the cubic B-spline (support 4h, β(0) = 2/3). At any s four functions are non-zero, with
//! weights in [0, 2/3] that sum to 1. For each centre intensity t the range weight
//! w_r(s − t) = e^(−(s − t)²/2σr²) is fitted by least squares over s ∈ [0, 1]:
//! w_r(s − t) ≈ Σ_k φ_k(s)·a_k(t), and for the linear mapping's numerator
//! s·w_r(s − t) ≈ Σ_k φ_k(s)·n_k(t). Against sampling w_r at B nodes and interpolating by
//! Lagrange's cubic (the level kernel's approximation) the fit errs over ten times less at the
//! same B (`bilateral.rs`'s tests measure both), so the sweep needs fewer lanes for the same
//! error.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The four non-zero functions' weights at position v ∈ [0, 1] within an interval, for the
/// functions centred one before it, at its start, at its end and one after it.
#[inline(always)]
pub fn weights(v: f32) -> [f32; 4] {
    let (v2, v3) = (v * v, v * v * v);
    let u = 1.0 - v;
    [
        u * u * u * (1.0 / 6.0),
        (2.0 / 3.0) - v2 + 0.5 * v3,
        (1.0 / 6.0) + 0.5 * (v + v2 - v3),
        v3 * (1.0 / 6.0),
    ]
}

/// The cubic B-spline β(x) (support |x| < 2), in f64.
fn beta(x: f64) -> f64 {
    let x = x.abs();
    if x < 1.0 {
        2.0 / 3.0 - x * x + 0.5 * x * x * x
    } else if x < 2.0 {
        (2.0 - x).powi(3) / 6.0
    } else {
        0.0
    }
}

/// Gauss–Legendre's 8 points on [−1, 1] (±x, weight): exact for polynomials of degree 15.
const GAUSS: [(f64, f64); 4] = [
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_3),
];

/// The fitted coefficients at centre intensities t_i = i·h/`steps`, i = 0..rows (one row past
/// t = 1, for interpolating between rows): row-major, `bins` per row.
pub struct Fit {
    pub rows: usize,
    /// a_k(t_i): the divisor's.
    pub den: Vec<f64>,
    /// n_k(t_i): the linear mapping's numerator.
    pub num: Vec<f64>,
}

/// The fit for B = `bins` (4..) and σr, at `steps` rows per interval, cached: the sweep builds
/// its layout once per tile, and the fit costs more than a small tile's sweep.
pub fn fit(bins: usize, sigma: f64, steps: usize) -> Arc<Fit> {
    type Cache = Mutex<HashMap<(usize, u64, usize), Arc<Fit>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (bins, sigma.to_bits(), steps);
    let cache = CACHE.get_or_init(Default::default);
    if let Some(f) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return f.clone();
    }
    let f = Arc::new(least_squares(bins, sigma, steps));
    let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
    if cache.len() >= 16 {
        cache.clear();
    }
    cache.insert(key, f.clone());
    f
}

fn least_squares(bins: usize, sigma: f64, steps: usize) -> Fit {
    assert!(bins >= 4 && steps >= 1);
    let intervals = bins - 3;
    let h = 1.0 / intervals as f64;
    // Quadrature points over [0, 1]: per interval, its index and (v, weight·h).
    let points: Vec<(usize, f64, f64)> = (0..intervals)
        .flat_map(|i| {
            GAUSS
                .iter()
                .flat_map(|&(x, w)| [(-x, w), (x, w)])
                .map(move |(x, w)| (i, 0.5 * (x + 1.0), 0.5 * w * h))
        })
        .collect();
    // φ_{i+j} at position v of interval i, j = 0..4.
    let phi = |v: f64| [0, 1, 2, 3].map(|j| beta(v + 1.0 - j as f64));
    // The Gram matrix ∫ φ_j φ_k (half-bandwidth 3), factored as L·Lᵀ.
    let mut gram = vec![0f64; bins * bins];
    for &(i, v, w) in &points {
        let p = phi(v);
        for a in 0..4 {
            for b in 0..4 {
                gram[(i + a) * bins + i + b] += w * p[a] * p[b];
            }
        }
    }
    let chol = cholesky(gram, bins);
    let rows = intervals * steps + 2;
    let (mut den, mut num) = (
        Vec::with_capacity(rows * bins),
        Vec::with_capacity(rows * bins),
    );
    let alpha = 1.0 / (2.0 * sigma * sigma);
    for r in 0..rows {
        let t = r as f64 * h / steps as f64;
        let (mut bd, mut bn) = (vec![0f64; bins], vec![0f64; bins]);
        for &(i, v, w) in &points {
            let s = (i as f64 + v) * h;
            let k = w * (-(s - t) * (s - t) * alpha).exp();
            for (j, p) in phi(v).into_iter().enumerate() {
                bd[i + j] += k * p;
                bn[i + j] += k * p * s;
            }
        }
        den.extend(solve(&chol, bins, bd));
        num.extend(solve(&chol, bins, bn));
    }
    Fit { rows, den, num }
}

/// The Cholesky factor L (lower, row-major) of a symmetric positive definite band matrix of
/// half-bandwidth 3.
fn cholesky(mut a: Vec<f64>, n: usize) -> Vec<f64> {
    for j in 0..n {
        let lo = j.saturating_sub(3);
        let d = a[j * n + j] - (lo..j).map(|k| a[j * n + k].powi(2)).sum::<f64>();
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..(j + 4).min(n) {
            let s = a[i * n + j]
                - (i.saturating_sub(3)..j)
                    .map(|k| a[i * n + k] * a[j * n + k])
                    .sum::<f64>();
            a[i * n + j] = s / d;
        }
    }
    a
}

/// x with L·Lᵀ·x = b.
fn solve(l: &[f64], n: usize, mut b: Vec<f64>) -> Vec<f64> {
    for i in 0..n {
        let s: f64 = (i.saturating_sub(3)..i).map(|k| l[i * n + k] * b[k]).sum();
        b[i] = (b[i] - s) / l[i * n + i];
    }
    for i in (0..n).rev() {
        let s: f64 = (i + 1..(i + 4).min(n)).map(|k| l[k * n + i] * b[k]).sum();
        b[i] = (b[i] - s) / l[i * n + i];
    }
    b
}

/// The fit's largest error over s ∈ [0, 1] and its rows' t, for the range weight and the numerator's s·w_r.
#[cfg(test)]
pub(super) fn worst_error(bins: usize, sigma: f64) -> (f64, f64) {
    let steps = 4;
    let f = fit(bins, sigma, steps);
    let h = 1.0 / (bins - 3) as f64;
    let mut err = (0f64, 0f64);
    for r in 0..f.rows - 1 {
        let t = r as f64 * h / steps as f64;
        for q in 0..=400 {
            let s = q as f64 / 400.0;
            let u = (s / h).min((bins - 4) as f64 + 1.0);
            let i = (u.floor() as usize).min(bins - 4);
            let p = [0, 1, 2, 3].map(|j| beta(u - i as f64 + 1.0 - j as f64));
            let at = |c: &[f64]| (0..4).map(|j| p[j] * c[r * bins + i + j]).sum::<f64>();
            let w = (-(s - t) * (s - t) / (2.0 * sigma * sigma)).exp();
            err.0 = err.0.max((at(&f.den) - w).abs());
            err.1 = err.1.max((at(&f.num) - s * w).abs());
        }
    }
    err
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_degree_fifteen_exactly() {
        let integral = |p: i32| -> f64 {
            GAUSS
                .iter()
                .map(|&(x, w)| w * (x.powi(p) + (-x).powi(p)))
                .sum()
        };
        for p in 0..=15 {
            let exact = if p % 2 == 0 {
                2.0 / (p + 1) as f64
            } else {
                0.0
            };
            assert!((integral(p) - exact).abs() < 1e-14, "x^{p}");
        }
    }

    #[test]
    fn the_weights_are_the_b_spline_and_a_partition_of_unity() {
        for i in 0..=16 {
            let v = i as f32 / 16.0;
            let w = weights(v);
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            for (j, w) in w.into_iter().enumerate() {
                assert!((w as f64 - beta(v as f64 + 1.0 - j as f64)).abs() < 1e-6);
                assert!((0.0..=2.0 / 3.0 + 1e-6).contains(&w));
            }
        }
    }

    #[test]
    fn the_fit_errs_as_measured_in_its_docs() {
        let (d, n) = worst_error(24, 0.1);
        assert!(d < 4e-4 && n < 4e-4, "{d:e} {n:e}");
        let (d, _) = worst_error(16, 0.1);
        assert!(d > 1e-3 && d < 5e-3, "{d:e}");
    }
}
