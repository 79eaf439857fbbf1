//! How a volume's voxels are stored ([`Encoding`]: f32, or i16 / i8 with a scale and offset),
//! the quantiser and its inverse, and the error quantisation makes against the f32 values
//! ([`QuantisationError`]).
//!
//! `quantise_brick` is the store's one pass over a quantised brick: it stores each value's
//! code, gives back the value the code reads back as, and folds the difference into the error,
//! so that an ingest neither round-trips its voxels in a pass of their own nor quantises twice.

use serde_json::{json, Value};

use crate::codec::ShardElement;

/// How a volume's voxels are stored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Encoding {
    F32,
    /// value = q · scale + offset, q in -32767..=32767; -32768 is invalid.
    I16 {
        scale: f64,
        offset: f64,
    },
    /// value = q · scale + offset, q in -127..=127; -128 is invalid.
    I8 {
        scale: f64,
        offset: f64,
    },
}

impl Encoding {
    /// The quantisation that spans [min, max] with the given integer range.
    pub fn quantised(bits: u32, min: f64, max: f64) -> Encoding {
        let levels = if bits == 16 { 32767.0 } else { 127.0 };
        let offset = (min + max) / 2.0;
        let scale = ((max - min) / 2.0 / levels).max(f64::MIN_POSITIVE);
        if bits == 16 {
            Encoding::I16 { scale, offset }
        } else {
            Encoding::I8 { scale, offset }
        }
    }

    /// Largest error quantisation can introduce on a value in range: half a step, plus half an
    /// f32 ulp of the largest magnitude for rounding the decoded value to f32.
    pub fn max_error(&self) -> f64 {
        match *self {
            Encoding::F32 => 0.0,
            Encoding::I16 { scale, offset } => {
                scale / 2.0 + (offset.abs() + 32767.0 * scale) * f64::powi(2.0, -24)
            }
            Encoding::I8 { scale, offset } => {
                scale / 2.0 + (offset.abs() + 127.0 * scale) * f64::powi(2.0, -24)
            }
        }
    }

    /// The value a voxel reads back as after being stored.
    pub fn round_trip(&self, v: f32) -> f32 {
        match *self {
            Encoding::F32 => v,
            Encoding::I16 { scale, offset } => dequantise(
                quantise(v, scale, offset, 32767.0) as i64,
                i16::MIN as i64,
                scale,
                offset,
            ),
            Encoding::I8 { scale, offset } => dequantise(
                quantise(v, scale, offset, 127.0) as i64,
                i8::MIN as i64,
                scale,
                offset,
            ),
        }
    }

    /// The bytes of one stored value.
    pub fn element_size(&self) -> usize {
        match self {
            Encoding::F32 => 4,
            Encoding::I16 { .. } => 2,
            Encoding::I8 { .. } => 1,
        }
    }

    pub(crate) fn describe(&self) -> Value {
        match *self {
            Encoding::F32 => json!({"type": "float32"}),
            Encoding::I16 { scale, offset } => {
                json!({"type": "int16", "scale_factor": scale, "add_offset": offset, "invalid": i16::MIN})
            }
            Encoding::I8 { scale, offset } => {
                json!({"type": "int8", "scale_factor": scale, "add_offset": offset, "invalid": i8::MIN})
            }
        }
    }

    pub(crate) fn parse(v: &Value) -> Option<Encoding> {
        let f = |k: &str| v.get(k).and_then(Value::as_f64);
        match v.get("type")?.as_str()? {
            "float32" => Some(Encoding::F32),
            "int16" => Some(Encoding::I16 {
                scale: f("scale_factor")?,
                offset: f("add_offset")?,
            }),
            "int8" => Some(Encoding::I8 {
                scale: f("scale_factor")?,
                offset: f("add_offset")?,
            }),
            _ => None,
        }
    }
}

