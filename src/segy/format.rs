//! Sample formats and byte order: decoding trace samples to `f32` and encoding them back.
//!
//! Owns the SEG-Y data sample format codes (binary header bytes 3225–3226), their sizes, and the
//! conversions. Every format decodes to `f32` because every later stage works in `f32`; integer
//! formats convert with round-to-nearest, exactly as `numpy.astype(float32)` and a C cast do.
//!
//! IBM System/360 floats (format 1) are converted bit for bit as segyio 1.9 converts them, range
//! quirks included: magnitudes below `0x21200000` become +0, magnitudes above `0x611FFFFF`
//! (beyond `f32`) become the bit pattern `0x7FFFFFFF` with the sign kept, which is a NaN and is
//! then counted as invalid by the statistics rather than silently clipped. One deliberate
//! difference: segyio's conversion assumes a normalised mantissa (leading hex digit non-zero) and
//! returns wrong values for unnormalised ones, which real files contain (ObsPy's
//! `00001034.sgy_first_trace` has 178 in 2001 samples); seisocc converts those exactly, as ObsPy
//! does. On every normalised value the two agree bit for bit.
//!
//! Format 4 (fixed point with gain, obsolete since rev 1) is known but not decoded: files that
//! carry the code often hold floats (segyio's test files hold IEEE floats under it), so the
//! reader refuses it and says how to force a format.

use std::fmt;

use super::ibm::{
    f32_to_ibm, is_unnormalised, normalised_ibm_to_f32, unnormalised_ibm_to_f32, IBM_MIN_MAGNITUDE,
};

/// Byte order of every binary field and sample in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Endian {
    Big,
    Little,
}

impl Endian {
    pub fn name(self) -> &'static str {
        match self {
            Endian::Big => "big",
            Endian::Little => "little",
        }
    }

    pub fn u16(self, b: &[u8]) -> u16 {
        let a = [b[0], b[1]];
        match self {
            Endian::Big => u16::from_be_bytes(a),
            Endian::Little => u16::from_le_bytes(a),
        }
    }

    pub fn i16(self, b: &[u8]) -> i16 {
        self.u16(b) as i16
    }

    pub fn u32(self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        match self {
            Endian::Big => u32::from_be_bytes(a),
            Endian::Little => u32::from_le_bytes(a),
        }
    }

    pub fn i32(self, b: &[u8]) -> i32 {
        self.u32(b) as i32
    }

    pub fn u64(self, b: &[u8]) -> u64 {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[..8]);
        match self {
            Endian::Big => u64::from_be_bytes(a),
            Endian::Little => u64::from_le_bytes(a),
        }
    }

    pub fn f64(self, b: &[u8]) -> f64 {
        f64::from_bits(self.u64(b))
    }

    pub fn put_u16(self, b: &mut [u8], v: u16) {
        b[..2].copy_from_slice(&match self {
            Endian::Big => v.to_be_bytes(),
            Endian::Little => v.to_le_bytes(),
        });
    }

    pub fn put_u32(self, b: &mut [u8], v: u32) {
        b[..4].copy_from_slice(&match self {
            Endian::Big => v.to_be_bytes(),
            Endian::Little => v.to_le_bytes(),
        });
    }
}

impl fmt::Display for Endian {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A SEG-Y data sample format code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleFormat {
    /// 1: 4-byte IBM hexadecimal floating point.
    Ibm32,
    /// 2: 4-byte two's complement integer.
    Int32,
    /// 3: 2-byte two's complement integer.
    Int16,
    /// 4: 4-byte fixed point with gain (obsolete since rev 1); recognised, not decoded.
    FixedGain32,
    /// 5: 4-byte IEEE floating point.
    Ieee32,
    /// 6: 8-byte IEEE floating point.
    Ieee64,
    /// 7: 3-byte two's complement integer.
    Int24,
    /// 8: 1-byte two's complement integer.
    Int8,
    /// 9: 8-byte two's complement integer.
    Int64,
    /// 10: 4-byte unsigned integer.
    UInt32,
    /// 11: 2-byte unsigned integer.
    UInt16,
    /// 12: 8-byte unsigned integer.
    UInt64,
    /// 15: 3-byte unsigned integer.
    UInt24,
    /// 16: 1-byte unsigned integer.
    UInt8,
}

impl SampleFormat {
    pub const ALL: [SampleFormat; 14] = [
        SampleFormat::Ibm32,
        SampleFormat::Int32,
        SampleFormat::Int16,
        SampleFormat::FixedGain32,
        SampleFormat::Ieee32,
        SampleFormat::Ieee64,
        SampleFormat::Int24,
        SampleFormat::Int8,
        SampleFormat::Int64,
        SampleFormat::UInt32,
        SampleFormat::UInt16,
        SampleFormat::UInt64,
        SampleFormat::UInt24,
        SampleFormat::UInt8,
    ];

