//! The byte shuffle applied to a brick's bytes before zstd (the Zarr v3 `numcodecs.shuffle`
//! codec, which zarrs and zarr-python decode): byte k of every element goes to plane k, so the
//! output holds all the elements' lowest bytes, then all their next bytes, and so on.
//!
//! Why: a float's sign-and-exponent byte varies little from sample to sample while its low
//! mantissa bytes are noise. Interleaved, zstd Huffman-codes a mix of the two and finds almost
//! nothing; shuffled, the exponent plane compresses well and the noise planes are stored as they
//! are at almost no cost, so that a fast zstd level on shuffled bytes (literals Huffman-coded,
//! as the shard encoder sets zstd) stores bricks smaller than zstd 1 on interleaved ones, and
//! faster.
//!
//! [`unshuffle`], its inverse (AVX2 for 2- and 4-byte elements, as the shuffle), is what the
//! read path decodes bricks with (`read.rs`); the tests check the shuffle against zarrs' own
//! `numcodecs.shuffle` decoder, which is what zarr-python and zarrs read it with.

/// Writes `src` shuffled for elements of `element_size` bytes into `dst` (of the same length,
/// a whole number of elements): `dst[k * n + i] = src[i * element_size + k]` for `n` elements.
/// An element size of 1 copies.
pub fn shuffle(src: &[u8], dst: &mut [u8], element_size: usize) {
    assert_eq!(src.len(), dst.len(), "shuffle: output length");
    assert!(
        element_size > 0 && src.len() % element_size == 0,
        "shuffle: element size"
    );
    #[cfg(target_arch = "x86_64")]
    if matches!(element_size, 2 | 4) && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        let done = unsafe {
            if element_size == 4 {
                shuffle4_avx2(src, dst)
            } else {
                shuffle2_avx2(src, dst)
            }
        };
        return shuffle_tail(src, dst, element_size, done);
    }
    shuffle_tail(src, dst, element_size, 0)
}

/// The inverse of [`shuffle`]: `dst[i * element_size + k] = src[k * n + i]`.
pub fn unshuffle(src: &[u8], dst: &mut [u8], element_size: usize) {
    assert_eq!(src.len(), dst.len(), "unshuffle: output length");
    assert!(
        element_size > 0 && src.len() % element_size == 0,
        "unshuffle: element size"
    );
    if element_size == 1 {
        dst.copy_from_slice(src);
        return;
    }
    if matches!(element_size, 2 | 4) && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        let done = unsafe {
            if element_size == 4 {
                unshuffle4_avx2(src, dst)
            } else {
                unshuffle2_avx2(src, dst)
            }
        };
        return unshuffle_tail(src, dst, element_size, done);
    }
    unshuffle_tail(src, dst, element_size, 0)
}

/// The scalar unshuffle of elements `from..` (the vector kernels' tail, or all of them).
fn unshuffle_tail(src: &[u8], dst: &mut [u8], element_size: usize, from: usize) {
    let n = src.len() / element_size;
    for (i, element) in dst.chunks_exact_mut(element_size).enumerate().skip(from) {
        for (k, byte) in element.iter_mut().enumerate() {
            *byte = src[k * n + i];
        }
    }
}

