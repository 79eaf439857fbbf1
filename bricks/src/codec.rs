//! The codec chain of a volume's bricks, from memory to stored bytes: the `bytes` step (an
//! element's fill value and little-endian bytes, [`ShardElement`]), the optional byte shuffle
//! (`numcodecs.shuffle`, [`crate::shuffle`]), zstd ([`BrickCodec`], `compress`) and crc32c; the
//! same chain as zarrs codecs for its metadata and decoding, and read back from an array's
//! metadata. Chunk keys use the `.` separator.

use std::num::NonZeroU64;
use std::sync::Arc;

use serde_json::Value;
use zarrs::array::codec::{Crc32cCodec, ShuffleCodec, ZstdCodec};
use zarrs::array::{Array, BytesToBytesCodecTraits, ChunkKeySeparator};

use crate::fs::UnsyncedFilesystem;

/// An element type stored in a shard: its fill value and its little-endian bytes.
pub trait ShardElement: Copy + 'static {
    /// The array's fill value (what an empty voxel holds).
    const FILL: Self;
    /// Whether every value is bitwise the fill value (so the brick is not stored).
    fn all_fill(values: &[Self]) -> bool;
    /// The values' bytes, little endian.
    fn bytes(values: &[Self]) -> &[u8];
}

macro_rules! shard_element {
    ($t:ty, $fill:expr, $bits:expr) => {
        impl ShardElement for $t {
            const FILL: $t = $fill;
            fn all_fill(values: &[$t]) -> bool {
                let (bits, fill) = ($bits, $bits(Self::FILL));
                // Branch-free within a block of 64 (so that it vectorises), stopping at the first
                // block that is not all fill: a brick with data usually stops at its first block,
                // so that most bricks are not scanned whole.
                values
                    .chunks(64)
                    .all(|block| block.iter().fold(true, |acc, &v| acc & (bits(v) == fill)))
            }
            fn bytes(values: &[$t]) -> &[u8] {
                // SAFETY: plain numbers without padding, so any byte view of them is valid; on a
                // little-endian target their memory is their little-endian bytes.
                unsafe {
                    std::slice::from_raw_parts(
                        values.as_ptr().cast(),
                        std::mem::size_of_val(values),
                    )
                }
            }
        }
    };
}

#[cfg(not(target_endian = "little"))]
compile_error!("bricks writes shards from memory as little-endian bytes");

// Compared bitwise: the f32 fill is a NaN, which no float comparison equals.
shard_element!(f32, f32::NAN, |v: f32| v.to_bits());
shard_element!(i16, i16::MIN, |v: i16| v);
shard_element!(i8, i8::MIN, |v: i8| v);

/// The zstd level bricks are written at unless asked otherwise: a fast level, with literals
/// Huffman-coded (see the module's docs), on shuffled bytes.
pub const DEFAULT_ZSTD_LEVEL: i32 = -200;

/// The range of zstd levels (zstd's own: `ZSTD_minCLevel()` to `ZSTD_maxCLevel()`).
pub const ZSTD_LEVELS: std::ops::RangeInclusive<i32> = -(1 << 17)..=22;

/// How a volume's bricks are encoded after their little-endian bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BrickCodec {
    /// Whether the bytes are shuffled by element (`numcodecs.shuffle`) before zstd; an element
    /// of one byte is never shuffled.
    pub shuffle: bool,
    pub zstd_level: i32,
}

impl Default for BrickCodec {
    fn default() -> Self {
        BrickCodec {
            shuffle: true,
            zstd_level: DEFAULT_ZSTD_LEVEL,
        }
    }
}

/// Chunk keys are `c.i.j.k` (Zarr v3's `default` encoding with the `.` separator): every shard
/// of an array in one directory, not a directory per inline and per column of bricks (`/`,
/// the default), whose creation is a measurable part of an ingest on ext4.
pub(crate) const CHUNK_KEY_SEPARATOR: ChunkKeySeparator = ChunkKeySeparator::Dot;

pub(crate) fn nz(v: [usize; 3]) -> Vec<NonZeroU64> {
    v.iter()
        .map(|&x| NonZeroU64::new(x as u64).expect("non-zero"))
        .collect()
}

/// One zstd frame of `src` into `dst`; its length.
pub(crate) fn compress(
    context: &mut zstd::zstd_safe::CCtx<'static>,
    dst: &mut [u8],
    src: &[u8],
) -> Result<usize, String> {
    context
        .compress2(dst, src)
        .map_err(|c| zstd_error("compress a brick", c))
}

pub(crate) fn zstd_error(what: &str, code: usize) -> String {
    format!(
        "cannot {what}: zstd error {}",
        zstd::zstd_safe::get_error_name(code)
    )
}

/// A brick's bytes-to-bytes codecs: the shuffle (where `codec` has it and elements are wider
/// than a byte), zstd, crc32c.
pub(crate) fn brick_bytes_codecs(
    codec: BrickCodec,
    element_size: usize,
) -> Vec<Arc<dyn BytesToBytesCodecTraits>> {
    let mut codecs: Vec<Arc<dyn BytesToBytesCodecTraits>> = Vec::new();
    if codec.shuffle && element_size > 1 {
        codecs.push(Arc::new(ShuffleCodec::new(element_size)));
    }
    codecs.push(Arc::new(ZstdCodec::new(codec.zstd_level, false)));
    codecs.push(Arc::new(Crc32cCodec::new()));
    codecs
}

/// How a level array's bricks are encoded, from its metadata (`sharding_indexed`'s inner
/// codecs): shuffled where they name `numcodecs.shuffle`, at the inner `zstd`'s level (1 if
/// absent).
pub(crate) fn brick_codec_of(array: &Array<UnsyncedFilesystem>) -> BrickCodec {
    let meta = serde_json::to_value(array.metadata()).unwrap_or_default();
    let inner: Vec<&Value> = meta["codecs"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|c| {
            c["configuration"]["codecs"]
                .as_array()
                .into_iter()
                .flatten()
        })
        .collect();
    BrickCodec {
        shuffle: inner.iter().any(|c| c["name"] == "numcodecs.shuffle"),
        zstd_level: inner
            .iter()
            .find(|c| c["name"] == "zstd")
            .and_then(|c| c["configuration"]["level"].as_i64())
            .map_or(1, |l| l as i32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_fill_looks_at_every_value() {
        let mut v = vec![f32::NAN; 1000];
        assert!(f32::all_fill(&v));
        // Another NaN is not the fill value (compared bit for bit), nor is a number, wherever.
        for (at, x) in [(999, 1.0), (0, -0.0), (500, f32::from_bits(0x7fc0_0001))] {
            v[at] = x;
            assert!(!f32::all_fill(&v), "{at}");
            v[at] = f32::NAN;
        }
        let mut c = vec![i16::MIN; 130];
        assert!(i16::all_fill(&c));
        c[129] = 0;
        assert!(!i16::all_fill(&c));
        assert!(f32::all_fill(&[]));
    }
}