    /// The format for a binary-header code, or `None` for an unknown code.
    pub fn from_code(code: i64) -> Option<SampleFormat> {
        Self::ALL.into_iter().find(|f| f.code() as i64 == code)
    }

    pub fn code(self) -> u16 {
        match self {
            SampleFormat::Ibm32 => 1,
            SampleFormat::Int32 => 2,
            SampleFormat::Int16 => 3,
            SampleFormat::FixedGain32 => 4,
            SampleFormat::Ieee32 => 5,
            SampleFormat::Ieee64 => 6,
            SampleFormat::Int24 => 7,
            SampleFormat::Int8 => 8,
            SampleFormat::Int64 => 9,
            SampleFormat::UInt32 => 10,
            SampleFormat::UInt16 => 11,
            SampleFormat::UInt64 => 12,
            SampleFormat::UInt24 => 15,
            SampleFormat::UInt8 => 16,
        }
    }

    /// Bytes one sample occupies in the file.
    pub fn size(self) -> usize {
        match self {
            SampleFormat::Int8 | SampleFormat::UInt8 => 1,
            SampleFormat::Int16 | SampleFormat::UInt16 => 2,
            SampleFormat::Int24 | SampleFormat::UInt24 => 3,
            SampleFormat::Ieee64 | SampleFormat::Int64 | SampleFormat::UInt64 => 8,
            _ => 4,
        }
    }

    pub fn description(self) -> &'static str {
        match self {
            SampleFormat::Ibm32 => "4-byte IBM float",
            SampleFormat::Int32 => "4-byte signed integer",
            SampleFormat::Int16 => "2-byte signed integer",
            SampleFormat::FixedGain32 => "4-byte fixed point with gain",
            SampleFormat::Ieee32 => "4-byte IEEE float",
            SampleFormat::Ieee64 => "8-byte IEEE float",
            SampleFormat::Int24 => "3-byte signed integer",
            SampleFormat::Int8 => "1-byte signed integer",
            SampleFormat::Int64 => "8-byte signed integer",
            SampleFormat::UInt32 => "4-byte unsigned integer",
            SampleFormat::UInt16 => "2-byte unsigned integer",
            SampleFormat::UInt64 => "8-byte unsigned integer",
            SampleFormat::UInt24 => "3-byte unsigned integer",
            SampleFormat::UInt8 => "1-byte unsigned integer",
        }
    }

    /// Decodes `dst.len()` samples from `src` (which holds at least `dst.len() * size()` bytes).
    ///
    /// On x86-64 with AVX2 (checked once, at run time) the same loops run compiled for AVX2:
    /// byte swaps and the IBM conversion's per-lane shifts vectorise there and not in baseline
    /// SSE2.
    pub fn decode(self, endian: Endian, src: &[u8], dst: &mut [f32]) {
        self.decode_as::<false>(endian, src, dst)
    }

    /// Decodes as [`SampleFormat::decode`] does and, in the same pass, makes NaN and infinite
    /// samples the canonical NaN (what a brick store holds for an invalid voxel). One pass
    /// rather than a second over what was just written: a second pass's loads would stall on
    /// the column buffer's lines still being fetched for the first one's stores.
    pub fn decode_valid(self, endian: Endian, src: &[u8], dst: &mut [f32]) {
        self.decode_as::<true>(endian, src, dst)
    }

    /// Decodes `samples` samples from `src` as [`SampleFormat::decode_valid`] does, in segments
    /// of `segment` samples: segment k goes to `dst[k * stride..][..segment]`, the canonical NaN
    /// after the last sample in the last one (a trace into the rows of a column's bricks: one
    /// call for the trace rather than one per brick).
    pub fn decode_valid_segments(
        self,
        endian: Endian,
        src: &[u8],
        samples: usize,
        (dst, segment, stride): (&mut [f32], usize, usize),
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { self.segments_avx2(endian, src, samples, (dst, segment, stride)) };
            return;
        }
        self.segments_portable(endian, src, samples, (dst, segment, stride))
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn segments_avx2(
        self,
        endian: Endian,
        src: &[u8],
        samples: usize,
        out: (&mut [f32], usize, usize),
    ) {
        self.segments_portable(endian, src, samples, out)
    }

    #[inline(always)]
    fn segments_portable(
        self,
        endian: Endian,
        src: &[u8],
        samples: usize,
        (dst, segment, stride): (&mut [f32], usize, usize),
    ) {
        let size = self.size();
        for k in 0..samples.div_ceil(segment) {
            let len = (samples - k * segment).min(segment);
            let (out, after) = dst[k * stride..][..segment].split_at_mut(len);
            self.decode_portable::<true>(endian, &src[k * segment * size..], out);
            after.fill(f32::NAN);
        }
    }