/// Unshuffles 4-byte elements 32 at a time (a vector from each plane, bytes then words
/// interleaved within 128-bit lanes, the lanes put in element order); returns how many
/// elements it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn unshuffle4_avx2(src: &[u8], dst: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let n = src.len() / 4;
    let whole = n - n % 32;
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for i in (0..whole).step_by(32) {
        // SAFETY: i + 32 ≤ n, so each plane's 32 bytes and the 128 output bytes are in bounds.
        unsafe {
            let p = |k: usize| _mm256_loadu_si256(s.add(k * n + i).cast());
            let (x0, x1, x2, x3) = (p(0), p(1), p(2), p(3));
            // Per lane: 16-bit pairs (bytes 0, 1 and 2, 3 of each element), then elements.
            let (lo01, hi01) = (_mm256_unpacklo_epi8(x0, x1), _mm256_unpackhi_epi8(x0, x1));
            let (lo23, hi23) = (_mm256_unpacklo_epi8(x2, x3), _mm256_unpackhi_epi8(x2, x3));
            // Lane 0 holds elements 0–3, 4–7, 8–11, 12–15; lane 1 the same + 16.
            let e0 = _mm256_unpacklo_epi16(lo01, lo23);
            let e1 = _mm256_unpackhi_epi16(lo01, lo23);
            let e2 = _mm256_unpacklo_epi16(hi01, hi23);
            let e3 = _mm256_unpackhi_epi16(hi01, hi23);
            let o = d.add(4 * i);
            _mm256_storeu_si256(o.cast(), _mm256_permute2x128_si256::<0x20>(e0, e1));
            _mm256_storeu_si256(o.add(32).cast(), _mm256_permute2x128_si256::<0x20>(e2, e3));
            _mm256_storeu_si256(o.add(64).cast(), _mm256_permute2x128_si256::<0x31>(e0, e1));
            _mm256_storeu_si256(o.add(96).cast(), _mm256_permute2x128_si256::<0x31>(e2, e3));
        }
    }
    whole
}

/// Unshuffles 2-byte elements 32 at a time; returns how many elements it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn unshuffle2_avx2(src: &[u8], dst: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let n = src.len() / 2;
    let whole = n - n % 32;
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for i in (0..whole).step_by(32) {
        // SAFETY: i + 32 ≤ n, so each plane's 32 bytes and the 64 output bytes are in bounds.
        unsafe {
            let x0 = _mm256_loadu_si256(s.add(i).cast());
            let x1 = _mm256_loadu_si256(s.add(n + i).cast());
            // Lane 0: elements 0–7 and 8–15; lane 1 the same + 16.
            let (lo, hi) = (_mm256_unpacklo_epi8(x0, x1), _mm256_unpackhi_epi8(x0, x1));
            let o = d.add(2 * i);
            _mm256_storeu_si256(o.cast(), _mm256_permute2x128_si256::<0x20>(lo, hi));
            _mm256_storeu_si256(o.add(32).cast(), _mm256_permute2x128_si256::<0x31>(lo, hi));
        }
    }
    whole
}

/// The scalar shuffle of elements `from..` (the vector kernels' tail, or all of them).
fn shuffle_tail(src: &[u8], dst: &mut [u8], element_size: usize, from: usize) {
    let n = src.len() / element_size;
    for (i, element) in src.chunks_exact(element_size).enumerate().skip(from) {
        for (k, &byte) in element.iter().enumerate() {
            dst[k * n + i] = byte;
        }
    }
}

/// Shuffles 4-byte elements 32 at a time (four vectors: bytes grouped by plane within each
/// 128-bit lane, a 4 × 4 transpose of dwords, then the lanes' dwords put in element order);
/// returns how many elements it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn shuffle4_avx2(src: &[u8], dst: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let n = src.len() / 4;
    let whole = n - n % 32;
    let group = _mm256_setr_epi8(
        0, 4, 8, 12, 1, 5, 9, 13, 2, 6, 10, 14, 3, 7, 11, 15, 0, 4, 8, 12, 1, 5, 9, 13, 2, 6, 10,
        14, 3, 7, 11, 15,
    );
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for i in (0..whole).step_by(32) {
        // SAFETY: elements i..i + 32 are in `src`, and plane k's bytes i..i + 32 in `dst`.
        unsafe {
            let load = |j: usize| {
                let v = _mm256_loadu_si256(s.add(4 * i + 32 * j).cast());
                _mm256_shuffle_epi8(v, group)
            };
            let (v0, v1, v2, v3) = (load(0), load(1), load(2), load(3));
            let t0 = _mm256_unpacklo_epi32(v0, v1);
            let t1 = _mm256_unpackhi_epi32(v0, v1);
            let t2 = _mm256_unpacklo_epi32(v2, v3);
            let t3 = _mm256_unpackhi_epi32(v2, v3);
            let planes = [
                _mm256_unpacklo_epi64(t0, t2),
                _mm256_unpackhi_epi64(t0, t2),
                _mm256_unpacklo_epi64(t1, t3),
                _mm256_unpackhi_epi64(t1, t3),
            ];
            for (k, p) in planes.into_iter().enumerate() {
                let p = _mm256_permutevar8x32_epi32(p, order);
                _mm256_storeu_si256(d.add(k * n + i).cast(), p);
            }
        }
    }
    whole
}

