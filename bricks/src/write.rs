//! A volume's write path: columns of bricks converted (quantised where the volume is) brick
//! after brick into a thread's buffer, encoded as one shard ([`crate::shard`]) and written
//! through the page cache, with `O_DIRECT`, or by the store's writer thread.

use std::cell::Cell;

use ndarray::{s, Array3, ArrayView3};
use zarrs::storage::{StoreKey, WritableStorageTraits};

use crate::aligned::AlignedBuffer;
use crate::codec::ShardElement;
use crate::error::{BrickError, Result};
use crate::quantise::{quantise_brick, Encoding, QuantisationError, Quantised};
use crate::shard::{with_shard_encoder, ShardEncoder};
use crate::volume::{queued_write_failed, Volume};

/// How a column's shard is written ([`Volume::write_column_stored`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardWrite {
    /// Through the page cache, before returning.
    Buffered,
    /// With `O_DIRECT` where the file system takes it, before returning.
    Direct,
    /// Handed to the store's writer thread (waited for by [`Volume::flush`]).
    Behind,
}

thread_local! {
    // Per-thread shard buffers: shards are tens of MB, and a fresh allocation each time costs
    // page faults and zeroing.
    static SCRATCH_F32: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
    static SCRATCH_I16: Cell<Vec<i16>> = const { Cell::new(Vec::new()) };
    static SCRATCH_I8: Cell<Vec<i8>> = const { Cell::new(Vec::new()) };
}

type Scratch<T> = std::thread::LocalKey<Cell<Vec<T>>>;

/// Runs `f` on this thread's buffer of `len` fill values.
fn with_scratch<T: ShardElement, R>(
    key: &'static Scratch<T>,
    len: usize,
    f: impl FnOnce(&mut [T]) -> R,
) -> R {
    let mut buf = key.take();
    buf.clear();
    buf.resize(len, T::FILL);
    let r = f(&mut buf);
    key.set(buf);
    r
}

impl Volume {
    /// Writes the column of bricks (ci, cj) of `level`: `data` holds the column's voxels (its
    /// extent: partial at the volume's edges; NaN = invalid). Bricks that hold no valid voxel
    /// are not stored. Rewriting a column replaces it.
    pub fn write_column(
        &self,
        level: usize,
        column: [usize; 2],
        data: ArrayView3<f32>,
    ) -> Result<()> {
        match self.encoding {
            Encoding::F32 => self.write_f32(level, column, data, ShardWrite::Buffered),
            Encoding::I16 { .. } | Encoding::I8 { .. } => {
                let mut stored = data.to_owned();
                self.write_column_stored(level, column, &mut stored, ShardWrite::Buffered)
                    .map(|_| ())
            }
        }
    }

    /// An f32 volume's column, written as `how` says.
    fn write_f32(
        &self,
        level: usize,
        column: [usize; 2],
        data: ArrayView3<f32>,
        how: ShardWrite,
    ) -> Result<()> {
        let b = self.check_column(level, column, data.shape())?;
        let (ny, nz) = (data.shape()[1], data.shape()[2]);
        // The canonical NaN for every invalid voxel: the fill value is compared bit for bit.
        let canonical = |v: f32| if v.is_nan() { f32::NAN } else { v };
        // A column in standard layout (the pyramid's) is read as a slice: an ndarray view and
        // its iterator for each segment cost more than the copy.
        let all = data.as_slice();
        self.write_converted(
            &SCRATCH_F32,
            (level, column, how),
            data.shape(),
            |[x, y]: [usize; 2], z: usize, dst: &mut [f32]| match all {
                Some(all) => {
                    let row = &all[(x * ny + y) * nz + z * b..][..dst.len()];
                    for (d, &v) in dst.iter_mut().zip(row) {
                        *d = canonical(v);
                    }
                }
                None => {
                    for (d, &v) in dst.iter_mut().zip(data.slice(s![x, y, z * b..])) {
                        *d = canonical(v);
                    }
                }
            },
        )
    }

