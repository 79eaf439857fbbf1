//! One zstd frame for a brick's shuffled bytes ([`crate::shuffle`]) in which the planes that are
//! noise are stored as zstd raw blocks, without passing through the compressor.
//!
//! Why: a shuffled f32 brick is four planes, and on seismic amplitudes the three low ones (mantissa
//! bytes) are noise that zstd can only store as they are; at the fast levels it still counts every
//! one of their bytes' histogram, runs its match finder over them and copies them twice, a good
//! part of its time on a brick, only to store them as raw blocks would (but for those blocks'
//! 3-byte headers). Here a sample of each plane's bytes decides whether it is noise, and the frame
//! is written by hand: its header, the noise planes before the first plane that is not as raw
//! blocks, then the blocks zstd makes of the planes from the first to the last that are not noise
//! (one frame of its own, whose header is dropped), then the noise planes after them as raw blocks.
//! This is a standard frame (RFC 8878): raw blocks change no decoder state (no repeat offsets, no
//! entropy tables), and the compressed blocks only refer to bytes of their own run, so any zstd
//! decoder reads it (the tests decode it with zstd's own; the store's oracle test reads it with
//! zarr-python).
//!
//! Only at zstd's fast (negative) levels, where matches are rare by design and a plane's bytes
//! decide what it compresses to; at the other levels zstd sees every plane, as it would also
//! find repeats in noise.

/// The zstd frame magic number, little endian.
const MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];
/// The largest block a frame may hold (RFC 8878 §3.1.1.2.4: `min(Window_Size, 128 KiB)`).
const BLOCK_MAX: usize = 128 << 10;
/// Bytes of each plane sampled to judge it, in runs of `RUN`.
const SAMPLE: usize = 4096;
const RUN: usize = 64;
/// A plane whose sampled bytes' entropy estimate is above this many bits per byte is noise:
/// Huffman coding could save under 1.3% of it, less than zstd's own minimum gain for coding
/// literals (1/64 of them), so zstd would have stored it as it is too.
const NOISE_BITS: f64 = 7.9;

/// Whether the bytes written by [`compress_planes`] may differ from a plain zstd frame at
/// `level`: only the fast levels store noise planes themselves.
pub fn splits_planes(level: i32) -> bool {
    level < 0
}

/// Compresses `bytes`, `planes` planes of equal length (a shuffled brick), into `dst` as one
/// zstd frame; returns its length. `context` is set up for the level wanted, with no content
/// checksum. Where no plane is noise (or there is one plane) this is exactly `context.compress2`.
pub fn compress_planes(
    context: &mut zstd::zstd_safe::CCtx<'static>,
    dst: &mut [u8],
    bytes: &[u8],
    planes: usize,
) -> Result<usize, String> {
    use crate::codec::compress;
    if planes < 2 || bytes.len() % planes != 0 || bytes.is_empty() {
        return compress(context, dst, bytes);
    }
    let n = bytes.len() / planes;
    let noise: Vec<bool> = bytes.chunks_exact(n).map(is_noise).collect();
    let (Some(first), last) = (
        noise.iter().position(|&r| !r),
        noise.iter().rposition(|&r| !r),
    ) else {
        // Every plane is noise.
        let mut at = frame_header(dst, bytes.len())?;
        at = raw_blocks(dst, at, bytes, true)?;
        return Ok(at);
    };
    let last = last.expect("a plane that is not noise");
    if first == 0 && last == planes - 1 {
        return compress(context, dst, bytes);
    }
    let (before, middle, after) = (
        &bytes[..first * n],
        &bytes[first * n..(last + 1) * n],
        &bytes[(last + 1) * n..],
    );
    let start = FRAME_HEADER + raw_blocks_len(before.len());
    // zstd writes its own frame for the middle planes where its blocks are to go, with its
    // header just before them, over the end of where the raw blocks go (written after it);
    // when the header is not the size expected, the blocks are moved into place.
    let guess = inner_header_len(middle.len());
    if start < guess || dst.len() < start {
        return Err(too_small());
    }
    let made = compress(context, &mut dst[start - guess..], middle)?;
    let header = frame_header_len(&dst[start - guess..start - guess + made])?;
    let blocks = made - header;
    if header != guess {
        dst.copy_within(start - guess + header..start - guess + made, start);
    }
    let mut at = frame_header(dst, bytes.len())?;
    at = raw_blocks(dst, at, before, false)?;
    debug_assert_eq!(at, start);
    at += blocks;
    if !after.is_empty() {
        clear_last_block(&mut dst[start..at])?;
        at = raw_blocks(dst, at, after, true)?;
    }
    Ok(at)
}

