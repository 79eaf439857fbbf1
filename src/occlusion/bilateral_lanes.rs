//! The bilateral histogram sweep's step at one voxel (`bilateral_sweep.rs`), eight lanes at a
//! time: AVX2 intrinsics where the CPU has them, and a scalar twin that does the same IEEE
//! operations in the same order, so both give the same bits (Rust never fuses a multiply and
//! an add).

/// Each lane's factors at one centre, from the table's two rows around the centre's intensity
/// (each row: the n lanes' factors in the divisor, then in the numerator): lane k adds
/// acc_k·(d0_k + f·(d1_k − d0_k)) to the divisor and likewise from the numerator's halves.
pub struct Weights<'a> {
    pub t0: &'a [f32],
    pub t1: &'a [f32],
    pub f: f32,
}

/// Per lane position (k mod 8) of the divisor's and the numerator's products, summed in lane
/// order: [`reduce`] finishes each sum.
pub type Parts = ([f32; 8], [f32; 8]);

/// `acc` += `enter` − `leave` (wrapping i32, lanes a multiple of 8), and with `w` the sums
/// (Σ_k acc_k·den_k, Σ_k acc_k·num_k) of its factors, unreduced, into `out` (left as it was
/// without `w`). `avx2`: the CPU has AVX2.
#[inline(always)]
pub fn step(
    acc: &mut [i32],
    enter: &[i32],
    leave: &[i32],
    w: Option<&Weights>,
    out: &mut Parts,
    avx2: bool,
) {
    let n = acc.len();
    assert!(n % 8 == 0 && enter.len() >= n && leave.len() >= n);
    if let Some(w) = w {
        assert!(w.t0.len() >= 2 * n && w.t1.len() >= 2 * n);
    }
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller has checked that the CPU has AVX2; the lengths are checked above.
        return unsafe { step_avx2(acc, enter, leave, w, out) };
    }
    let _ = avx2;
    step_scalar(acc, enter, leave, w, out)
}

fn step_scalar(
    acc: &mut [i32],
    enter: &[i32],
    leave: &[i32],
    w: Option<&Weights>,
    out: &mut Parts,
) {
    let (mut den, mut num) = ([0f32; 8], [0f32; 8]);
    for c in (0..acc.len()).step_by(8) {
        for i in 0..8 {
            let k = c + i;
            acc[k] = acc[k].wrapping_add(enter[k].wrapping_sub(leave[k]));
            if let Some(w) = w {
                let a = acc[k] as f32;
                let (j, t0, t1) = (k + acc.len(), w.t0, w.t1);
                den[i] += a * (t0[k] + w.f * (t1[k] - t0[k]));
                num[i] += a * (t0[j] + w.f * (t1[j] - t0[j]));
            }
        }
    }
    if w.is_some() {
        *out = (den, num);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn step_avx2(
    acc: &mut [i32],
    enter: &[i32],
    leave: &[i32],
    w: Option<&Weights>,
    out: &mut Parts,
) {
    use std::arch::x86_64::*;
    let n = acc.len();
    let (pa, pe, pl) = (acc.as_mut_ptr(), enter.as_ptr(), leave.as_ptr());
    // acc[c..c + 8] += enter − leave, as a vector. SAFETY (every load and store below):
    // c + 8 ≤ n ≤ every slice's length (`step` checks).
    macro_rules! update {
        ($c:expr) => {{
            let a = _mm256_loadu_si256(pa.add($c) as *const __m256i);
            let e = _mm256_loadu_si256(pe.add($c) as *const __m256i);
            let l = _mm256_loadu_si256(pl.add($c) as *const __m256i);
            let a = _mm256_add_epi32(a, _mm256_sub_epi32(e, l));
            _mm256_storeu_si256(pa.add($c) as *mut __m256i, a);
            a
        }};
    }
    let Some(w) = w else {
        for c in (0..n).step_by(8) {
            update!(c);
        }
        return;
    };
    let f = _mm256_set1_ps(w.f);
    let (mut den, mut num) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    // The factor at offset o of both rows: t0 + f·(t1 − t0) (o + 8 ≤ 2n, `step` checks).
    macro_rules! factor {
        ($o:expr) => {{
            let t0 = _mm256_loadu_ps(w.t0.as_ptr().add($o));
            let t1 = _mm256_loadu_ps(w.t1.as_ptr().add($o));
            _mm256_add_ps(t0, _mm256_mul_ps(f, _mm256_sub_ps(t1, t0)))
        }};
    }
    for c in (0..n).step_by(8) {
        let s = _mm256_cvtepi32_ps(update!(c));
        den = _mm256_add_ps(den, _mm256_mul_ps(s, factor!(c)));
        num = _mm256_add_ps(num, _mm256_mul_ps(s, factor!(c + n)));
    }
    _mm256_storeu_ps(out.0.as_mut_ptr(), den);
    _mm256_storeu_ps(out.1.as_mut_ptr(), num);
}

/// The eight lane positions' sum, in a fixed order.
#[inline(always)]
pub fn reduce(v: [f32; 8]) -> f32 {
    ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_avx2_step_is_its_scalar_twin_bit_for_bit() {
        if !cfg!(target_arch = "x86_64") || !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let n = 24;
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 33) as i32
        };
        let enter: Vec<i32> = (0..n).map(|_| next()).collect();
        let leave: Vec<i32> = (0..n).map(|_| next()).collect();
        let start: Vec<i32> = (0..n).map(|_| next()).collect();
        let table: Vec<f32> = (0..4 * n).map(|_| (next() % 1000) as f32 / 997.0).collect();
        let w = Weights {
            t0: &table[..2 * n],
            t1: &table[2 * n..],
            f: 0.3718,
        };
        for weights in [None, Some(&w)] {
            let (mut a, mut b) = (start.clone(), start.clone());
            let (mut x, mut y) = (([1.0; 8], [2.0; 8]), ([1.0; 8], [2.0; 8]));
            step(&mut a, &enter, &leave, weights, &mut x, true);
            step(&mut b, &enter, &leave, weights, &mut y, false);
            assert_eq!(a, b);
            let bits = |p: Parts| [p.0, p.1].map(|v| v.map(f32::to_bits));
            assert_eq!(bits(x), bits(y));
        }
    }
}
