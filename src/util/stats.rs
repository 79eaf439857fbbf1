//! Amplitude statistics over every sample, in one pass and bounded memory.
//!
//! Owns the accumulator that `info` and the stores' histograms fold samples into: counts of
//! finite, NaN and infinite samples, min, max, and the sum and sum of squares (exact,
//! [`ExactSum`]: the same bits whatever order threads add and merge in; for the mean and RMS), plus a histogram over the order-preserving bit pattern of `f32` with
//! 2^19 bins. Each bin spans a relative width of 2^-10 of its values (sign, exponent and the top
//! 10 mantissa bits), so a percentile read from it, interpolated within its bin, is within 0.1 %
//! of the exact order statistic (relative to its magnitude) whatever the data's range: no first
//! pass for the range is needed. Accumulators merge, so threads fold independently.

use super::exact_sum::ExactSum;

/// Percentiles reported by default (in percent).
pub const DEFAULT_PERCENTILES: [f64; 5] = [0.1, 1.0, 50.0, 99.0, 99.9];

const KEY_SHIFT: u32 = 13;
const BINS: usize = 1 << (32 - KEY_SHIFT);

/// Relative half-width of a histogram bin: the bound on a percentile's relative error.
pub const PERCENTILE_RELATIVE_ERROR: f64 = 1.0 / 1024.0;

/// Maps an `f32` to a `u32` that sorts as the floats do (negative below positive).
#[inline]
fn order_key(v: f32) -> u32 {
    // Negative: all bits flipped; positive: the sign bit set. Branch-free (signs alternate).
    let b = v.to_bits();
    let negative = ((b as i32) >> 31) as u32;
    b ^ (negative | 0x8000_0000)
}

#[inline]
fn key_value(k: u32) -> f32 {
    let b = if k & 0x8000_0000 != 0 {
        k & 0x7FFF_FFFF
    } else {
        !k
    };
    f32::from_bits(b)
}

/// Folds samples; merge several with [`StatsAccumulator::merge`].
#[derive(Clone)]
pub struct StatsAccumulator {
    finite: u64,
    nan: u64,
    inf: u64,
    min: f32,
    max: f32,
    /// The moments, exact: equal for any order of additions and merges.
    sum: ExactSum,
    sum_sq: ExactSum,
    /// Counts since the last [`StatsAccumulator::settle`]: u32, so that the table the hot loop
    /// scatters into takes half the cache a u64 one would (2 MiB, of which real data touch tens
    /// of thousands of bins).
    recent: Vec<u32>,
    /// Samples counted in `recent` (kept below 2^32, so that no bin overflows).
    recent_samples: u64,
    /// Counts settled out of `recent` (empty until the first settle).
    settled: Vec<u64>,
}

impl Default for StatsAccumulator {
    fn default() -> Self {
        Self::new()
    }
}

impl StatsAccumulator {
    pub fn new() -> StatsAccumulator {
        StatsAccumulator {
            finite: 0,
            nan: 0,
            inf: 0,
            min: f32::INFINITY,
            max: f32::NEG_INFINITY,
            sum: ExactSum::new(),
            sum_sq: ExactSum::new(),
            recent: vec![0; BINS],
            recent_samples: 0,
            settled: Vec::new(),
        }
    }

    /// An accumulator holding a stored histogram (as [`StatsAccumulator::histogram`] gave it)
    /// and its finite samples' min and max, to read percentiles from; `None` when the table is
    /// not the histogram's size.
    pub fn from_histogram(counts: &[u64], min: f32, max: f32) -> Option<StatsAccumulator> {
        if counts.len() != BINS {
            return None;
        }
        let mut acc = StatsAccumulator::new();
        acc.settled = counts.to_vec();
        acc.finite = counts.iter().sum();
        (acc.min, acc.max) = (min, max);
        Some(acc)
    }

    /// Folds `samples` in.
    ///
    /// All-finite slices (the usual case) take a branch-free path (min, max and the f64 sums in
    /// AVX2 lanes when the CPU has them, checked once at run time); a slice with NaN or
    /// infinities takes the sample-by-sample path.
    pub fn add(&mut self, samples: &[f32]) {
        let all_finite = samples.iter().fold(0u32, |acc, v| {
            acc | ((v.to_bits() & 0x7F80_0000 == 0x7F80_0000) as u32)
        }) == 0;
        if !all_finite {
            return self.add_with_invalid(samples);
        }
        let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
        let (sum, sum_sq) = moments(samples, &mut min, &mut max);
        self.add_finite(samples, sum, sum_sq, min, max);
    }

