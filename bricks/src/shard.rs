//! Encoding a column's shard here rather than through zarrs' sharding codec, into the same bytes
//! layout the array's metadata declares (Zarr v3 `sharding_indexed`: inner chunks of brick³ with
//! `bytes` (little endian) → `numcodecs.shuffle` (where the volume has it, see [`crate::shuffle`])
//! → `zstd` → `crc32c`, then an index of (offset, nbytes) u64 pairs in C
//! order with its own `crc32c`, at the end; an inner chunk wholly the fill value is not stored and
//! has the entry (u64::MAX, u64::MAX); a shard with no stored chunk is not written).
//!
//! Why: ingest writes every byte of a survey once, and zarrs' encoder makes three copies of each
//! brick on the way (the subset it extracts, the bytes it encodes, the shard it assembles),
//! builds a zstd context per brick, and allocates each shard afresh. Here each thread keeps one
//! zstd context and its buffers, a brick is compressed straight from the caller's memory into
//! the shard (callers hold their columns brick after brick, so no brick is gathered), and the
//! shard is written from the thread's buffer.
//!
//! zstd always Huffman-codes literals here, at its negative ("fast") levels too, where it would
//! otherwise store them raw: on shuffled floats the sign-and-exponent plane is where a brick
//! compresses, by its bytes' entropy rather than by matches, so a fast level with Huffman-coded
//! literals keeps nearly all of level 1's compression at several times its speed (see
//! [`crate::shuffle`]). Readers still decode through zarrs, and zarr-python reads the result
//! (the store's oracle test), which is what keeps this honest.

use std::cell::RefCell;

use crate::aligned::AlignedBuffer;
use crate::codec::{compress, zstd_error, BrickCodec, ShardElement};

/// A thread's encoder state: its zstd context (for one level at a time), a brick buffer (8-byte
/// aligned, so that it can hold any element type), a brick's shuffled bytes and the shard's
/// bytes (all grown, never shrunk).
struct Encoder {
    level: i32,
    context: zstd::zstd_safe::CCtx<'static>,
    brick: Vec<u64>,
    shuffled: Vec<u8>,
    out: AlignedBuffer,
}

thread_local! {
    static ENCODER: RefCell<Option<Encoder>> = const { RefCell::new(None) };
}

/// One shard being encoded: bricks are pushed in C order of the inner chunk grid, each
/// compressed into the shard's bytes as it comes.
pub struct ShardEncoder<'e, T> {
    /// A buffer for a brick made in place ([`ShardEncoder::push_with`]).
    brick: &'e mut Vec<u64>,
    brick_values: usize,
    sink: Sink<'e>,
    /// With [`ShardEncoder::keep_faces`]: the brick size, and each pushed brick's lower faces.
    faces: Option<(usize, Vec<T>)>,
}

/// Where pushed bricks go: the zstd context and the shard's bytes so far, with its index.
struct Sink<'e> {
    context: &'e mut zstd::zstd_safe::CCtx<'static>,
    /// Where a brick's bytes are shuffled, when they are.
    shuffled: Option<&'e mut Vec<u8>>,
    /// Whether the noise planes of shuffled bytes are stored raw ([`crate::planes`]; bytes
    /// that are not shuffled are one plane, compressed whole).
    split: bool,
    out: &'e mut AlignedBuffer,
    /// Each brick's compressed size bound (with its checksum).
    bound: usize,
    index: Vec<u8>,
    pos: usize,
    stored: usize,
}

/// Runs `f` with this thread's encoder set up for a shard of `chunks` bricks of `brick_values`
/// values each, encoded by `codec`.
pub fn with_shard_encoder<T: ShardElement, R, E: From<String>>(
    chunks: usize,
    brick_values: usize,
    codec: BrickCodec,
    f: impl FnOnce(&mut ShardEncoder<'_, T>) -> Result<R, E>,
) -> Result<R, E> {
    use zstd::zstd_safe::{CParameter, ParamSwitch};
    ENCODER.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().is_none_or(|e| e.level != codec.zstd_level) {
            let mut context = zstd::zstd_safe::CCtx::create();
            context
                .set_parameter(CParameter::CompressionLevel(codec.zstd_level))
                .map_err(|c| E::from(zstd_error("set the zstd level", c)))?;
            context
                .set_parameter(CParameter::LiteralCompressionMode(ParamSwitch::Enable))
                .map_err(|c| E::from(zstd_error("enable literal compression", c)))?;
            // No content checksum: each brick has its crc32c (and `crate::planes` writes frames
            // without one).
            context
                .set_parameter(CParameter::ChecksumFlag(false))
                .map_err(|c| E::from(zstd_error("turn off the zstd checksum", c)))?;
            *slot = Some(Encoder {
                level: codec.zstd_level,
                context,
                brick: Vec::new(),
                shuffled: Vec::new(),
                out: AlignedBuffer::default(),
            });
        }
        let Encoder {
            context,
            brick,
            shuffled,
            out,
            ..
        } = slot.as_mut().expect("just set");
        let brick_bytes = brick_values * std::mem::size_of::<T>();
        // With its checksum, and room for raw blocks' headers ([`crate::planes`]).
        let bound = zstd::zstd_safe::compress_bound(brick_bytes) + 4 + 64;
        out.reserve(chunks * bound + chunks * 16 + 4);
        brick.resize(brick_bytes.div_ceil(8), 0);
        let shuffle = codec.shuffle && std::mem::size_of::<T>() > 1;
        if shuffle {
            shuffled.resize(brick_bytes, 0);
        }
        f(&mut ShardEncoder {
            brick,
            brick_values,
            sink: Sink {
                context,
                shuffled: shuffle.then_some(shuffled),
                split: crate::planes::splits_planes(codec.zstd_level),
                out,
                bound,
                index: Vec::with_capacity(chunks * 16 + 4),
                pos: 0,
                stored: 0,
            },
            faces: None,
        })
    })
}