    fn decode_as<const VALID: bool>(self, endian: Endian, src: &[u8], dst: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { self.decode_avx2::<VALID>(endian, src, dst) };
            return;
        }
        self.decode_portable::<VALID>(endian, src, dst)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn decode_avx2<const VALID: bool>(self, endian: Endian, src: &[u8], dst: &mut [f32]) {
        self.decode_portable::<VALID>(endian, src, dst)
    }

    #[inline(always)]
    fn decode_portable<const VALID: bool>(self, endian: Endian, src: &[u8], dst: &mut [f32]) {
        let n = dst.len();
        let src = &src[..n * self.size()];
        macro_rules! each {
            ($w:literal, |$b:ident| $e:expr) => {
                for (d, $b) in dst.iter_mut().zip(src.chunks_exact($w)) {
                    *d = valid::<VALID>($e);
                }
            };
        }
        use Endian::{Big, Little};
        match (self, endian) {
            (SampleFormat::Ibm32, Big) => decode_ibm::<true, VALID>(src, dst),
            (SampleFormat::Ibm32, Little) => decode_ibm::<false, VALID>(src, dst),
            (SampleFormat::Ieee32, Big) => {
                each!(4, |b| f32::from_bits(u32::from_be_bytes([
                    b[0], b[1], b[2], b[3]
                ])))
            }
            (SampleFormat::Ieee32, Little) => {
                each!(4, |b| f32::from_bits(u32::from_le_bytes([
                    b[0], b[1], b[2], b[3]
                ])))
            }
            (SampleFormat::Int32, e) => each!(4, |b| e.i32(b) as f32),
            (SampleFormat::UInt32, e) => each!(4, |b| e.u32(b) as f32),
            (SampleFormat::Int16, e) => each!(2, |b| e.i16(b) as f32),
            (SampleFormat::UInt16, e) => each!(2, |b| e.u16(b) as f32),
            (SampleFormat::Int8, _) => each!(1, |b| b[0] as i8 as f32),
            (SampleFormat::UInt8, _) => each!(1, |b| b[0] as f32),
            (SampleFormat::Ieee64, e) => each!(8, |b| e.f64(b) as f32),
            (SampleFormat::Int64, e) => each!(8, |b| e.u64(b) as i64 as f32),
            (SampleFormat::UInt64, e) => each!(8, |b| e.u64(b) as f32),
            (SampleFormat::Int24, e) => each!(3, |b| ((u24(e, b) << 8) as i32 >> 8) as f32),
            (SampleFormat::UInt24, e) => each!(3, |b| u24(e, b) as f32),
            (SampleFormat::FixedGain32, _) => {
                unreachable!("format 4 is refused when the file is opened")
            }
        }
    }

    /// Whether [`SampleFormat::decode`] can read this format.
    pub fn readable(self) -> bool {
        self != SampleFormat::FixedGain32
    }

    /// Whether [`SampleFormat::encode`] can write this format.
    pub fn writable(self) -> bool {
        matches!(self, SampleFormat::Ibm32 | SampleFormat::Ieee32)
    }

    /// Encodes `src` into `dst` (at least `src.len() * size()` bytes). Only IBM and IEEE 4-byte
    /// floats are written; the writer refuses other formats before calling this.
    pub fn encode(self, endian: Endian, src: &[f32], dst: &mut [u8]) {
        let dst = &mut dst[..src.len() * 4];
        for (s, d) in src.iter().zip(dst.chunks_exact_mut(4)) {
            let bits = match self {
                SampleFormat::Ibm32 => f32_to_ibm(*s),
                SampleFormat::Ieee32 => s.to_bits(),
                other => unreachable!("encode called for unwritable format {other:?}"),
            };
            endian.put_u32(d, bits);
        }
    }
}

impl fmt::Display for SampleFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.code(), self.description())
    }
}