    /// Checks that a column of `level` at `column` has `shape` (partial at the volume's
    /// edges); returns the level's brick size.
    fn check_column(&self, level: usize, column: [usize; 2], shape: &[usize]) -> Result<usize> {
        let grid = *self.check_level(level)?;
        let e = grid.extent([column[0], column[1], 0]);
        let want = [e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]];
        if shape != want {
            return Err(BrickError::Request(format!(
                "column {column:?} of level {level} is {want:?}, got {shape:?}"
            )));
        }
        Ok(grid.brick)
    }

    /// [`Volume::write_column`] from an owned column, each of whose values is replaced by the
    /// value it is stored as ([`Encoding::round_trip`]'s) in the same pass, so that a caller can
    /// go on (halve it, take statistics) with what reads back. Returns the quantisation error
    /// (nothing for f32). `how`: through the page cache, with `O_DIRECT`, or by the store's
    /// writer thread (see [`Volume::write_shard`]).
    pub fn write_column_stored(
        &self,
        level: usize,
        column: [usize; 2],
        data: &mut Array3<f32>,
        how: ShardWrite,
    ) -> Result<QuantisationError> {
        let mut error = QuantisationError::default();
        match self.encoding {
            Encoding::F32 => self.write_f32(level, column, data.view(), how)?,
            Encoding::I16 { scale, offset } => self.write_quantised(
                (&SCRATCH_I16, level, column, how),
                data,
                (scale, offset),
                &mut error,
            )?,
            Encoding::I8 { scale, offset } => self.write_quantised(
                (&SCRATCH_I8, level, column, how),
                data,
                (scale, offset),
                &mut error,
            )?,
        }
        Ok(error)
    }

    fn write_quantised<T: Quantised>(
        &self,
        (scratch, level, column, how): (&'static Scratch<T>, usize, [usize; 2], ShardWrite),
        data: &mut Array3<f32>,
        scale_offset: (f64, f64),
        error: &mut QuantisationError,
    ) -> Result<()> {
        let b = self.check_column(level, column, data.shape())?;
        if !data.is_standard_layout() {
            *data = data.as_standard_layout().to_owned();
        }
        let shape = [data.shape()[0], data.shape()[1], data.shape()[2]];
        let Some(values) = data.as_slice_mut() else {
            unreachable!("a column in standard layout is one slice")
        };
        self.write_converted(
            scratch,
            (level, column, how),
            &shape,
            |[x, y]: [usize; 2], z: usize, codes: &mut [T]| {
                let start = (x * shape[1] + y) * shape[2] + z * b;
                quantise_brick(
                    &mut values[start..][..codes.len()],
                    codes,
                    scale_offset,
                    error,
                );
            },
        )
    }

    /// [`Volume::write_column`]'s shard, of a column of `shape`, converted into this thread's
    /// buffer `scratch` brick after brick (each brick³ in C order, the fill value around the
    /// data) by `convert([x, y], z, dst)`, which fills trace (x, y)'s part of brick z (`dst`:
    /// brick values from its first sample), then encoded and written.
    fn write_converted<T: ShardElement>(
        &self,
        scratch: &'static Scratch<T>,
        (level, column, how): (usize, [usize; 2], ShardWrite),
        shape: &[usize],
        mut convert: impl FnMut([usize; 2], usize, &mut [T]),
    ) -> Result<()> {
        let b = self.levels[level].brick;
        let chunks = self.levels[level].shape[2].div_ceil(b);
        let n3 = b * b * b;
        with_scratch(scratch, n3 * chunks, |buf| {
            for x in 0..shape[0] {
                for y in 0..shape[1] {
                    for z in 0..shape[2].div_ceil(b) {
                        let len = b.min(shape[2] - z * b);
                        convert([x, y], z, &mut buf[z * n3 + (x * b + y) * b..][..len]);
                    }
                }
            }
            self.store_bricks::<T>(level, column, (chunks, b), how, |w| {
                buf.chunks_exact(n3).try_for_each(|brick| w.push(brick))
            })
        })
    }

    /// Encodes and writes one column's shard, its bricks pushed by `push`, as `how` says; a
    /// shard with no stored brick is removed rather than written. Where the level has faces
    /// ([`crate::faces`]), the bricks' lower faces are written beside it (a few percent of the
    /// shard's bytes).
    fn store_bricks<T: ShardElement>(
        &self,
        level: usize,
        column: [usize; 2],
        (chunks, b): (usize, usize),
        how: ShardWrite,
        push: impl FnOnce(&mut ShardEncoder<'_, T>) -> std::result::Result<(), String>,
    ) -> Result<()> {
        let index = [column[0] as u64, column[1] as u64, 0];
        let key = self.arrays[level].chunk_key(&index);
        let failed = |e: String| {
            let what = format!("{}/{level} column {column:?}", self.name);
            BrickError::Io(crate::error::FileError::write(&self.path, what, e))
        };
        // The shard in `buffer`'s first `len` bytes, written to `key` as `how` says.
        let write = |key: &StoreKey, buffer: &mut AlignedBuffer, len: usize| {
            let done = match how {
                ShardWrite::Buffered => self.storage.write_value(key, &buffer.bytes()[..len]),
                ShardWrite::Direct => self.storage.write_aligned(key, buffer, len),
                ShardWrite::Behind => {
                    let full = std::mem::replace(buffer, crate::aligned::spare_buffer());
                    self.storage.write_later(key, full, len)
                }
            };
            done.map_err(|e| e.to_string())
        };
        let keep = self.faces[level].is_some();
        let (written, faces) = with_shard_encoder(chunks, b * b * b, self.codec, |w| {
            if keep {
                w.keep_faces(b);
            }
            push(w)?;
            let written = w.finish(|buffer, len| write(&key, buffer, len))?;
            Ok::<_, String>((written, w.take_faces()))
        })
        .map_err(failed)?;
        if !written {
            self.storage
                .erase(&key)
                .map_err(|e| failed(e.to_string()))?;
        }
        if let (Some(array), Some(faces)) = (&self.faces[level], faces) {
            let key = array.chunk_key(&index);
            let face = crate::faces::face_values(b);
            let written = with_shard_encoder(chunks, face, self.codec, |w| {
                faces.chunks_exact(face).try_for_each(|f| w.push(f))?;
                // Through the page cache whatever `how` says: a shard's buffer handed to the
                // writer thread would be replaced by a fresh one, grown (and faulted in) for
                // these few bytes.
                w.finish(|buffer, len| {
                    self.storage
                        .write_value(&key, &buffer.bytes()[..len])
                        .map_err(|e| e.to_string())
                })
            })
            .map_err(failed)?;
            if !written {
                self.storage
                    .erase(&key)
                    .map_err(|e| failed(e.to_string()))?;
            }
        }
        Ok(())
    }

    /// Writes column (ci, cj) from f32 values already brick after brick (`bricks`: the
    /// column's bricks down the samples, each brick³ in C order, the canonical NaN outside the
    /// volume and where invalid), in any encoding. In a quantised volume each value is replaced
    /// by the value it is stored as ([`Encoding::round_trip`]'s), and the quantisation error is
    /// returned (nothing for f32). `visit(z, brick)` then sees brick z's values as stored while
    /// they are in cache, so that a caller can take statistics or halve them without another
    /// pass over the column.
    ///
    /// `how`: with [`ShardWrite::Behind`] the shard is handed to the store's writer thread
    /// rather than written before this returns, so that the caller goes on while the disk
    /// writes (up to three shards wait in memory): reads of the store wait for it,
    /// [`Volume::flush`] waits for it and reports its error, and so do
    /// [`crate::store::Store::mark_complete`] and [`crate::store::Store::sync_volume`]. With [`ShardWrite::Direct`] the caller writes it (`O_DIRECT`
    /// where the file system takes it) and nothing waits, for callers whose memory budget is
    /// tight.
    pub fn write_shard(
        &self,
        (level, column): (usize, [usize; 2]),
        bricks: &mut [f32],
        how: ShardWrite,
        mut visit: impl FnMut(usize, &[f32]),
    ) -> Result<QuantisationError> {
        let grid = *self.check_level(level)?;
        let b = grid.brick;
        let n3 = b * b * b;
        let chunks = grid.shape[2].div_ceil(b);
        if bricks.len() != n3 * chunks {
            return Err(BrickError::Request(format!(
                "write_shard needs {} values, got {}",
                n3 * chunks,
                bricks.len()
            )));
        }
        let mut error = QuantisationError::default();
        match self.encoding {
            Encoding::F32 => self.store_bricks::<f32>(level, column, (chunks, b), how, |w| {
                bricks
                    .chunks_exact(n3)
                    .enumerate()
                    .try_for_each(|(z, brick)| {
                        visit(z, brick);
                        w.push(brick)
                    })
            })?,
            Encoding::I16 { scale, offset } => self.store_quantised::<i16>(
                (level, column, chunks, how),
                bricks.chunks_exact_mut(n3).enumerate(),
                (scale, offset),
                (visit, &mut error),
            )?,
            Encoding::I8 { scale, offset } => self.store_quantised::<i8>(
                (level, column, chunks, how),
                bricks.chunks_exact_mut(n3).enumerate(),
                (scale, offset),
                (visit, &mut error),
            )?,
        }
        Ok(error)
    }

    /// [`Volume::write_shard`] for a quantised volume: each f32 brick is quantised into the
    /// stored type, replaced by the values it reads back as, and visited.
    fn store_quantised<'a, T: Quantised>(
        &self,
        (level, column, chunks, how): (usize, [usize; 2], usize, ShardWrite),
        bricks: impl Iterator<Item = (usize, &'a mut [f32])>,
        scale_offset: (f64, f64),
        (mut visit, error): (impl FnMut(usize, &[f32]), &mut QuantisationError),
    ) -> Result<()> {
        let b = self.levels[level].brick;
        self.store_bricks::<T>(level, column, (chunks, b), how, |w| {
            for (z, brick) in bricks {
                w.push_with(|codes: &mut [T]| {
                    quantise_brick(brick, codes, scale_offset, error);
                    Ok::<(), String>(())
                })?;
                visit(z, brick);
            }
            Ok(())
        })
    }

    /// Runs `job` on the store's writer thread once every shard queued before it is written
    /// (so that a record of progress never runs ahead of the data); its error is reported by
    /// [`Volume::flush`] like a write's.
    pub fn after_writes(
        &self,
        job: impl FnOnce() -> std::result::Result<(), String> + Send + 'static,
    ) {
        self.storage.after_writes(job)
    }

    /// Syncs the files of `columns` ((level, column): each one's shard and faces, those
    /// written) and their folders to disk, after the queued writes: what a task of a plan
    /// does before it records its columns done, without syncing the rest of the store.
    pub fn sync_columns(&self, columns: &[(usize, [usize; 2])]) -> Result<()> {
        self.flush()?;
        let mut folders = std::collections::BTreeSet::new();
        for &(level, c) in columns {
            let index = [c[0] as u64, c[1] as u64, 0];
            let faces = self.faces[level].as_ref().map(|a| a.chunk_key(&index));
            for key in std::iter::once(self.arrays[level].chunk_key(&index)).chain(faces) {
                let file = self.path.join(key.as_str());
                // A column of empty bricks has no shard.
                if file.exists() {
                    crate::durable::sync_file(&file)?;
                }
                if let Some(folder) = file.parent() {
                    folders.insert(folder.to_path_buf());
                }
            }
        }
        folders
            .iter()
            .filter(|f| f.exists())
            .try_for_each(|f| crate::durable::sync_file(f))
    }

    /// Waits until every write this volume's store has queued is done; returns the first
    /// error among them.
    pub fn flush(&self) -> Result<()> {
        self.storage
            .wait()
            .map_err(|e| queued_write_failed(&self.path, e))
    }
}
