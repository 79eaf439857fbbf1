//! The largest eigenvalue of a small symmetric matrix (the covariance of a coherence window):
//! Householder reduction to a tridiagonal matrix, then its largest root by Laguerre's method
//! safeguarded by the Sturm sequence's bisection (LAPACK's `dsytrd` + `dstebz`), in f64.
//!
//! Both steps are backward stable and every loop is bounded: the reduction is n − 2 reflections,
//! the root search at most [`MAX_BISECTIONS`] steps (Laguerre's, bisection's where Laguerre's
//! would leave the bracket) within a Gershgorin bracket, stopping once the step or the bracket is a few
//! ulps. So the answer is accurate to about 1e-15 of the matrix's norm
//! whatever the spectrum (no convergence to wait for when the top eigenvalues are close), and a
//! NaN in the matrix gives NaN, never a hang.

/// The most steps of the root search (bisection alone shrinks the bracket below one ulp in
/// about 60).
pub const MAX_BISECTIONS: usize = 128;

/// Buffers for matrices up to n × n.
#[derive(Clone, Debug, Default)]
pub struct Eigen {
    d: Vec<f64>,
    e: Vec<f64>,
    v: Vec<f64>,
    p: Vec<f64>,
}

impl Eigen {
    pub fn new(n: usize) -> Eigen {
        Eigen {
            d: vec![0.0; n],
            e: vec![0.0; n],
            v: vec![0.0; n],
            p: vec![0.0; n],
        }
    }

    /// λ_max of the symmetric n × n matrix `a` (row major; overwritten). 0 for n = 0.
    pub fn largest(&mut self, a: &mut [f64], n: usize) -> f64 {
        if n == 0 || a.len() < n * n {
            return 0.0;
        }
        if n == 1 {
            return a[0];
        }
        for b in [&mut self.d, &mut self.e, &mut self.v, &mut self.p] {
            if b.len() < n {
                b.resize(n, 0.0);
            }
        }
        let (d, e, v, p) = (&mut self.d, &mut self.e, &mut self.v, &mut self.p);
        // Householder: the reflection H = I − 2vvᵀ zeroes column k below its subdiagonal;
        // A' ← H A' H on the trailing block, as A' − 2(v qᵀ + q vᵀ), p = A'v, q = p − (vᵀp) v.
        for k in 0..n - 2 {
            d[k] = a[k * n + k];
            let m = n - k - 1;
            let at = |i: usize, j: usize| (k + 1 + i) * n + k + 1 + j;
            let x0 = a[(k + 1) * n + k];
            let norm2: f64 = (k + 1..n).map(|i| a[i * n + k] * a[i * n + k]).sum();
            if norm2 == 0.0 {
                e[k] = 0.0;
                continue;
            }
            let norm = norm2.sqrt();
            let alpha = if x0 >= 0.0 { -norm } else { norm };
            e[k] = alpha;
            for i in 0..m {
                v[i] = a[(k + 1 + i) * n + k];
            }
            v[0] -= alpha;
            let vnorm = (norm2 - x0 * x0 + v[0] * v[0]).sqrt();
            for vi in v.iter_mut().take(m) {
                *vi /= vnorm;
            }
            for i in 0..m {
                p[i] = (0..m).map(|j| a[at(i, j)] * v[j]).sum();
            }
            let kk: f64 = (0..m).map(|i| v[i] * p[i]).sum();
            for i in 0..m {
                p[i] -= kk * v[i];
            }
            for i in 0..m {
                for j in 0..m {
                    a[at(i, j)] -= 2.0 * (v[i] * p[j] + p[i] * v[j]);
                }
            }
        }
        d[n - 2] = a[(n - 2) * n + n - 2];
        d[n - 1] = a[(n - 1) * n + n - 1];
        e[n - 2] = a[(n - 1) * n + n - 2];
        largest_tridiagonal(&d[..n], &e[..n - 1])
    }
}