    /// Adds finite `samples` whose moments the caller has already taken with [`moments`]
    /// (`sum`, `sum_sq`, and their `min` and `max`): only the histogram is counted here.
    pub fn add_finite(&mut self, samples: &[f32], sum: f64, sum_sq: f64, min: f32, max: f32) {
        debug_assert!(samples.iter().all(|v| v.is_finite()));
        // The bins of a block of samples are computed first (a loop that vectorises), then
        // counted (a scatter, which does not).
        let mut bins = [0u32; 64];
        for block in samples.chunks(bins.len()) {
            for (b, &v) in bins.iter_mut().zip(block) {
                *b = order_key(v) >> KEY_SHIFT;
            }
            self.count(&bins[..block.len()]);
        }
        self.add_moments(samples.len(), sum, sum_sq, min, max);
    }

    /// Adds finite samples given by their histogram bins and moments, both from
    /// [`moments_and_bins`].
    pub fn add_binned(&mut self, bins: &[u32], sum: f64, sum_sq: f64, min: f32, max: f32) {
        self.count(bins);
        self.add_moments(bins.len(), sum, sum_sq, min, max);
    }

    /// Counts samples by their bins (each below `BINS`).
    fn count(&mut self, bins: &[u32]) {
        // In parts of at most 2^30 samples, so that a settle before each keeps every u32 count
        // below 2^32 however many there are.
        for part in bins.chunks(1 << 30) {
            if self.recent_samples + part.len() as u64 > u32::MAX as u64 {
                self.settle();
            }
            self.recent_samples += part.len() as u64;
            let recent = &mut self.recent[..BINS];
            for &b in part {
                // A key >> 13 is below 2^19 = BINS: the index needs no bounds check.
                recent[b as usize & (BINS - 1)] += 1;
            }
        }
    }

    fn add_moments(&mut self, n: usize, sum: f64, sum_sq: f64, min: f32, max: f32) {
        self.min = self.min.min(min);
        self.max = self.max.max(max);
        self.sum.add(sum);
        self.sum_sq.add(sum_sq);
        self.finite += n as u64;
    }

    fn add_with_invalid(&mut self, samples: &[f32]) {
        for &v in samples {
            if v.is_finite() {
                self.add(std::slice::from_ref(&v));
            } else if v.is_nan() {
                self.nan += 1;
            } else {
                self.inf += 1;
            }
        }
    }

    /// Moves the recent counts into the settled ones.
    fn settle(&mut self) {
        if self.settled.is_empty() {
            self.settled = vec![0; BINS];
        }
        for (a, b) in self.settled.iter_mut().zip(&mut self.recent) {
            *a += std::mem::take(b) as u64;
        }
        self.recent_samples = 0;
    }