/// Whether a plane's bytes look like noise, from a sample of them: the plug-in entropy estimate
/// with the Miller–Madow correction for its bias (a sample of 4096 uniform bytes reads 8.00 ± 0.01
/// bits). The sample is 64 runs of 64 bytes (a cache line each, so that sampling costs little
/// beside compressing the plane), starting at the points of a Weyl sequence over the plane (steps
/// of the golden ratio times its length): runs at even strides would all start at one depth of a
/// brick's traces, and miss, say, traces that end in fill.
fn is_noise(plane: &[u8]) -> bool {
    let len = plane.len();
    let mut counts = [0u32; 256];
    let total = len.min(SAMPLE);
    if total == len {
        for &b in plane {
            counts[b as usize] += 1;
        }
    } else {
        let span = len - RUN + 1;
        let step = (span as f64 * 0.618_033_988_75) as usize % span;
        let mut at = 0;
        for _ in 0..SAMPLE / RUN {
            for &b in &plane[at..at + RUN] {
                counts[b as usize] += 1;
            }
            at += step;
            if at >= span {
                at -= span;
            }
        }
    }
    if total < 256 {
        return false;
    }
    let n = total as f64;
    let (mut sum, mut seen) = (0.0f64, 0u32);
    for &c in &counts {
        if c > 0 {
            let c = c as f64;
            sum += c * c.log2();
            seen += 1;
        }
    }
    let entropy = n.log2() - sum / n + (seen as f64 - 1.0) / (2.0 * n * std::f64::consts::LN_2);
    entropy > NOISE_BITS
}

/// Bytes of the frame header written here: magic, descriptor, 4-byte content size.
const FRAME_HEADER: usize = 9;

/// Writes a single-segment frame header for `content` bytes (so the window is the whole
/// content) at the start of `dst`; returns its length.
fn frame_header(dst: &mut [u8], content: usize) -> Result<usize, String> {
    let size = u32::try_from(content).map_err(|_| "a brick over 4 GiB".to_string())?;
    let out = dst.get_mut(..FRAME_HEADER).ok_or_else(too_small)?;
    out[..4].copy_from_slice(&MAGIC);
    // Frame_Content_Size_Flag 2 (4 bytes), Single_Segment_Flag, no checksum, no dictionary.
    out[4] = 0b1010_0000;
    out[5..9].copy_from_slice(&size.to_le_bytes());
    Ok(FRAME_HEADER)
}

/// The bytes `len` bytes take as raw blocks.
fn raw_blocks_len(len: usize) -> usize {
    len + 3 * len.div_ceil(BLOCK_MAX)
}

/// Writes `bytes` as raw blocks at `at` (the last one flagged last if `last`); returns the end.
fn raw_blocks(dst: &mut [u8], mut at: usize, bytes: &[u8], last: bool) -> Result<usize, String> {
    if dst.len() < at + raw_blocks_len(bytes.len()) {
        return Err(too_small());
    }
    let count = bytes.len().div_ceil(BLOCK_MAX);
    for (i, block) in bytes.chunks(BLOCK_MAX).enumerate() {
        let header = (block.len() as u32) << 3 | u32::from(last && i + 1 == count);
        dst[at..at + 3].copy_from_slice(&header.to_le_bytes()[..3]);
        dst[at + 3..at + 3 + block.len()].copy_from_slice(block);
        at += 3 + block.len();
    }
    Ok(at)
}

/// The header length zstd's one-shot compression writes for `len` bytes: a single segment
/// with the content size in 1, 2 or 4 bytes.
fn inner_header_len(len: usize) -> usize {
    5 + match len {
        0..=255 => 1,
        256..=65791 => 2,
        _ => 4,
    }
}

/// The length of the header of the frame `frame` starts with (refusing one with a checksum or
/// a dictionary, which this does not write).
fn frame_header_len(frame: &[u8]) -> Result<usize, String> {
    let bad = || "zstd wrote an unexpected frame header".to_string();
    if frame.len() < 5 || frame[..4] != MAGIC {
        return Err(bad());
    }
    let descriptor = frame[4];
    let single = descriptor & 0x20 != 0;
    if descriptor & 0x07 != 0 {
        return Err(bad());
    }
    let content = match descriptor >> 6 {
        0 => usize::from(single),
        1 => 2,
        2 => 4,
        _ => 8,
    };
    let len = 5 + usize::from(!single) + content;
    if frame.len() < len {
        return Err(bad());
    }
    Ok(len)
}

