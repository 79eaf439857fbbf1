//! [`ExactSum`]: a sum of f64 values held exactly (a fixed-point integer wide enough for every
//! finite f64), so that its value does not depend on the order of the additions. The
//! statistics of a volume are summed over columns that threads finish in any order, and a
//! stage run twice, or with another memory budget (other tiles), must record the same bits.

/// 32-bit digits from 2^-1074 (the smallest subnormal) up past 2^1024, with room for carries.
const DIGITS: usize = 70;

/// Additions between carry passes: each adds under 2^32 to a digit, an i64 holds 2^62 more.
const BETWEEN_CARRIES: u32 = 1 << 29;

/// An exact sum of finite f64 values (non-finite ones are summed apart, as f64).
#[derive(Clone, Debug)]
pub struct ExactSum {
    /// Digit i weighs 2^(32 i − 1074); all but the top one lie in [0, 2^32) once carried.
    digits: [i64; DIGITS],
    adds: u32,
    special: f64,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum {
            digits: [0; DIGITS],
            adds: 0,
            special: 0.0,
        }
    }
}

impl ExactSum {
    pub fn new() -> ExactSum {
        ExactSum::default()
    }

    pub fn add(&mut self, x: f64) {
        if x == 0.0 {
            return;
        }
        if !x.is_finite() {
            self.special += x;
            return;
        }
        let bits = x.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as u32;
        let fraction = bits & ((1u64 << 52) - 1);
        // x = mantissa · 2^(shift − 1074).
        let (mantissa, shift) = match exponent {
            0 => (fraction, 0),
            e => (fraction | (1u64 << 52), e - 1),
        };
        let (digit, offset) = ((shift / 32) as usize, shift % 32);
        let wide = (mantissa as u128) << offset;
        let sign = if x < 0.0 { -1 } else { 1 };
        for k in 0..3 {
            self.digits[digit + k] += sign * ((wide >> (32 * k)) & 0xffff_ffff) as i64;
        }
        self.adds += 1;
        if self.adds >= BETWEEN_CARRIES {
            self.carry();
        }
    }

    /// Moves each digit's excess into the next (floor division: every digit but the top one
    /// ends in [0, 2^32)), which makes the representation of a value unique.
    fn carry(&mut self) {
        for i in 0..DIGITS - 1 {
            let c = self.digits[i] >> 32;
            self.digits[i] -= c << 32;
            self.digits[i + 1] += c;
        }
        self.adds = 0;
    }

    pub fn merge(&mut self, other: &ExactSum) {
        let mut o = other.clone();
        o.carry();
        self.carry();
        for (a, b) in self.digits.iter_mut().zip(o.digits) {
            *a += b;
        }
        self.carry();
        self.special += other.special;
    }

    /// The sum's exact state: its carried digits (unique for a value) and the non-finite part,
    /// for a record that another process merges ([`ExactSum::from_parts`]).
    pub fn to_parts(&self) -> (Vec<i64>, f64) {
        let mut s = self.clone();
        s.carry();
        (s.digits.to_vec(), s.special)
    }

    /// The sum [`ExactSum::to_parts`] gave; `None` for digits of another width.
    pub fn from_parts(digits: &[i64], special: f64) -> Option<ExactSum> {
        Some(ExactSum {
            digits: digits.try_into().ok()?,
            adds: 0,
            special,
        })
    }

    /// The sum, rounded to f64 (from the unique carried digits: equal sums give equal bits).
    pub fn value(&self) -> f64 {
        let mut s = self.clone();
        s.carry();
        // A negative sum carries into a negative top digit: its magnitude is summed instead.
        let negative = s.digits[DIGITS - 1] < 0;
        if negative {
            s.digits.iter_mut().for_each(|d| *d = -*d);
            s.carry();
        }
        let mut v = 0.0f64;
        for i in (0..DIGITS).rev() {
            if s.digits[i] != 0 {
                v += s.digits[i] as f64 * pow2(32 * i as i32 - 1074);
            }
        }
        (if negative { -v } else { v }) + s.special
    }
}

/// 2^k exactly, k ≥ −1074 (∞ above the f64 range).
fn pow2(k: i32) -> f64 {
    match k {
        k if k > 1023 => f64::INFINITY,
        k if k >= -1022 => f64::from_bits(((k + 1023) as u64) << 52),
        k => f64::from_bits(1u64 << (k + 1074)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_order_of_additions_changes_no_bit() {
        let mut values: Vec<f64> = (0..5000i32)
            .map(|i| {
                let x = ((i * 7919) % 10007) as f64 - 5003.0;
                x * 10f64.powi(i % 13 - 6) + 1e-300 * (i % 3) as f64
            })
            .collect();
        let sum = |v: &[f64]| {
            let mut s = ExactSum::new();
            v.iter().for_each(|&x| s.add(x));
            s
        };
        let forward = sum(&values).value();
        values.reverse();
        assert_eq!(sum(&values).value().to_bits(), forward.to_bits());
        let (a, b) = values.split_at(1234);
        let mut merged = sum(b);
        merged.merge(&sum(a));
        assert_eq!(merged.value().to_bits(), forward.to_bits());
        // Close to the f64 sum, and exact where f64 loses everything.
        let naive: f64 = values.iter().sum();
        assert!((forward - naive).abs() <= 1e-9 * naive.abs().max(1.0));
        let mut s = ExactSum::new();
        for x in [1e300, 1.0, -1e300, f64::MIN_POSITIVE / 4.0, -3.5] {
            s.add(x);
        }
        assert_eq!(s.value(), 1.0 - 3.5 + f64::MIN_POSITIVE / 4.0);
        s.add(f64::MAX);
        s.add(f64::MAX);
        assert_eq!(s.value(), f64::INFINITY);
    }
}