    /// Each bin's count.
    fn counts(&self) -> impl Iterator<Item = u64> + '_ {
        let settled = self.settled.iter().copied().chain(std::iter::repeat(0));
        self.recent.iter().zip(settled).map(|(&r, s)| r as u64 + s)
    }

    /// The histogram: counts of finite samples by their order-preserving bits >> 13.
    pub fn histogram(&self) -> Vec<u64> {
        self.counts().collect()
    }

    /// The accumulator's exact state, for a record another process merges
    /// ([`StatsAccumulator::from_record`]): merging the restored one gives the same bits as
    /// merging this one.
    pub fn to_record(&self) -> AccumulatorRecord {
        let (bins, counts) = self
            .counts()
            .enumerate()
            .filter(|&(_, c)| c > 0)
            .map(|(b, c)| (b as u32, c))
            .unzip();
        let (sum, sum_special) = self.sum.to_parts();
        let (sum_sq, sum_sq_special) = self.sum_sq.to_parts();
        AccumulatorRecord {
            finite: self.finite,
            nan: self.nan,
            inf: self.inf,
            min_bits: self.min.to_bits(),
            max_bits: self.max.to_bits(),
            sum,
            sum_special_bits: sum_special.to_bits(),
            sum_sq,
            sum_sq_special_bits: sum_sq_special.to_bits(),
            bins,
            counts,
        }
    }

    /// The accumulator a record holds; `None` when it is not one [`to_record`] writes (a bin
    /// out of range, digits of another width, counts that do not add up).
    ///
    /// [`to_record`]: StatsAccumulator::to_record
    pub fn from_record(r: &AccumulatorRecord) -> Option<StatsAccumulator> {
        if r.bins.len() != r.counts.len() || r.counts.iter().sum::<u64>() != r.finite {
            return None;
        }
        let mut acc = StatsAccumulator::new();
        acc.settled = vec![0; BINS];
        for (&b, &c) in r.bins.iter().zip(&r.counts) {
            *acc.settled.get_mut(b as usize)? += c;
        }
        acc.finite = r.finite;
        acc.nan = r.nan;
        acc.inf = r.inf;
        acc.min = f32::from_bits(r.min_bits);
        acc.max = f32::from_bits(r.max_bits);
        acc.sum = ExactSum::from_parts(&r.sum, f64::from_bits(r.sum_special_bits))?;
        acc.sum_sq = ExactSum::from_parts(&r.sum_sq, f64::from_bits(r.sum_sq_special_bits))?;
        Some(acc)
    }

    pub fn merge(&mut self, other: &StatsAccumulator) {
        self.finite += other.finite;
        self.nan += other.nan;
        self.inf += other.inf;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.sum.merge(&other.sum);
        self.sum_sq.merge(&other.sum_sq);
        self.settle();
        for (a, b) in self.settled.iter_mut().zip(other.counts()) {
            *a += b;
        }
    }

    /// The value at percentile `p` (0–100) of the finite samples, by numpy's default (linear)
    /// definition: interpolated between the order statistics at ranks ⌊r⌋ and ⌈r⌉ with
    /// r = p/100 · (n − 1), each read from the histogram to within [`PERCENTILE_RELATIVE_ERROR`].
    pub fn percentile(&self, p: f64) -> Option<f64> {
        if self.finite == 0 {
            return None;
        }
        let rank = (p.clamp(0.0, 100.0) / 100.0) * (self.finite - 1) as f64;
        let (lo, hi) = (rank.floor() as u64, rank.ceil() as u64);
        let a = self.order_statistic(lo);
        let b = if hi == lo {
            a
        } else {
            self.order_statistic(hi)
        };
        Some(a + (b - a) * (rank - lo as f64))
    }

    /// The `rank`-th smallest finite sample (0-based), placed within its bin by its rank among
    /// the bin's samples; the extreme ranks are the exact min and max.
    fn order_statistic(&self, rank: u64) -> f64 {
        if rank == 0 {
            return self.min as f64;
        }
        if rank + 1 >= self.finite {
            return self.max as f64;
        }
        let mut below = 0u64;
        for (bin, count) in self.counts().enumerate() {
            if below + count > rank {
                let lo = key_value((bin as u32) << KEY_SHIFT) as f64;
                let hi = key_value(((bin as u32) << KEY_SHIFT) | ((1 << KEY_SHIFT) - 1)) as f64;
                let within = (rank - below) as f64 / count.max(2).saturating_sub(1) as f64;
                let v = lo + (hi - lo) * within.clamp(0.0, 1.0);
                return v.clamp(self.min as f64, self.max as f64);
            }
            below += count;
        }
        self.max as f64
    }

    pub fn finish(&self, percentiles: &[f64]) -> AmplitudeStats {
        let n = self.finite;
        let some = n > 0;
        let (sum, sum_sq) = (self.sum.value(), self.sum_sq.value());
        AmplitudeStats {
            count: n,
            nan: self.nan,
            inf: self.inf,
            min: some.then_some(self.min as f64),
            max: some.then_some(self.max as f64),
            mean: some.then(|| sum / n as f64),
            rms: some.then(|| (sum_sq / n as f64).sqrt()),
            std: some.then(|| {
                (sum_sq / n as f64 - (sum / n as f64).powi(2))
                    .max(0.0)
                    .sqrt()
            }),
            percentiles: percentiles
                .iter()
                .filter_map(|&p| {
                    Some(Percentile {
                        percent: p,
                        value: self.percentile(p)?,
                    })
                })
                .collect(),
        }
    }
}

/// Updates `min` and `max` with finite `samples` and returns their sum and sum of squares in f64.
pub fn moments(samples: &[f32], min: &mut f32, max: &mut f32) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { moments_avx2(samples, min, max) };
    }
    moments_scalar(samples, min, max)
}