impl<T: ShardElement> ShardEncoder<'_, T> {
    /// Adds the next brick, `values` (brick³, C order): not stored when wholly the fill value.
    pub fn push(&mut self, values: &[T]) -> Result<(), String> {
        debug_assert_eq!(values.len(), self.brick_values);
        if let Some((b, faces)) = &mut self.faces {
            crate::faces::lower_faces(values, *b, faces);
        }
        self.sink.add(values)
    }

    /// From now on keeps each pushed brick's lower faces (of bricks of `b`³), for
    /// [`ShardEncoder::take_faces`].
    pub fn keep_faces(&mut self, b: usize) {
        debug_assert_eq!(b * b * b, self.brick_values);
        self.faces = Some((b, Vec::with_capacity(self.brick_values)));
    }

    /// The lower faces of the bricks pushed since [`ShardEncoder::keep_faces`], brick after
    /// brick ([`crate::faces::face_values`] each).
    pub fn take_faces(&mut self) -> Option<Vec<T>> {
        self.faces.take().map(|(_, f)| f)
    }

    /// Adds the next brick, made by `fill` in the encoder's own buffer.
    pub fn push_with<E: From<String>>(
        &mut self,
        fill: impl FnOnce(&mut [T]) -> Result<(), E>,
    ) -> Result<(), E> {
        // SAFETY: the buffer holds at least brick_values values of T (align ≤ 8, any bits
        // valid), and nothing else borrows it.
        let values: &mut [T] = unsafe {
            std::slice::from_raw_parts_mut(self.brick.as_mut_ptr().cast(), self.brick_values)
        };
        fill(values)?;
        if let Some((b, faces)) = &mut self.faces {
            crate::faces::lower_faces(values, *b, faces);
        }
        self.sink.add(values).map_err(E::from)
    }

    /// Ends the shard: hands the buffer holding it and its length to `write` (which may take
    /// the buffer, leaving another in its place), or returns `Ok(false)` without calling it
    /// when every brick was wholly the fill value.
    pub fn finish<E: From<String>>(
        &mut self,
        write: impl FnOnce(&mut AlignedBuffer, usize) -> Result<(), E>,
    ) -> Result<bool, E> {
        let sink = &mut self.sink;
        if sink.stored == 0 {
            return Ok(false);
        }
        let crc = crc32c::crc32c(&sink.index);
        sink.index.extend_from_slice(&crc.to_le_bytes());
        let len = sink.pos + sink.index.len();
        sink.out.bytes_mut()[sink.pos..len].copy_from_slice(&sink.index);
        write(sink.out, len)?;
        Ok(true)
    }
}

impl Sink<'_> {
    /// Compresses one brick after the last with its checksum, and records it in the index.
    fn add<T: ShardElement>(&mut self, values: &[T]) -> Result<(), String> {
        if T::all_fill(values) {
            self.index.extend_from_slice(&u64::MAX.to_le_bytes());
            self.index.extend_from_slice(&u64::MAX.to_le_bytes());
            return Ok(());
        }
        let (at, out) = (self.pos, self.out.bytes_mut());
        let dst = &mut out[at..at + self.bound - 4];
        let (bytes, planes) = match &mut self.shuffled {
            Some(shuffled) => {
                let shuffled = &mut shuffled[..std::mem::size_of_val(values)];
                let size = std::mem::size_of::<T>();
                crate::shuffle::shuffle(T::bytes(values), shuffled, size);
                (&shuffled[..], size)
            }
            None => (T::bytes(values), 1),
        };
        let n = if self.split {
            crate::planes::compress_planes(self.context, dst, bytes, planes)?
        } else {
            compress(self.context, dst, bytes)?
        };
        let crc = crc32c::crc32c(&out[at..at + n]);
        out[at + n..at + n + 4].copy_from_slice(&crc.to_le_bytes());
        self.index.extend_from_slice(&(at as u64).to_le_bytes());
        self.index
            .extend_from_slice(&((n + 4) as u64).to_le_bytes());
        self.pos = at + n + 4;
        self.stored += 1;
        Ok(())
    }
}
