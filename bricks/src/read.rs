//! A volume's verified reads: a brick's encoded bytes found through its shard's index, checked
//! (crc32c) and decoded by the volume's codec chain, dequantised to f32; regions assembled from
//! bricks; a level as a [`BrickSource`] for halo reads.

use std::sync::Arc;

use ndarray::{s, Array3};
use zarrs::array::{Array, ArrayShardedReadableExt, ArrayShardedReadableExtCache};
use zarrs::storage::byte_range::ByteRange;

use crate::error::{BrickError, Result};
use crate::fs::UnsyncedFilesystem;
use crate::grid::{BrickGrid, BrickIndex};
use crate::halo::BrickSource;
use crate::quantise::{dequantise, Encoding};
use crate::versions::ShardIndexes;
use crate::volume::{Part, Volume};

thread_local! {
    // Per-thread buffers of a brick's decompressed and unshuffled bytes.
    static DECODED: std::cell::Cell<(Vec<u8>, Vec<u8>)> =
        const { std::cell::Cell::new((Vec::new(), Vec::new())) };
}

impl Volume {
    /// Whether brick `b` of `level` is stored (holds any valid voxel).
    pub fn is_stored(&self, level: usize, b: BrickIndex) -> Result<bool> {
        self.check_level(level)?;
        self.in_one_version((level, Part::Bricks), b, |cache, _| {
            self.stored_in((level, Part::Bricks), b, cache)
        })
    }

    /// The array and shard indexes of `part` of `level`.
    fn part(
        &self,
        level: usize,
        part: Part,
    ) -> Result<(&Array<UnsyncedFilesystem>, &ShardIndexes)> {
        match part {
            Part::Bricks => Ok((&self.arrays[level], &self.indexes[level])),
            Part::Faces => match &self.faces[level] {
                Some(a) => Ok((a, &self.face_indexes[level])),
                None => Err(BrickError::Request(format!(
                    "volume '{}' level {level} has no stored faces",
                    self.name
                ))),
            },
        }
    }

    /// Whether brick `b` is stored in `part`, by the shard index in `cache`.
    fn stored_in(
        &self,
        (level, part): (usize, Part),
        b: BrickIndex,
        cache: &ArrayShardedReadableExtCache,
    ) -> Result<bool> {
        let range = self
            .part(level, part)?
            .0
            .subchunk_byte_range(cache, &b.map(|i| i as u64))
            .map_err(|e| self.corrupt(level, b, e))?;
        // An empty brick inside a stored shard has the index entry (u64::MAX, u64::MAX).
        Ok(!matches!(
            range,
            None | Some(ByteRange::FromStart(u64::MAX, _))
        ))
    }

    /// `read` of brick `b` in `part` with its shard's index, all from one version of the
    /// shard's file (`versions.rs`).
    fn in_one_version<T>(
        &self,
        (level, part): (usize, Part),
        b: BrickIndex,
        read: impl Fn(&ArrayShardedReadableExtCache, u64) -> Result<T>,
    ) -> Result<T> {
        let shard = [b[0] as u64, b[1] as u64];
        let (array, indexes) = self.part(level, part)?;
        indexes.read(&self.path, array, shard, read, |p| {
            self.corrupt(level, b, p)
        })
    }

    /// Brick `b`'s encoded bytes in `part` as stored, `None` where not stored. The index's
    /// byte range is checked against the shard file's length before anything is read or
    /// allocated: an index whose checksum holds but whose range does not is corruption, not
    /// an allocation of whatever it says.
    pub(crate) fn encoded(
        &self,
        (level, part): (usize, Part),
        b: BrickIndex,
    ) -> Result<Option<Vec<u8>>> {
        self.check_level(level)?;
        let array = self.part(level, part)?.0;
        self.in_one_version((level, part), b, |cache, len| {
            if !self.stored_in((level, part), b, cache)? {
                return Ok(None);
            }
            let range = array
                .subchunk_byte_range(cache, &b.map(|i| i as u64))
                .map_err(|e| self.corrupt(level, b, e))?;
            if let Some(ByteRange::FromStart(offset, Some(n))) = range {
                if offset.checked_add(n).is_none_or(|end| end > len) {
                    return Err(self.corrupt(
                        level,
                        b,
                        format!(
                            "the shard index puts it at bytes {offset}+{n}, past the file's {len}"
                        ),
                    ));
                }
            }
            array
                .retrieve_encoded_subchunk(cache, &b.map(|i| i as u64))
                .map_err(|e| self.corrupt(level, b, e))
        })
    }

