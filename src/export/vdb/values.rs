//! The byte encodings of a VDB file: little-endian scalars, strings, node masks, and a node's
//! values as OpenVDB's `io::writeCompressedValues` lays them out.
//!
//! Every grid is written with active-mask compression, and every inactive value is the
//! background (0), so a node's values are one metadata byte (0: "no mask, inactive values are
//! the background") followed by its active values only, optionally as half floats, optionally
//! zlib-compressed as one block: an i64 byte count, negative when the block is stored raw because
//! zlib did not make it smaller (as `io::zipToStream` does).

use std::io::Write;

use flate2::write::ZlibEncoder;

/// `io::COMPRESS_ZIP`.
pub const COMPRESS_ZIP: u32 = 0x1;
/// `io::COMPRESS_ACTIVE_MASK`.
pub const COMPRESS_ACTIVE_MASK: u32 = 0x2;
/// `io::COMPRESS_BLOSC`.
pub const COMPRESS_BLOSC: u32 = 0x4;
/// Metadata byte `NO_MASK_OR_INACTIVE_VALS`.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;

/// How a node's block of values is compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    None,
    Zlib,
    Blosc,
}

/// How values are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Codec {
    pub compression: Compression,
    pub half: bool,
}

impl Codec {
    /// The grid's compression flags.
    pub fn flags(&self) -> u32 {
        COMPRESS_ACTIVE_MASK
            | match self.compression {
                Compression::None => 0,
                Compression::Zlib => COMPRESS_ZIP,
                Compression::Blosc => COMPRESS_BLOSC,
            }
    }

    /// `file_compression` as OpenVDB's `compressionToString` spells it.
    pub fn describe(&self) -> &'static str {
        match self.compression {
            Compression::None => "active values",
            Compression::Zlib => "zip + active values",
            Compression::Blosc => "blosc + active values",
        }
    }

    /// Appends a node's values: `active` are its active values in offset order.
    pub fn write_values(&self, out: &mut Vec<u8>, active: &[f32]) {
        out.push(NO_MASK_OR_INACTIVE_VALS);
        if self.half {
            // OpenVDB writes nothing for an empty half buffer.
            if active.is_empty() {
                return;
            }
            let bytes: Vec<u8> = active
                .iter()
                .flat_map(|&v| to_half(v).to_le_bytes())
                .collect();
            self.write_data(out, &bytes, 2);
        } else {
            let mut bytes = Vec::with_capacity(active.len() * 4);
            for v in active {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            self.write_data(out, &bytes, 4);
        }
    }

    /// `io::writeData`: the bytes of `size`-byte elements, compressed or not.
    fn write_data(&self, out: &mut Vec<u8>, bytes: &[u8], size: usize) {
        let packed = match self.compression {
            Compression::None => {
                out.extend_from_slice(bytes);
                return;
            }
            Compression::Zlib => zlib(bytes),
            Compression::Blosc => (!bytes.is_empty()).then(|| blosc(bytes, size)),
        };
        match packed {
            Some(p) if p.len() < bytes.len() => {
                out.extend_from_slice(&(p.len() as i64).to_le_bytes());
                out.extend_from_slice(&p);
            }
            _ => {
                out.extend_from_slice(&(-(bytes.len() as i64)).to_le_bytes());
                out.extend_from_slice(bytes);
            }
        }
    }
}

fn zlib(bytes: &[u8]) -> Option<Vec<u8>> {
    let mut z = ZlibEncoder::new(
        Vec::with_capacity(bytes.len() / 2 + 64),
        flate2::Compression::default(),
    );
    z.write_all(bytes).and_then(|_| z.finish()).ok()
}

/// A Blosc 1 chunk of `bytes` (elements of `size` bytes): the 16-byte header, the start of its
/// one block, and the block as one LZ4 stream of the byte-shuffled data (stored as is, with its
/// size as the stream's length, where LZ4 does not make it smaller).
pub fn blosc(bytes: &[u8], size: usize) -> Vec<u8> {
    const VERSION: u8 = 2; // BLOSC_VERSION_FORMAT
    const LZ4_VERSION: u8 = 1; // BLOSC_LZ4_VERSION_FORMAT
    const SHUFFLE: u8 = 0x1;
    const DONT_SPLIT: u8 = 0x10;
    const LZ4: u8 = 1 << 5;
    let n = bytes.len();
    let elements = n / size;
    let mut shuffled = vec![0u8; n];
    for i in 0..elements {
        for j in 0..size {
            shuffled[j * elements + i] = bytes[i * size + j];
        }
    }
    shuffled[elements * size..].copy_from_slice(&bytes[elements * size..]);
    let lz4 = lz4_flex::block::compress(&shuffled);
    let stream: &[u8] = if lz4.len() < n { &lz4 } else { &shuffled };
    let total = 16 + 4 + 4 + stream.len();
    let mut chunk = Vec::with_capacity(total);
    chunk.extend_from_slice(&[VERSION, LZ4_VERSION, SHUFFLE | DONT_SPLIT | LZ4, size as u8]);
    for v in [n as u32, n as u32, total as u32, 20, stream.len() as u32] {
        chunk.extend_from_slice(&v.to_le_bytes());
    }
    chunk.extend_from_slice(stream);
    chunk
}