fn u24(e: Endian, b: &[u8]) -> u32 {
    match e {
        Endian::Big => (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32,
        Endian::Little => (b[2] as u32) << 16 | (b[1] as u32) << 8 | b[0] as u32,
    }
}

/// `v`, or the canonical NaN for NaN and infinities where `VALID` asks for it; branch-free, so
/// that the loops around it vectorise.
#[inline(always)]
fn valid<const VALID: bool>(v: f32) -> f32 {
    let invalid = v.to_bits() & 0x7f80_0000 == 0x7f80_0000;
    if VALID && invalid {
        f32::NAN
    } else {
        v
    }
}

/// Decodes IBM samples: the vectorised formula over a block, then a scalar fix-up of the rare
/// unnormalised words the block holds.
#[inline(always)]
fn decode_ibm<const BIG: bool, const VALID: bool>(src: &[u8], dst: &mut [f32]) {
    const BLOCK: usize = 256;
    let word = |b: [u8; 4]| {
        if BIG {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    };
    for (d, s) in dst.chunks_mut(BLOCK).zip(src.chunks(BLOCK * 4)) {
        let mut any_unnormalised = false;
        for (v, b) in d.iter_mut().zip(s.chunks_exact(4)) {
            let u = word([b[0], b[1], b[2], b[3]]);
            any_unnormalised |= (u & 0x00F0_0000 == 0) & (u & 0x7FFF_FFFF >= IBM_MIN_MAGNITUDE);
            *v = valid::<VALID>(normalised_ibm_to_f32(u));
        }
        if any_unnormalised {
            for (v, b) in d.iter_mut().zip(s.chunks_exact(4)) {
                let u = word([b[0], b[1], b[2], b[3]]);
                if is_unnormalised(u) {
                    *v = valid::<VALID>(unnormalised_ibm_to_f32(u));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_formats_decode_both_byte_orders() {
        let mut out = [0f32; 2];
        SampleFormat::Int24.decode(Endian::Big, &[0xFF, 0xFF, 0xFE, 0x00, 0x01, 0x00], &mut out);
        assert_eq!(out, [-2.0, 256.0]);
        SampleFormat::Int24.decode(
            Endian::Little,
            &[0xFE, 0xFF, 0xFF, 0x00, 0x01, 0x00],
            &mut out,
        );
        assert_eq!(out, [-2.0, 256.0]);
        SampleFormat::UInt24.decode(Endian::Big, &[0xFF, 0xFF, 0xFE, 0x00, 0x01, 0x00], &mut out);
        assert_eq!(out, [16777214.0, 256.0]);
        SampleFormat::Int16.decode(Endian::Little, &[0x00, 0x80, 0x01, 0x00], &mut out);
        assert_eq!(out, [-32768.0, 1.0]);
    }

    #[test]
    fn encode_then_decode_is_identity_for_ieee() {
        let src = [1.5f32, -0.0, f32::MAX, f32::MIN_POSITIVE, f32::NAN];
        for e in [Endian::Big, Endian::Little] {
            let mut bytes = [0u8; 20];
            SampleFormat::Ieee32.encode(e, &src, &mut bytes);
            let mut back = [0f32; 5];
            SampleFormat::Ieee32.decode(e, &bytes, &mut back);
            for (a, b) in src.iter().zip(back) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    #[test]
    fn decode_valid_is_decode_with_nan_and_infinities_made_the_nan() {
        // IEEE: a NaN with a payload, both infinities, finite values; IBM: values past f32's
        // range (the overflow pattern) and unnormalised ones; 300 samples, past one IBM block.
        let ieee = [
            1.5f32,
            f32::from_bits(0x7fa0_0001),
            f32::INFINITY,
            -0.0,
            f32::NEG_INFINITY,
        ];
        let ibm = [
            0x4110_0000u32,
            0x7fff_ffff,
            0xffff_ffff,
            0x4101_0000,
            0x0000_0000,
        ];
        for (format, words) in [
            (SampleFormat::Ieee32, ieee.map(f32::to_bits)),
            (SampleFormat::Ibm32, ibm),
        ] {
            for e in [Endian::Big, Endian::Little] {
                let mut bytes = vec![0u8; 300 * 4];
                for (i, b) in bytes.chunks_exact_mut(4).enumerate() {
                    e.put_u32(b, words[i % words.len()]);
                }
                let (mut plain, mut valid) = (vec![0f32; 300], vec![0f32; 300]);
                format.decode(e, &bytes, &mut plain);
                format.decode_valid(e, &bytes, &mut valid);
                let mut invalid = 0;
                for (p, v) in plain.iter().zip(&valid) {
                    if p.is_finite() {
                        assert_eq!(p.to_bits(), v.to_bits(), "{format:?}");
                    } else {
                        invalid += 1;
                        assert_eq!(v.to_bits(), f32::NAN.to_bits(), "{format:?}: {p}");
                    }
                }
                assert!(invalid >= 120, "{format:?}: {invalid} invalid samples");
                // In segments of 64 (the last one partial, NaN after it), 100 values apart.
                let mut segments = vec![0f32; 5 * 100];
                format.decode_valid_segments(e, &bytes, 300, (&mut segments, 64, 100));
                for (k, out) in segments.chunks(100).enumerate() {
                    for (s, v) in out.iter().enumerate() {
                        let want = match k * 64 + s {
                            _ if s >= 64 => 0.0,
                            i if i < 300 => valid[i],
                            _ => f32::NAN,
                        };
                        assert_eq!(v.to_bits(), want.to_bits(), "{format:?} {e:?} {k} {s}");
                    }
                }
            }
        }
    }
}