    /// Decodes brick `b`'s `encoded` bytes (`values` elements) to f32: the crc32c checked, the
    /// zstd frame decompressed and the bytes unshuffled in this thread's buffers (no zeroing or
    /// page faults per brick), dequantised where the volume is quantised: the codec chain the
    /// metadata declares (`codec.rs`), here rather than through zarrs' generic decoder, which
    /// `bench/run read` measures beside it.
    pub(crate) fn decode(
        &self,
        level: usize,
        b: BrickIndex,
        encoded: Vec<u8>,
        values: usize,
    ) -> Result<Vec<f32>> {
        let bad = |problem: String| self.corrupt(level, b, problem);
        let split = encoded.len().checked_sub(4).ok_or_else(|| {
            bad(format!(
                "{} bytes: shorter than its checksum",
                encoded.len()
            ))
        })?;
        let stored = u32::from_le_bytes(encoded[split..].try_into().expect("4 bytes"));
        let actual = crc32c::crc32c(&encoded[..split]);
        if stored != actual {
            return Err(bad(format!(
                "checksum failed: crc32c {actual:08x} where {stored:08x} is stored"
            )));
        }
        let element = self.encoding.element_size();
        let len = values * element;
        DECODED.with(|cell| {
            let mut buffers = cell.take();
            let (raw, plain) = &mut buffers;
            // Grown, never shrunk: a brick's worth stays allocated per thread.
            if raw.len() < len {
                raw.resize(len, 0);
                plain.resize(len, 0);
            }
            let result = (|| {
                let n = zstd::bulk::decompress_to_buffer(&encoded[..split], &mut raw[..len])
                    .map_err(|e| bad(format!("zstd: {e}")))?;
                if n != len {
                    return Err(bad(format!("{n} bytes decoded, {len} expected")));
                }
                let shuffled = self.codec.shuffle && element > 1;
                if matches!(self.encoding, Encoding::F32) && cfg!(target_endian = "little") {
                    // Unshuffled straight into the values.
                    let mut out = vec![0f32; values];
                    // SAFETY: any bits are an f32, and the slice is exactly `out`'s bytes.
                    let dst = unsafe {
                        std::slice::from_raw_parts_mut(out.as_mut_ptr().cast::<u8>(), len)
                    };
                    match shuffled {
                        true => crate::shuffle::unshuffle(&raw[..len], dst, 4),
                        false => dst.copy_from_slice(&raw[..len]),
                    }
                    return Ok(out);
                }
                let bytes: &[u8] = if shuffled {
                    crate::shuffle::unshuffle(&raw[..len], &mut plain[..len], element);
                    &plain[..len]
                } else {
                    &raw[..len]
                };
                Ok(match self.encoding {
                    Encoding::F32 => bytes
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                    Encoding::I16 { scale, offset } => bytes
                        .chunks_exact(2)
                        .map(|c| {
                            let q = i16::from_le_bytes([c[0], c[1]]);
                            dequantise(q as i64, i16::MIN as i64, scale, offset)
                        })
                        .collect(),
                    Encoding::I8 { scale, offset } => bytes
                        .iter()
                        .map(|&c| dequantise(c as i8 as i64, i8::MIN as i64, scale, offset))
                        .collect(),
                })
            })();
            cell.set(buffers);
            result
        })
    }

