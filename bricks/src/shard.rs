//! Encoding a column's shard here rather than through zarrs' sharding codec, into the same bytes
//! layout the array's metadata declares (Zarr v3 `sharding_indexed`: inner chunks of brick³ with
//! `bytes` (little endian) → `zstd` → `crc32c`, then an index of (offset, nbytes) u64 pairs in C
//! order with its own `crc32c`, at the end; an inner chunk wholly the fill value is not stored and
//! has the entry (u64::MAX, u64::MAX); a shard with no stored chunk is not written).
//!
//! Why: ingest writes every byte of a survey once, and zarrs' encoder made three copies of each
//! brick on the way (the subset it extracts, the bytes it encodes, the shard it assembles), built a
//! zstd context per brick, and allocated each shard afresh. Here each thread keeps one zstd context
//! and its buffers, a brick is gathered once from the column, compressed straight into the shard,
//! and the shard is written from the thread's buffer. Readers still decode through zarrs, and
//! zarr-python reads the result (the store's oracle test), which is what keeps this honest.

use std::cell::RefCell;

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
                values.iter().fold(true, |acc, &v| acc & (bits(v) == fill))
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

/// A thread's encoder: its zstd context (for one level at a time), the brick being encoded
/// (8-byte aligned, so that it can hold any element type) and the shard's bytes (grown, never
/// shrunk).
struct Encoder {
    level: i32,
    context: zstd::zstd_safe::CCtx<'static>,
    brick: Vec<u64>,
    out: Vec<u8>,
}

thread_local! {
    static ENCODER: RefCell<Option<Encoder>> = const { RefCell::new(None) };
}

/// Encodes a shard of `chunks` inner chunks of `brick_values` values each, in C order of the
/// inner chunk grid, and hands its bytes to `write`; or returns `Ok(false)` without calling it
/// when every chunk is wholly the fill value. `gather(z, values)` fills chunk z's values (C
/// order within the chunk) before it is encoded.
pub fn encode_shard<T: ShardElement, E>(
    chunks: usize,
    brick_values: usize,
    zstd_level: i32,
    mut gather: impl FnMut(usize, &mut [T]) -> Result<(), E>,
    write: impl FnOnce(&[u8]) -> Result<(), E>,
) -> Result<bool, E>
where
    E: From<String>,
{
    ENCODER.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().is_none_or(|e| e.level != zstd_level) {
            let mut context = zstd::zstd_safe::CCtx::create();
            context
                .set_parameter(zstd::zstd_safe::CParameter::CompressionLevel(zstd_level))
                .map_err(|c| E::from(zstd_error("set the zstd level", c)))?;
            *slot = Some(Encoder {
                level: zstd_level,
                context,
                brick: Vec::new(),
                out: Vec::new(),
            });
        }
        let enc = slot.as_mut().expect("just set");
        let brick_bytes = brick_values * std::mem::size_of::<T>();
        let bound = zstd::zstd_safe::compress_bound(brick_bytes) + 4;
        let need = chunks * bound + chunks * 16 + 4;
        if enc.out.len() < need {
            enc.out.resize(need, 0);
        }
        enc.brick.resize(brick_bytes.div_ceil(8), 0);
        let mut index = Vec::with_capacity(chunks * 16 + 4);
        let mut pos = 0usize;
        let mut stored = 0usize;
        for z in 0..chunks {
            // SAFETY: the buffer holds at least brick_values values of T (align ≤ 8, any bits
            // valid), and nothing else borrows it.
            let values: &mut [T] = unsafe {
                std::slice::from_raw_parts_mut(enc.brick.as_mut_ptr().cast(), brick_values)
            };
            gather(z, values)?;
            if T::all_fill(values) {
                index.extend_from_slice(&u64::MAX.to_le_bytes());
                index.extend_from_slice(&u64::MAX.to_le_bytes());
                continue;
            }
            let dst = &mut enc.out[pos..pos + bound - 4];
            let n = enc
                .context
                .compress2(dst, T::bytes(values))
                .map_err(|c| E::from(zstd_error("compress a brick", c)))?;
            let crc = crc32c::crc32c(&enc.out[pos..pos + n]);
            enc.out[pos + n..pos + n + 4].copy_from_slice(&crc.to_le_bytes());
            index.extend_from_slice(&(pos as u64).to_le_bytes());
            index.extend_from_slice(&((n + 4) as u64).to_le_bytes());
            pos += n + 4;
            stored += 1;
        }
        if stored == 0 {
            return Ok(false);
        }
        let crc = crc32c::crc32c(&index);
        index.extend_from_slice(&crc.to_le_bytes());
        enc.out[pos..pos + index.len()].copy_from_slice(&index);
        pos += index.len();
        write(&enc.out[..pos])?;
        Ok(true)
    })
}

/// Copies brick z of a column in shard shape (brick × brick × depth, C order) into `dst`
/// (brick³, C order): row (i, j) is `brick` values from (i·brick + j)·depth + z·brick.
pub fn gather_brick<T: Copy>(column: &[T], brick: usize, depth: usize, z: usize, dst: &mut [T]) {
    for (row, out) in dst.chunks_exact_mut(brick).enumerate() {
        out.copy_from_slice(&column[row * depth + z * brick..][..brick]);
    }
}

fn zstd_error(what: &str, code: usize) -> String {
    format!(
        "cannot {what}: zstd error {}",
        zstd::zstd_safe::get_error_name(code)
    )
}