fn moments_scalar(samples: &[f32], min: &mut f32, max: &mut f32) -> (f64, f64) {
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    for &v in samples {
        *min = min.min(v);
        *max = max.max(v);
        sum += v as f64;
        sum_sq += v as f64 * v as f64;
    }
    (sum, sum_sq)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn moments_avx2(samples: &[f32], min: &mut f32, max: &mut f32) -> (f64, f64) {
    let moments = unsafe { moments_avx2_with::<false>(samples, min, max, &mut []) };
    moments.expect("NaN is only looked for with the bins")
}

/// [`moments`] of `samples` from min +∞ and max −∞ (sum, sum of squares, min, max: the same
/// arithmetic, bit for bit) and each sample's histogram bin into `bins` (as long), in one pass;
/// `None` when a sample is NaN (`bins` then holds nothing useful). For the brick statistics,
/// which take both over every 64-sample segment of a column: one pass and one call instead of
/// three of each.
pub fn moments_and_bins(samples: &[f32], bins: &mut [u32]) -> Option<(f64, f64, f32, f32)> {
    assert_eq!(
        samples.len(),
        bins.len(),
        "moments_and_bins: one bin a sample"
    );
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { moments_and_bins_avx2(samples, bins) };
    }
    moments_and_bins_scalar(samples, bins)
}

fn moments_and_bins_scalar(samples: &[f32], bins: &mut [u32]) -> Option<(f64, f64, f32, f32)> {
    if samples.iter().any(|v| v.is_nan()) {
        return None;
    }
    for (b, &v) in bins.iter_mut().zip(samples) {
        *b = order_key(v) >> KEY_SHIFT;
    }
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    let (sum, sum_sq) = moments_scalar(samples, &mut min, &mut max);
    Some((sum, sum_sq, min, max))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn moments_and_bins_avx2(samples: &[f32], bins: &mut [u32]) -> Option<(f64, f64, f32, f32)> {
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    let (sum, sum_sq) = unsafe { moments_avx2_with::<true>(samples, &mut min, &mut max, bins) }?;
    Some((sum, sum_sq, min, max))
}

/// Min, max, sum and sum of squares in AVX2 lanes; with `BINS`, also each sample's bin into
/// `bins` and `None` when a sample is NaN.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn moments_avx2_with<const BINS: bool>(
    samples: &[f32],
    min: &mut f32,
    max: &mut f32,
    bins: &mut [u32],
) -> Option<(f64, f64)> {
    use std::arch::x86_64::*;
    let chunks = samples.chunks_exact(8);
    let rest = chunks.remainder();
    let whole = samples.len() - rest.len();
    let (mut vmin, mut vmax) = (_mm256_set1_ps(*min), _mm256_set1_ps(*max));
    let (mut s0, mut s1, mut q0, mut q1) = (
        _mm256_setzero_pd(),
        _mm256_setzero_pd(),
        _mm256_setzero_pd(),
        _mm256_setzero_pd(),
    );
    let mut nan = _mm256_setzero_ps();
    let sign = _mm256_set1_epi32(i32::MIN);
    for (n, c) in chunks.enumerate() {
        // SAFETY: `c` holds 8 f32; unaligned load.
        let v = unsafe { _mm256_loadu_ps(c.as_ptr()) };
        vmin = _mm256_min_ps(vmin, v);
        vmax = _mm256_max_ps(vmax, v);
        let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
        let hi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v));
        s0 = _mm256_add_pd(s0, lo);
        s1 = _mm256_add_pd(s1, hi);
        q0 = _mm256_add_pd(q0, _mm256_mul_pd(lo, lo));
        q1 = _mm256_add_pd(q1, _mm256_mul_pd(hi, hi));
        if BINS {
            nan = _mm256_or_ps(nan, _mm256_cmp_ps::<_CMP_UNORD_Q>(v, v));
            // order_key: negative values all bits flipped, positive ones the sign bit set.
            let b = _mm256_castps_si256(v);
            let key = _mm256_xor_si256(b, _mm256_or_si256(_mm256_srai_epi32::<31>(b), sign));
            let bin = _mm256_srli_epi32::<{ KEY_SHIFT as i32 }>(key);
            let out = &mut bins[n * 8..n * 8 + 8];
            // SAFETY: `out` holds 8 u32; unaligned store.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), bin) };
        }
    }
    if BINS {
        if _mm256_movemask_ps(nan) != 0 || rest.iter().any(|v| v.is_nan()) {
            return None;
        }
        for (b, &v) in bins[whole..].iter_mut().zip(rest) {
            *b = order_key(v) >> KEY_SHIFT;
        }
    }
    let (mut lanes_min, mut lanes_max) = ([0f32; 8], [0f32; 8]);
    let (mut sums, mut squares) = ([0f64; 4], [0f64; 4]);
    // SAFETY: stores into local arrays of the right size.
    unsafe {
        _mm256_storeu_ps(lanes_min.as_mut_ptr(), vmin);
        _mm256_storeu_ps(lanes_max.as_mut_ptr(), vmax);
        _mm256_storeu_pd(sums.as_mut_ptr(), _mm256_add_pd(s0, s1));
        _mm256_storeu_pd(squares.as_mut_ptr(), _mm256_add_pd(q0, q1));
    }
    *min = lanes_min.iter().copied().fold(*min, f32::min);
    *max = lanes_max.iter().copied().fold(*max, f32::max);
    let (rest_sum, rest_sq) = moments_scalar(rest, min, max);
    Some((
        sums.iter().sum::<f64>() + rest_sum,
        squares.iter().sum::<f64>() + rest_sq,
    ))
}

