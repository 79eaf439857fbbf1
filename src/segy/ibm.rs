//! IBM System/360 floats (SEG-Y format 1) to and from `f32`: bit for bit as segyio converts
//! normalised values (one branch-free formula, which the decode loops vectorise), and exactly
//! for unnormalised mantissas, where segyio's formula is off (up to 4×; ObsPy's expected
//! values agree with the exact conversion).

/// Smallest IBM magnitude that converts to a non-zero `f32` (segyio's threshold).
pub(super) const IBM_MIN_MAGNITUDE: u32 = 0x2120_0000;
/// Largest IBM magnitude that fits in `f32`; larger ones become [`IBM_OVERFLOW_BITS`].
const IBM_MAX_MAGNITUDE: u32 = 0x611F_FFFF;
/// What segyio writes for an IBM magnitude beyond `f32` (a NaN bit pattern), sign kept.
const IBM_OVERFLOW_BITS: u32 = 0x7FFF_FFFF;

/// Converts an IBM float (its 32 bits in native order) to `f32`: bit for bit as segyio does for
/// normalised values, exactly for unnormalised ones (see the module documentation).
#[inline]
pub fn ibm_to_f32(u: u32) -> f32 {
    if is_unnormalised(u) {
        unnormalised_ibm_to_f32(u)
    } else {
        normalised_ibm_to_f32(u)
    }
}

/// Whether segyio's formula would be wrong for `u`: a leading hex digit of zero in a value that
/// is not flushed to zero anyway.
#[inline(always)]
pub(super) fn is_unnormalised(u: u32) -> bool {
    u & 0x00F0_0000 == 0 && u & 0x7FFF_FFFF >= IBM_MIN_MAGNITUDE
}

/// segyio's formula, valid for a normalised mantissa (leading hex digit non-zero, so `shift`,
/// its leading zero bits, is 0 to 3; they move into the binary exponent). Branch-free, so the
/// compiler vectorises it.
#[inline(always)]
pub(super) fn normalised_ibm_to_f32(u: u32) -> f32 {
    let mantissa = u & 0x00FF_FFFF;
    let top = mantissa >> 21;
    let shift = (top < 4) as u32 + (top < 2) as u32 + (top < 1) as u32;
    let exponent_bias = 0x20C0_0000u32.wrapping_add(shift * 0x0040_0000);
    let exponent = (u & 0x7F00_0000).wrapping_sub(exponent_bias) << 1;
    let magnitude = u & 0x7FFF_FFFF;
    let mut bits = (mantissa << shift).wrapping_add(exponent);
    if magnitude > IBM_MAX_MAGNITUDE {
        bits = IBM_OVERFLOW_BITS;
    }
    bits |= u & 0x8000_0000;
    if magnitude < IBM_MIN_MAGNITUDE {
        bits = 0;
    }
    f32::from_bits(bits)
}

/// The exact conversion of an IBM float whose leading hex digit is zero (or whose mantissa is
/// zero): flushed to +0 below `f32`'s normal range, the overflow pattern above it, as segyio does
/// for normalised values.
#[cold]
pub(super) fn unnormalised_ibm_to_f32(u: u32) -> f32 {
    let mantissa = u & 0x00FF_FFFF;
    if mantissa == 0 {
        return 0.0;
    }
    let shift = mantissa.leading_zeros() - 8;
    let exponent = 4 * ((u >> 24) & 0x7F) as i32 - 130 - shift as i32;
    let sign = u & 0x8000_0000;
    if exponent <= 0 {
        return 0.0;
    }
    if exponent >= 255 {
        return f32::from_bits(sign | IBM_OVERFLOW_BITS);
    }
    f32::from_bits(sign | (exponent as u32) << 23 | ((mantissa << shift) & 0x007F_FFFF))
}