/// f32 → IEEE half bits, rounding to nearest even (as Imath's `half` does).
pub fn to_half(v: f32) -> u16 {
    half::f16::from_f32(v).to_bits()
}

/// The value a half float stores for `v`.
pub fn through_half(v: f32) -> f32 {
    half::f16::from_f32(v).to_f32()
}

/// Appends a u32/i32/f32/i64/f64 and friends, little-endian.
pub fn put<const N: usize>(out: &mut Vec<u8>, bytes: [u8; N]) {
    out.extend_from_slice(&bytes);
}

/// Appends a string as `io::writeString` does: u32 length, then the bytes.
pub fn put_string(out: &mut Vec<u8>, s: &str) {
    put(out, (s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// Appends a node mask: its 64-bit words, little-endian.
pub fn put_mask(out: &mut Vec<u8>, words: &[u64]) {
    for w in words {
        put(out, w.to_le_bytes());
    }
}

/// A metadata value of a MetaMap.
#[derive(Clone, Debug, PartialEq)]
pub enum Meta {
    String(String),
    Bool(bool),
    Int64(i64),
    Double(f64),
    Vec3i([i32; 3]),
    Vec3d([f64; 3]),
}

/// Appends a MetaMap (`MetaMap::writeMeta`): a u32 count, then name, type name, u32 size and
/// the value for each entry.
pub fn put_meta(out: &mut Vec<u8>, entries: &[(String, Meta)]) {
    put(out, (entries.len() as u32).to_le_bytes());
    for (name, value) in entries {
        put_string(out, name);
        let mut v = Vec::new();
        let type_name = match value {
            Meta::String(s) => {
                v.extend_from_slice(s.as_bytes());
                "string"
            }
            Meta::Bool(b) => {
                v.push(*b as u8);
                "bool"
            }
            Meta::Int64(i) => {
                put(&mut v, i.to_le_bytes());
                "int64"
            }
            Meta::Double(d) => {
                put(&mut v, d.to_le_bytes());
                "double"
            }
            Meta::Vec3i(c) => {
                c.iter().for_each(|x| put(&mut v, x.to_le_bytes()));
                "vec3i"
            }
            Meta::Vec3d(c) => {
                c.iter().for_each(|x| put(&mut v, x.to_le_bytes()));
                "vec3d"
            }
        };
        put_string(out, type_name);
        put(out, (v.len() as u32).to_le_bytes());
        out.extend_from_slice(&v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_values_are_the_active_floats_after_a_zero_byte() {
        let mut out = Vec::new();
        Codec {
            compression: Compression::None,
            half: false,
        }
        .write_values(&mut out, &[1.0, -2.5]);
        assert_eq!(out[0], 0);
        assert_eq!(&out[1..5], &1.0f32.to_le_bytes());
        assert_eq!(out.len(), 9);
    }

    #[test]
    fn incompressible_zip_blocks_are_stored_raw_with_a_negative_size() {
        let mut out = Vec::new();
        Codec {
            compression: Compression::Zlib,
            half: false,
        }
        .write_values(&mut out, &[0.123_456_7]);
        assert_eq!(i64::from_le_bytes(out[1..9].try_into().unwrap()), -4);
        let mut out = Vec::new();
        Codec {
            compression: Compression::Zlib,
            half: false,
        }
        .write_values(&mut out, &[0.5; 512]);
        let n = i64::from_le_bytes(out[1..9].try_into().unwrap());
        assert!(n > 0 && (n as usize) == out.len() - 9, "{n}");
    }

    #[test]
    fn blosc_chunks_unshuffle_and_decompress_to_the_input() {
        let values: Vec<u8> = (0..512u32)
            .flat_map(|i| ((i % 37) as f32 * 0.25).to_le_bytes())
            .collect();
        let chunk = blosc(&values, 4);
        assert_eq!(&chunk[..4], &[2, 1, 0x31, 4]);
        let word = |at: usize| u32::from_le_bytes(chunk[at..at + 4].try_into().unwrap()) as usize;
        assert_eq!(
            (word(4), word(8), word(12), word(16)),
            (2048, 2048, chunk.len(), 20)
        );
        let stream = &chunk[24..24 + word(20)];
        let shuffled = lz4_flex::block::decompress(stream, 2048).unwrap();
        let back: Vec<u8> = (0..2048).map(|b| shuffled[(b % 4) * 512 + b / 4]).collect();
        assert_eq!(back, values);
        assert!(chunk.len() < values.len());
    }

    #[test]
    fn half_rounds_to_nearest() {
        assert_eq!(to_half(1.0), 0x3c00);
        assert_eq!(through_half(65504.0), 65504.0);
        assert!(through_half(1e6).is_infinite());
    }
}