/// One percentile of the finite samples.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Percentile {
    pub percent: f64,
    pub value: f64,
}

/// Statistics of every sample: finite ones enter min, max, mean, RMS and percentiles; NaN and
/// infinite ones are only counted. Values are `None` when no sample is finite.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AmplitudeStats {
    /// Finite samples.
    pub count: u64,
    pub nan: u64,
    pub inf: u64,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub mean: Option<f64>,
    pub rms: Option<f64>,
    pub std: Option<f64>,
    pub percentiles: Vec<Percentile>,
}

/// A [`StatsAccumulator`]'s exact state (floats as their bits, the histogram's non-empty bins).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AccumulatorRecord {
    pub finite: u64,
    pub nan: u64,
    pub inf: u64,
    pub min_bits: u32,
    pub max_bits: u32,
    pub sum: Vec<i64>,
    pub sum_special_bits: u64,
    pub sum_sq: Vec<i64>,
    pub sum_sq_special_bits: u64,
    pub bins: Vec<u32>,
    pub counts: Vec<u64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_key_sorts_like_floats() {
        let vals = [
            f32::NEG_INFINITY,
            -3.0,
            -1e-30,
            -0.0,
            0.0,
            1e-42,
            2.0,
            f32::MAX,
        ];
        for w in vals.windows(2) {
            assert!(order_key(w[0]) <= order_key(w[1]), "{} {}", w[0], w[1]);
            assert_eq!(key_value(order_key(w[0])).to_bits(), w[0].to_bits());
        }
    }

    #[test]
    fn percentiles_within_bound_of_exact() {
        let mut acc = StatsAccumulator::new();
        let mut state = 12345u64;
        let mut values = Vec::new();
        for _ in 0..200_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            values.push(((u - 0.3) * 1000.0) as f32);
        }
        acc.add(&values);
        values.sort_by(f32::total_cmp);
        for p in DEFAULT_PERCENTILES {
            let rank = p / 100.0 * (values.len() - 1) as f64;
            let (lo, hi) = (
                values[rank.floor() as usize] as f64,
                values[rank.ceil() as usize] as f64,
            );
            let exact = lo + (hi - lo) * rank.fract();
            let got = acc.percentile(p).unwrap();
            assert!(
                (got - exact).abs() <= exact.abs() * 2.0 * PERCENTILE_RELATIVE_ERROR + 1e-3,
                "p{p}: {got} vs {exact}"
            );
        }
    }

    #[test]
    fn settled_and_recent_counts_add_up_to_one_count() {
        // The u32 table is settled into the u64 one before it could overflow (after 2^32
        // samples, too many for a test): settling part-way, and merging accumulators some of
        // whose counts are settled, must give the counts of one uninterrupted accumulator.
        let values: Vec<f32> = (0..50_000)
            .map(|i| ((i * 7919) % 4001) as f32 - 2000.5)
            .collect();
        let mut whole = StatsAccumulator::new();
        whole.add(&values);
        let mut split = StatsAccumulator::new();
        split.add(&values[..20_000]);
        split.settle();
        split.add(&values[20_000..30_000]);
        let mut other = StatsAccumulator::new();
        other.add(&values[30_000..]);
        assert!(other.settled.is_empty(), "nothing settled yet");
        split.merge(&other);
        assert_eq!(split.histogram(), whole.histogram());
        assert_eq!(split.histogram().iter().sum::<u64>(), 50_000);
        for p in DEFAULT_PERCENTILES {
            assert_eq!(split.percentile(p), whole.percentile(p));
        }
    }

    #[test]
    fn vector_moments_match_the_scalar_loop() {
        let values: Vec<f32> = (0..1003)
            .map(|i| ((i * 7919) % 1000) as f32 * 0.37 - 150.0)
            .collect();
        let (mut a_min, mut a_max, mut b_min, mut b_max) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        let a = moments(&values, &mut a_min, &mut a_max);
        let b = moments_scalar(&values, &mut b_min, &mut b_max);
        assert_eq!((a_min, a_max), (b_min, b_max));
        assert!((a.0 - b.0).abs() <= 1e-9 * b.0.abs() && (a.1 - b.1).abs() <= 1e-12 * b.1);
    }

    #[test]
    fn moments_and_bins_are_moments_and_each_samples_bin() {
        let values: Vec<f32> = (0..256)
            .map(|i| ((i * 7919) % 1000) as f32 * 0.37 - 150.0)
            .collect();
        for len in [1, 7, 8, 28, 64, 256] {
            let v = &values[..len];
            let mut bins = vec![0; len];
            let (sum, sum_sq, min, max) = moments_and_bins(v, &mut bins).unwrap();
            let (mut m_min, mut m_max) = (f32::INFINITY, f32::NEG_INFINITY);
            let m = moments(v, &mut m_min, &mut m_max);
            assert_eq!(
                (sum.to_bits(), sum_sq.to_bits(), min, max),
                (m.0.to_bits(), m.1.to_bits(), m_min, m_max),
                "{len}"
            );
            let want: Vec<u32> = v.iter().map(|&x| order_key(x) >> KEY_SHIFT).collect();
            assert_eq!(bins, want, "{len}");
            assert_eq!(
                moments_and_bins_scalar(v, &mut bins).map(|m| m.2),
                Some(min)
            );
            // A NaN in the vector part or in the rest.
            for at in [0, len - 1] {
                let mut with_nan = v.to_vec();
                with_nan[at] = f32::NAN;
                assert!(
                    moments_and_bins(&with_nan, &mut bins).is_none(),
                    "{len} {at}"
                );
            }
        }
    }

    #[test]
    fn nan_and_inf_are_counted_not_summed() {
        let mut acc = StatsAccumulator::new();
        acc.add(&[1.0, f32::NAN, f32::INFINITY, -1.0, f32::NEG_INFINITY]);
        let s = acc.finish(&[50.0]);
        assert_eq!((s.count, s.nan, s.inf), (2, 1, 2));
        assert_eq!(s.mean, Some(0.0));
        assert_eq!(s.rms, Some(1.0));
        assert_eq!(s.min, Some(-1.0));
    }

    #[test]
    fn a_record_restores_the_accumulator_exactly() {
        let values: Vec<f32> = (0..20_000)
            .map(|i| ((i * 7919) % 10007) as f32 * 1e-3 - 5.0)
            .chain([f32::NAN, f32::INFINITY, -0.0, 1e-40])
            .collect();
        let (a, b) = values.split_at(7000);
        let (mut x, mut y) = (StatsAccumulator::new(), StatsAccumulator::new());
        x.add(a);
        y.add(b);
        let record = serde_json::to_string(&x.to_record()).expect("serialisable");
        let restored: AccumulatorRecord = serde_json::from_str(&record).expect("a record");
        let restored = StatsAccumulator::from_record(&restored).expect("valid");
        let (mut direct, mut via) = (y.clone(), y.clone());
        direct.merge(&x);
        via.merge(&restored);
        assert_eq!(direct.histogram(), via.histogram());
        let (d, v) = (direct.finish(&[1.0, 50.0]), via.finish(&[1.0, 50.0]));
        assert_eq!(format!("{d:?}"), format!("{v:?}"));
        assert_eq!(direct.sum.value().to_bits(), via.sum.value().to_bits());
        let mut bad = x.to_record();
        bad.counts[0] += 1;
        assert!(StatsAccumulator::from_record(&bad).is_none());
    }
}