    /// Brick `b` of `level` (its extent's shape, values decoded), or `None` where not stored.
    /// A brick whose checksum fails is an error naming it.
    pub fn read_brick(&self, level: usize, b: BrickIndex) -> Result<Option<Array3<f32>>> {
        let grid = *self.check_level(level)?;
        let Some(encoded) = self.encoded((level, Part::Bricks), b)? else {
            return Ok(None);
        };
        let n = grid.brick;
        let full = self.decode(level, b, encoded, n * n * n)?;
        let full =
            Array3::from_shape_vec([n, n, n], full).map_err(|e| self.corrupt(level, b, e))?;
        let e = grid.extent(b);
        let shape = [e[0].1 - e[0].0, e[1].1 - e[1].0, e[2].1 - e[2].0];
        if shape == [n, n, n] {
            return Ok(Some(full));
        }
        Ok(Some(
            full.slice(s![..shape[0], ..shape[1], ..shape[2]])
                .to_owned(),
        ))
    }

    /// Brick `b` of `level` as stored, checked: the encoded bytes (the shuffled elements'
    /// zstd frame, or the plain elements' where the volume is not shuffled) with their crc32c
    /// verified and removed, and that checksum; `None` where not stored.
    pub fn read_encoded_brick(
        &self,
        level: usize,
        b: BrickIndex,
    ) -> Result<Option<(Vec<u8>, u32)>> {
        let Some(mut encoded) = self.encoded((level, Part::Bricks), b)? else {
            return Ok(None);
        };
        let split = encoded.len().checked_sub(4).ok_or_else(|| {
            self.corrupt(
                level,
                b,
                format!("{} bytes: shorter than its checksum", encoded.len()),
            )
        })?;
        let stored = u32::from_le_bytes(encoded[split..].try_into().expect("4 bytes"));
        let actual = crc32c::crc32c(&encoded[..split]);
        if stored != actual {
            return Err(self.corrupt(
                level,
                b,
                format!("crc32c {actual:08x} where {stored:08x} is stored"),
            ));
        }
        encoded.truncate(split);
        Ok(Some((encoded, stored)))
    }

    /// The voxels of `level` in `start .. start + shape` (which must lie in the level).
    pub fn read_region(
        &self,
        level: usize,
        start: [usize; 3],
        shape: [usize; 3],
    ) -> Result<Array3<f32>> {
        let grid = *self.check_level(level)?;
        if (0..3).any(|a| start[a] + shape[a] > grid.shape[a]) {
            return Err(BrickError::Request(format!(
                "region {start:?} + {shape:?} is outside level {level} of shape {:?}",
                grid.shape
            )));
        }
        let mut out = Array3::from_elem(shape, f32::NAN);
        let b = grid.brick;
        let first = start.map(|s| s / b);
        let last = [0, 1, 2].map(|a| (start[a] + shape[a]).saturating_sub(1) / b);
        for bi in first[0]..=last[0] {
            for bj in first[1]..=last[1] {
                for bk in first[2]..=last[2] {
                    if shape.contains(&0) {
                        continue;
                    }
                    let Some(brick) = self.read_brick(level, [bi, bj, bk])? else {
                        continue;
                    };
                    let o = [bi * b, bj * b, bk * b];
                    let lo = [0, 1, 2].map(|a| start[a].max(o[a]));
                    let hi = [0, 1, 2].map(|a| (start[a] + shape[a]).min(o[a] + brick.shape()[a]));
                    out.slice_mut(s![
                        lo[0] - start[0]..hi[0] - start[0],
                        lo[1] - start[1]..hi[1] - start[1],
                        lo[2] - start[2]..hi[2] - start[2]
                    ])
                    .assign(&brick.slice(s![
                        lo[0] - o[0]..hi[0] - o[0],
                        lo[1] - o[1]..hi[1] - o[1],
                        lo[2] - o[2]..hi[2] - o[2]
                    ]));
                }
            }
        }
        Ok(out)
    }

    /// Level `level` as a brick source.
    pub fn level(&self, level: usize) -> LevelSource<'_> {
        LevelSource {
            volume: self,
            level,
        }
    }
}

/// One level of a volume, as a [`BrickSource`].
pub struct LevelSource<'a> {
    volume: &'a Volume,
    level: usize,
}

impl BrickSource for LevelSource<'_> {
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> Result<Option<Arc<Array3<f32>>>> {
        debug_assert_eq!(*grid, self.volume.levels[self.level]);
        Ok(self.volume.read_brick(self.level, b)?.map(Arc::new))
    }
}
