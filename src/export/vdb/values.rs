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
/// Metadata byte `NO_MASK_OR_INACTIVE_VALS`.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;

/// How values are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Codec {
    pub zip: bool,
    pub half: bool,
}

impl Codec {
    /// The grid's compression flags.
    pub fn flags(&self) -> u32 {
        COMPRESS_ACTIVE_MASK | if self.zip { COMPRESS_ZIP } else { 0 }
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
            self.write_data(out, &bytes);
        } else {
            let mut bytes = Vec::with_capacity(active.len() * 4);
            for v in active {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            self.write_data(out, &bytes);
        }
    }

    fn write_data(&self, out: &mut Vec<u8>, bytes: &[u8]) {
        if !self.zip {
            out.extend_from_slice(bytes);
            return;
        }
        let mut z = ZlibEncoder::new(
            Vec::with_capacity(bytes.len() / 2 + 64),
            flate2::Compression::default(),
        );
        let zipped = z.write_all(bytes).and_then(|_| z.finish()).ok();
        match zipped {
            Some(zipped) if zipped.len() < bytes.len() => {
                out.extend_from_slice(&(zipped.len() as i64).to_le_bytes());
                out.extend_from_slice(&zipped);
            }
            _ => {
                out.extend_from_slice(&(-(bytes.len() as i64)).to_le_bytes());
                out.extend_from_slice(bytes);
            }
        }
    }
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
            zip: false,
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
            zip: true,
            half: false,
        }
        .write_values(&mut out, &[0.123_456_7]);
        assert_eq!(i64::from_le_bytes(out[1..9].try_into().unwrap()), -4);
        let mut out = Vec::new();
        Codec {
            zip: true,
            half: false,
        }
        .write_values(&mut out, &[0.5; 512]);
        let n = i64::from_le_bytes(out[1..9].try_into().unwrap());
        assert!(n > 0 && (n as usize) == out.len() - 9, "{n}");
    }

    #[test]
    fn half_rounds_to_nearest() {
        assert_eq!(to_half(1.0), 0x3c00);
        assert_eq!(through_half(65504.0), 65504.0);
        assert!(through_half(1e6).is_infinite());
    }
}