/// NaN → the invalid code; values clamp to the range. Branch-free, so that
/// [`quantise_brick`]'s loop over it vectorises: a NaN is rounded as 0, then given the code.
#[inline(always)]
fn quantise(v: f32, scale: f64, offset: f64, limit: f64) -> i32 {
    let nan = v.is_nan();
    let x = ((v as f64 - offset) / scale).clamp(-limit, limit);
    // Rounding half away from zero, as f64::round, without its libm call (a call per value,
    // which keeps the loop from vectorising): |x| ≤ 32767 keeps x ± 0.5 exact, and the cast
    // truncates.
    let x = if nan { 0.0 } else { x + 0.5f64.copysign(x) };
    // SAFETY: |x| ≤ limit + 0.5 < 2^31, and x is not NaN.
    let q = unsafe { x.to_int_unchecked::<i32>() };
    if nan {
        -(limit as i32) - 1
    } else {
        q
    }
}

/// A quantised element type: its largest code (the smallest, −LIMIT − 1, marks invalid).
pub(crate) trait Quantised: ShardElement {
    const LIMIT: f64;
    fn from_code(q: i32) -> Self;
}

impl Quantised for i16 {
    const LIMIT: f64 = 32767.0;
    fn from_code(q: i32) -> i16 {
        q as i16
    }
}

impl Quantised for i8 {
    const LIMIT: f64 = 127.0;
    fn from_code(q: i32) -> i8 {
        q as i8
    }
}

#[inline(always)]
pub(crate) fn dequantise(q: i64, invalid: i64, scale: f64, offset: f64) -> f32 {
    if q == invalid {
        f32::NAN
    } else {
        (q as f64 * scale + offset) as f32
    }
}

/// Quantisation error against the f32 values: max |error| and the sums for the RMS, over the
/// valid (non-NaN) values.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QuantisationError {
    pub max_abs: f64,
    pub sum_sq: f64,
    pub count: u64,
}

impl QuantisationError {
    pub fn add(&mut self, original: f32, stored: f32) {
        if !original.is_nan() {
            let e = (original as f64 - stored as f64).abs();
            self.max_abs = self.max_abs.max(e);
            self.sum_sq += e * e;
            self.count += 1;
        }
    }

    pub fn merge(&mut self, o: &QuantisationError) {
        self.max_abs = self.max_abs.max(o.max_abs);
        self.sum_sq += o.sum_sq;
        self.count += o.count;
    }

    pub fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }
}

/// Quantises `values` into `codes` (as [`quantise`] does) and replaces each value by what its
/// code reads back as (as [`dequantise`] does: NaN for invalid), adding every valid value's
/// error to `error`. The error's sum of squares is taken in four lanes, so its last bits may
/// differ from adding the values one by one.
pub(crate) fn quantise_brick<T: Quantised>(
    values: &mut [f32],
    codes: &mut [T],
    scale_offset: (f64, f64),
    error: &mut QuantisationError,
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { quantise_brick_avx2(values, codes, scale_offset, error) };
        return;
    }
    quantise_brick_portable(values, codes, scale_offset, error)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn quantise_brick_avx2<T: Quantised>(
    values: &mut [f32],
    codes: &mut [T],
    scale_offset: (f64, f64),
    error: &mut QuantisationError,
) {
    quantise_brick_portable(values, codes, scale_offset, error)
}

#[inline(always)]
fn quantise_brick_portable<T: Quantised>(
    values: &mut [f32],
    codes: &mut [T],
    (scale, offset): (f64, f64),
    error: &mut QuantisationError,
) {
    const L: usize = 4;
    let n = values.len().min(codes.len());
    let (values, codes) = (&mut values[..n], &mut codes[..n]);
    let (mut max, mut sum_sq, mut count) = ([0f64; L], [0f64; L], [0u64; L]);
    let whole = n - n % L;
    for (v, c) in values[..whole]
        .chunks_exact_mut(L)
        .zip(codes[..whole].chunks_exact_mut(L))
    {
        lanes(v, c, (scale, offset), (&mut max, &mut sum_sq, &mut count));
    }
    lanes(
        &mut values[whole..],
        &mut codes[whole..],
        (scale, offset),
        (&mut max, &mut sum_sq, &mut count),
    );
    for l in 0..L {
        error.max_abs = error.max_abs.max(max[l]);
        error.sum_sq += sum_sq[l];
        error.count += count[l];
    }
}