/// λ_max of the symmetric tridiagonal matrix with diagonal `d` and off-diagonal `e`, within a
/// bracket [lo, hi]: lo = max dᵢ (a Rayleigh quotient, so ≤ λ_max), hi the Gershgorin bound.
/// Laguerre steps on det(T − λI) from hi (above the largest root of a polynomial with real
/// roots, Laguerre's method descends to it monotonically and cubically), each checked by the
/// Sturm count, which also bisects whenever a step leaves the bracket or undershoots: at most
/// [`MAX_BISECTIONS`] steps.
pub fn largest_tridiagonal(d: &[f64], e: &[f64]) -> f64 {
    let n = d.len();
    let off = |i: usize| e.get(i).map_or(0.0, |v: &f64| v.abs());
    let mut lo = d.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut hi = (0..n)
        .map(|i| d[i] + off(i) + if i > 0 { off(i - 1) } else { 0.0 })
        .fold(f64::NEG_INFINITY, f64::max);
    let scale = lo.abs().max(hi.abs());
    if !scale.is_finite() {
        return f64::NAN;
    }
    let pivmin = f64::MIN_POSITIVE.max(f64::EPSILON * f64::EPSILON * scale);
    let tol = 4.0 * f64::EPSILON * scale + pivmin;
    // How many eigenvalues lie below x (Sylvester's inertia of T − xI), and Laguerre's sums
    // G = Σ 1/(x − λ) = (ln|det|)′ and H = Σ 1/(x − λ)² = −(ln|det|)″, from the pivots qᵢ of
    // T − xI (det = Π qᵢ) and their derivatives.
    let sturm = |x: f64| {
        let (mut count, mut r, mut dq, mut d2q) = (0, 1.0f64, 0.0f64, 0.0f64);
        let (mut g, mut h) = (0.0, 0.0);
        for i in 0..n {
            // r = 1/q of the previous pivot: one division a pivot.
            let c = if i > 0 { e[i - 1] * e[i - 1] } else { 0.0 };
            let q = d[i] - x - c * r;
            let d2 = c * r * r * (d2q - 2.0 * dq * dq * r);
            dq = -1.0 + c * dq * r * r;
            d2q = d2;
            let q = if q.abs() < pivmin { -pivmin } else { q };
            if q < 0.0 {
                count += 1;
            }
            r = 1.0 / q;
            g += dq * r;
            h += dq * r * dq * r - d2q * r;
        }
        let nf = n as f64;
        // Laguerre's step: from above the largest root of a real-rooted polynomial it lands
        // between that root and x, converging cubically.
        let disc = ((nf - 1.0) * (nf * h - g * g)).max(0.0);
        (count, nf / (g + disc.sqrt()))
    };
    let (count, mut step) = sturm(hi);
    if count < n {
        // λ_max is the Gershgorin bound itself (to rounding).
        return hi;
    }
    // After a Laguerre step that lands just below λ_max (rounding), probe lo + tol: the
    // bracket is then a few ulps.
    let mut probe = false;
    for _ in 0..MAX_BISECTIONS {
        // Laguerre's point lies between λ_max and hi: a step of a few ulps is convergence.
        if hi - lo <= tol || (step.is_finite() && step <= tol) {
            break;
        }
        let laguerre = !probe && step.is_finite() && hi - step > lo;
        let next = if probe {
            (lo + tol).min(0.5 * (lo + hi))
        } else if laguerre {
            hi - step
        } else {
            0.5 * (lo + hi)
        };
        let (count, s) = sturm(next);
        if count == n {
            hi = next;
            step = s;
            probe = false;
        } else {
            lo = next;
            step = f64::NAN;
            probe = laguerre;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;

    fn largest(a: &[f64], n: usize) -> f64 {
        Eigen::new(n).largest(&mut a.to_vec(), n)
    }

    #[test]
    fn known_spectra() {
        let close = |got: f64, want: f64| {
            assert!(
                (got - want).abs() <= 1e-14 * want.abs().max(1.0),
                "{got} vs {want}"
            )
        };
        close(largest(&[3.0], 1), 3.0);
        // [[2, 1], [1, 2]]: 3 and 1.
        close(largest(&[2.0, 1.0, 1.0, 2.0], 2), 3.0);
        // The second-difference matrix: 2 + √2, 2, 2 − √2.
        close(
            largest(&[2.0, -1.0, 0.0, -1.0, 2.0, -1.0, 0.0, -1.0, 2.0], 3),
            2.0 + 2f64.sqrt(),
        );
        // Rank one, u uᵀ: ‖u‖².
        let u = [1.0, -2.0, 0.5, 3.0, 0.0, 1.5];
        let a: Vec<f64> = u
            .iter()
            .flat_map(|x| u.iter().map(move |y| x * y))
            .collect();
        close(largest(&a, 6), u.iter().map(|x| x * x).sum());
        // Equal top eigenvalues (the identity, a diagonal with a tie): no convergence to wait for.
        let mut eye = vec![0.0; 25];
        for i in 0..5 {
            eye[i * 6] = 1.0;
        }
        close(largest(&eye, 5), 1.0);
        close(largest(&[0.0; 16], 4), 0.0);
        assert!(largest(&[1.0, f64::NAN, f64::NAN, 1.0], 2).is_nan());
    }

    #[test]
    fn a_random_covariance_has_its_power_iteration_eigenvalue() {
        // C = UᵀU for a seeded U (9 traces × 11 samples), against many power iterations.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (j, k) = (9, 11);
        let u: Vec<f64> = (0..j * k).map(|_| rnd()).collect();
        let mut c = vec![0.0; j * j];
        for a in 0..j {
            for b in 0..j {
                c[a * j + b] = (0..k).map(|t| u[a * k + t] * u[b * k + t]).sum();
            }
        }
        let mut x = vec![1.0; j];
        let mut lambda = 0.0;
        for _ in 0..5000 {
            let y: Vec<f64> = (0..j)
                .map(|a| (0..j).map(|b| c[a * j + b] * x[b]).sum())
                .collect();
            let norm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
            lambda =
                (0..j).map(|a| x[a] * y[a]).sum::<f64>() / x.iter().map(|v| v * v).sum::<f64>();
            x = y.iter().map(|v| v / norm).collect();
        }
        let got = largest(&c, j);
        assert!((got - lambda).abs() < 1e-12 * lambda, "{got} vs {lambda}");
    }
}