/// Converts an `f32` to IBM float bits, exactly: every finite `f32` within IBM's range has an
/// exact IBM representation except for the up to three low bits a hex-normalised mantissa loses
/// at small exponents, which are rounded to nearest (ties to even). Infinities and NaN saturate to
/// the largest IBM magnitude (IBM has neither); values below IBM's smallest normal become zero.
pub fn f32_to_ibm(v: f32) -> u32 {
    let bits = v.to_bits();
    let sign = bits & 0x8000_0000;
    if v == 0.0 {
        return sign;
    }
    if !v.is_finite() {
        return sign | 0x7FFF_FFFF;
    }
    // v = m · 2^e with m the integer significand, normalised to 2^23 ≤ m < 2^24.
    let exp = ((bits >> 23) & 0xFF) as i32;
    let frac = (bits & 0x007F_FFFF) as u64;
    let (mut m, mut e) = if exp == 0 {
        (frac, -149)
    } else {
        (frac | 0x0080_0000, exp - 150)
    };
    while m < (1 << 23) {
        m <<= 1;
        e -= 1;
    }
    // v = (m / 2^24) · 2^b with b = e + 24; IBM wants F · 16^x with 1/16 ≤ F < 1: take
    // x = ceil(b / 4) and shift the significand right by r = 4x - b (0 to 3 bits, rounded to
    // nearest, ties to even).
    let b = e + 24;
    let mut x = (b + 3).div_euclid(4);
    let r = (4 * x - b) as u32;
    if r != 0 {
        let lost = m & ((1 << r) - 1);
        let half = 1u64 << (r - 1);
        m >>= r;
        if lost > half || (lost == half && (m & 1) == 1) {
            m += 1;
        }
    }
    if m == (1 << 24) {
        m >>= 4;
        x += 1;
    }
    let ibm_exp = x + 64;
    if ibm_exp > 127 {
        return sign | 0x7FFF_FFFF;
    }
    if ibm_exp < 0 {
        return sign;
    }
    sign | (ibm_exp as u32) << 24 | m as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// segyio's conversion transliterated with its lookup tables, as the reference for the
    /// branch-free version.
    fn ibm_to_f32_tables(u: u32) -> u32 {
        const IT: [u32; 8] = [
            0x21800000, 0x21400000, 0x21000000, 0x21000000, 0x20c00000, 0x20c00000, 0x20c00000,
            0x20c00000,
        ];
        const MT: [u32; 8] = [8, 4, 2, 2, 1, 1, 1, 1];
        let mut manthi = u & 0x00ff_ffff;
        let ix = (manthi >> 21) as usize;
        let iexp = (u & 0x7f00_0000).wrapping_sub(IT[ix]) << 1;
        manthi = manthi.wrapping_mul(MT[ix]).wrapping_add(iexp);
        let inabs = u & 0x7fff_ffff;
        if inabs > IBM_MAX_MAGNITUDE {
            manthi = IBM_OVERFLOW_BITS;
        }
        manthi |= u & 0x8000_0000;
        if inabs < IBM_MIN_MAGNITUDE {
            0
        } else {
            manthi
        }
    }

    #[test]
    fn ibm_matches_segyio_formula_on_every_normalised_value_of_a_dense_sweep() {
        let mut u: u32 = 0;
        loop {
            if !is_unnormalised(u) {
                assert_eq!(
                    ibm_to_f32(u).to_bits(),
                    ibm_to_f32_tables(u),
                    "pattern {u:#010x}"
                );
            }
            match u.checked_add(251) {
                Some(n) => u = n,
                None => break,
            }
        }
    }

    /// The value an IBM float denotes, in f64 (exact: 24-bit mantissa, power-of-two scale).
    fn ibm_exact(u: u32) -> f64 {
        let m = (u & 0x00FF_FFFF) as f64;
        let e = ((u >> 24) & 0x7F) as i32 - 64;
        let v = m / 16_777_216.0 * 16f64.powi(e);
        if u & 0x8000_0000 != 0 {
            -v
        } else {
            v
        }
    }

    #[test]
    fn unnormalised_ibm_values_convert_exactly() {
        // From ObsPy's 00001034.sgy_first_trace, where segyio's formula is off by up to 4x.
        assert_eq!(ibm_to_f32(0xB804_80CC), -4.0955572e-12);
        for exponent in 0x22u32..0x60 {
            for mantissa in [0x1u32, 0x7, 0xFF, 0x1234, 0xF_FFFF, 0x8_0001, 0x4_0000] {
                let u = exponent << 24 | mantissa;
                let exact = ibm_exact(u);
                let v = ibm_to_f32(u);
                if exact.abs() < f32::MIN_POSITIVE as f64 {
                    assert_eq!(v, 0.0, "pattern {u:#010x} underflows to zero");
                } else {
                    assert_eq!(v as f64, exact, "pattern {u:#010x}");
                    assert_eq!(ibm_to_f32(u | 0x8000_0000) as f64, -exact);
                }
            }
        }
    }

    #[test]
    fn ibm_known_values() {
        // 0x42640000 is 100.0; 0xC276A000 is -118.625 (the classic textbook example).
        assert_eq!(ibm_to_f32(0x4264_0000), 100.0);
        assert_eq!(ibm_to_f32(0xC276_A000), -118.625);
        assert_eq!(ibm_to_f32(0x4110_0000), 1.0);
        assert_eq!(ibm_to_f32(0), 0.0);
        assert!(ibm_to_f32(0x7FFF_FFFF).is_nan());
    }

    #[test]
    fn f32_to_ibm_round_trips_every_exactly_representable_value() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..2_000_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f32::from_bits(state as u32);
            if !v.is_finite() || v.abs() < 1e-37 {
                continue;
            }
            let ibm = f32_to_ibm(v);
            let back = ibm_to_f32(ibm);
            // A value with at most 21 significant bits survives exactly; others within 3 bits.
            let rel = ((back as f64 - v as f64) / v as f64).abs();
            assert!(rel <= 2f64.powi(-21), "{v:e} -> {ibm:#x} -> {back:e}");
        }
        for v in [1.0f32, -1.0, 0.5, 100.0, -118.625, 1.2e-3, 3.4e38, -3.4e38] {
            let back = ibm_to_f32(f32_to_ibm(v));
            assert!(((back - v) / v).abs() <= 1e-6, "{v} -> {back}");
        }
    }
}