/// [`quantise_brick`] on up to four values, lane `l` into the sums' lane `l`.
#[inline(always)]
fn lanes<T: Quantised>(
    v: &mut [f32],
    c: &mut [T],
    (scale, offset): (f64, f64),
    (max, sum_sq, count): (&mut [f64; 4], &mut [f64; 4], &mut [u64; 4]),
) {
    let invalid = -(T::LIMIT as i64) - 1;
    for l in 0..v.len().min(4) {
        let q = quantise(v[l], scale, offset, T::LIMIT);
        let r = dequantise(q as i64, invalid, scale, offset);
        let valid = !v[l].is_nan();
        let e = if valid {
            (v[l] as f64 - r as f64).abs()
        } else {
            0.0
        };
        c[l] = T::from_code(q);
        v[l] = r;
        max[l] = if e > max[l] { e } else { max[l] };
        sum_sq[l] += e * e;
        count[l] += u64::from(valid);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference quantiser, with f64::round.
    fn by_round(v: f32, scale: f64, offset: f64, limit: f64) -> i32 {
        ((v as f64 - offset) / scale).round().clamp(-limit, limit) as i32
    }

    #[test]
    fn quantise_rounds_as_f64_round_does() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for limit in [127.0, 32767.0] {
            for (scale, offset) in [(0.37, -1.5), (1e-3, 250.0), (3.0e4, 0.0)] {
                for _ in 0..100_000 {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    // Beyond the range on both sides too.
                    let u = (x >> 11) as f64 / (1u64 << 53) as f64 * 2.4 - 1.2;
                    let v = (u * limit * scale + offset) as f32;
                    assert_eq!(
                        quantise(v, scale, offset, limit),
                        by_round(v, scale, offset, limit),
                        "{v} {scale} {offset}"
                    );
                }
            }
            // Exact halves round away from zero.
            for k in -300..300 {
                let v = k as f32 + 0.5;
                assert_eq!(quantise(v, 1.0, 0.0, limit), by_round(v, 1.0, 0.0, limit));
            }
            assert_eq!(quantise(f32::NAN, 1.0, 0.0, limit), -(limit as i32) - 1);
        }
    }

    /// One pass stores the same codes and values as quantising, then dequantising, one value
    /// at a time, with the same error.
    #[test]
    fn quantise_brick_matches_one_value_at_a_time() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let values: Vec<f32> = (0..1003)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                match i % 97 {
                    0 => f32::NAN,
                    1 => 1e6,
                    2 => -1e6,
                    _ => ((x >> 11) as f64 / (1u64 << 53) as f64 * 200.0 - 100.0) as f32,
                }
            })
            .collect();
        let (scale, offset) = (0.003, 1.25);
        let mut codes = vec![0i16; values.len()];
        let mut stored = values.clone();
        let mut error = QuantisationError::default();
        quantise_brick(&mut stored, &mut codes, (scale, offset), &mut error);
        let mut expected = QuantisationError::default();
        for (i, &v) in values.iter().enumerate() {
            let q = quantise(v, scale, offset, i16::LIMIT);
            assert_eq!(codes[i], q as i16, "code of {v}");
            let r = dequantise(q as i64, i16::MIN as i64, scale, offset);
            assert_eq!(stored[i].to_bits(), r.to_bits(), "value of {v}");
            expected.add(v, r);
        }
        assert_eq!(error.count, expected.count);
        assert_eq!(error.max_abs, expected.max_abs);
        assert!((error.sum_sq - expected.sum_sq).abs() <= 1e-12 * expected.sum_sq);
    }
}