/// Shuffles 2-byte elements 32 at a time (two vectors: bytes grouped by plane within each
/// 128-bit lane, then the lanes' halves put in element order); returns how many it did.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn shuffle2_avx2(src: &[u8], dst: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let n = src.len() / 2;
    let whole = n - n % 32;
    let group = _mm256_setr_epi8(
        0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15, 0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5,
        7, 9, 11, 13, 15,
    );
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for i in (0..whole).step_by(32) {
        // SAFETY: elements i..i + 32 are in `src`, and plane k's bytes i..i + 32 in `dst`.
        unsafe {
            let v0 = _mm256_shuffle_epi8(_mm256_loadu_si256(s.add(2 * i).cast()), group);
            let v1 = _mm256_shuffle_epi8(_mm256_loadu_si256(s.add(2 * i + 32).cast()), group);
            let lo = _mm256_permute4x64_epi64(_mm256_unpacklo_epi64(v0, v1), 0b11_01_10_00);
            let hi = _mm256_permute4x64_epi64(_mm256_unpackhi_epi64(v0, v1), 0b11_01_10_00);
            _mm256_storeu_si256(d.add(i).cast(), lo);
            _mm256_storeu_si256(d.add(n + i).cast(), hi);
        }
    }
    whole
}

#[cfg(test)]
mod tests {
    use std::borrow::Cow;

    use zarrs::array::codec::ShuffleCodec;
    use zarrs::array::{BytesRepresentation, BytesToBytesCodecTraits, CodecOptions};

    use super::*;

    /// Bytes that are all different in their low bits (a fixed LCG).
    fn bytes(len: usize) -> Vec<u8> {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        (0..len)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 56) as u8
            })
            .collect()
    }

    #[test]
    fn shuffle_puts_byte_k_of_element_i_at_k_n_plus_i() {
        // Lengths that are and are not whole vectors, and shorter than one.
        for element_size in [1, 2, 4, 8] {
            for n in [0, 1, 31, 32, 33, 64, 100, 4096 + 7] {
                let src = bytes(n * element_size);
                let mut dst = vec![0u8; src.len()];
                shuffle(&src, &mut dst, element_size);
                for i in 0..n {
                    for k in 0..element_size {
                        assert_eq!(
                            dst[k * n + i],
                            src[i * element_size + k],
                            "size {element_size}, {n} elements: byte {k} of {i}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn zarrs_numcodecs_shuffle_decodes_what_shuffle_writes() {
        for element_size in [2, 4] {
            let src = bytes(16 * 16 * 16 * element_size + 3 * element_size);
            let mut dst = vec![0u8; src.len()];
            shuffle(&src, &mut dst, element_size);
            let codec = ShuffleCodec::new(element_size);
            let decoded = codec
                .decode(
                    Cow::Owned(dst),
                    &BytesRepresentation::FixedSize(src.len() as u64),
                    &CodecOptions::default(),
                )
                .expect("zarrs decodes it");
            assert_eq!(decoded.as_ref(), &src[..], "element size {element_size}");
        }
    }

    #[test]
    fn unshuffle_inverts_shuffle() {
        // Lengths that are and are not whole vectors (the AVX2 kernels' and their tail's).
        for size in [1usize, 2, 4, 8] {
            for n in [0, 1, 31, 32, 33, 37, 64, 100, 4096 + 7] {
                let src: Vec<u8> = (0..size * n).map(|i| (i * 7 % 251) as u8).collect();
                let mut shuffled = vec![0; src.len()];
                let mut back = vec![0; src.len()];
                shuffle(&src, &mut shuffled, size);
                unshuffle(&shuffled, &mut back, size);
                assert_eq!(back, src, "element size {size}, {n} elements");
            }
        }
    }
}