/// Clears the Last_Block flag of the last of `blocks` (a frame's blocks, without its header).
fn clear_last_block(blocks: &mut [u8]) -> Result<(), String> {
    let mut at = 0;
    while at + 3 <= blocks.len() {
        let header = u32::from_le_bytes([blocks[at], blocks[at + 1], blocks[at + 2], 0]);
        let size = (header >> 3) as usize;
        let body = if (header >> 1) & 3 == 1 { 1 } else { size };
        if header & 1 == 1 {
            if at + 3 + body != blocks.len() {
                break;
            }
            blocks[at] &= !1;
            return Ok(());
        }
        at += 3 + body;
    }
    Err("zstd wrote blocks that do not end the frame".to_string())
}

fn too_small() -> String {
    "the output buffer is too small for a brick's zstd frame".to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use zstd::zstd_safe::{CCtx, CParameter, ParamSwitch};

    fn context(level: i32) -> CCtx<'static> {
        let mut c = CCtx::create();
        c.set_parameter(CParameter::CompressionLevel(level))
            .unwrap();
        c.set_parameter(CParameter::LiteralCompressionMode(ParamSwitch::Enable))
            .unwrap();
        c
    }

    /// A plane of noise (a xorshift stream) or of a few repeated values.
    fn plane(noise: bool, n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed * 2 + 1;
        (0..n)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                if noise {
                    s as u8
                } else {
                    0x40 + ((i / 97) % 3) as u8 + (s % 2) as u8
                }
            })
            .collect()
    }

    #[test]
    fn every_mix_of_planes_decodes_to_its_bytes() {
        let mut c = context(-200);
        for (n, kinds) in [
            (64 * 64 * 64, vec![true, true, true, false]),
            (64 * 64 * 64, vec![false, true, true, true]),
            (64 * 64 * 64, vec![true, false, true, false]),
            (64 * 64 * 64, vec![true, true, true, true]),
            (64 * 64 * 64, vec![false, false, false, false]),
            (16 * 16 * 16, vec![true, false]),
            (16 * 16 * 16, vec![false, true]),
            (32 * 32 * 32, vec![true, true, false, true]),
            (100_000, vec![true, false, true]),
        ] {
            let bytes: Vec<u8> = kinds
                .iter()
                .enumerate()
                .flat_map(|(k, &r)| plane(r, n, 7 + k as u64))
                .collect();
            let mut dst = vec![0u8; zstd::zstd_safe::compress_bound(bytes.len()) + 64];
            let len = compress_planes(&mut c, &mut dst, &bytes, kinds.len()).unwrap();
            let back = zstd::bulk::decompress(&dst[..len], bytes.len()).unwrap();
            assert!(back == bytes, "{n} × {kinds:?}: decoded bytes differ");
            let mut whole = vec![0u8; dst.len()];
            let plain = c.compress2(&mut whole[..], &bytes).unwrap();
            assert!(
                (len as f64) < plain as f64 * 1.01 + 64.0,
                "{n} × {kinds:?}: {len} bytes against zstd's {plain}"
            );
            // Where a plane is noise the frame is written here, not zstd's own.
            assert_eq!(
                dst[..len] != whole[..plain],
                kinds.contains(&true),
                "{n} × {kinds:?}"
            );
        }
    }

    #[test]
    fn noise_is_told_from_structure() {
        assert!(is_noise(&plane(true, 1 << 18, 3)));
        assert!(!is_noise(&plane(false, 1 << 18, 3)));
        assert!(!is_noise(&vec![0u8; 1 << 18]));
        // 7 bits of noise (one bit always clear): 7 bits per byte, not noise.
        let seven: Vec<u8> = plane(true, 1 << 18, 5).iter().map(|b| b & 0x7F).collect();
        assert!(!is_noise(&seven));
        // Traces of 64 samples, noise in the first 28 of each and fill after (a brick whose
        // traces end): not noise, though every sample at one depth is.
        let ending: Vec<u8> = plane(true, 1 << 18, 9)
            .iter()
            .enumerate()
            .map(|(i, &b)| if i % 64 < 28 { b } else { 0 })
            .collect();
        assert!(!is_noise(&ending));
    }

    #[test]
    fn without_noise_the_frame_is_zstds_own() {
        let mut c = context(-200);
        let bytes: Vec<u8> = (0..4).flat_map(|k| plane(false, 1 << 16, k)).collect();
        let mut dst = vec![0u8; zstd::zstd_safe::compress_bound(bytes.len()) + 64];
        let len = compress_planes(&mut c, &mut dst, &bytes, 4).unwrap();
        let mut plain = vec![0u8; dst.len()];
        let made = c.compress2(&mut plain[..], &bytes).unwrap();
        assert_eq!(dst[..len], plain[..made]);
    }
}
