//! Plain arrays: unsharded Zarr arrays beside the volumes (statistics, histograms, masks, trace
//! headers), zstd and crc32c, written whole or chunk by chunk, and read whole or by region.
//! Reads decode whole chunks, so that every chunk's checksum is verified: zarrs reads a subset
//! smaller than a chunk (any read of an edge chunk) through partial decoders that skip it.

use std::path::PathBuf;
use std::sync::Arc;

use serde_json::{Map, Value};
use zarrs::array::builder::ArrayBuilderFillValue;
use zarrs::array::codec::{Crc32cCodec, ZstdCodec};
use zarrs::array::{data_type, Array, ArrayBuilder, DataType, Element, ElementOwned};
use zarrs::group::GroupBuilder;

use crate::codec::CHUNK_KEY_SEPARATOR;
use crate::error::{BrickError, FileError, Result};
use crate::fs::UnsyncedFilesystem;
use crate::store::Store;

/// A plain array to create: its node path, shape, chunk shape, dimension names, attributes.
pub struct PlainSpec<'a> {
    pub path: &'a str,
    pub shape: &'a [usize],
    pub chunks: &'a [usize],
    pub dims: &'a [&'a str],
    pub attrs: Map<String, Value>,
}

/// Element types of plain arrays.
pub trait PlainElement: Element + Copy + Into<ArrayBuilderFillValue> {
    fn data_type() -> DataType;
}

macro_rules! plain {
    ($($t:ty => $d:ident),*) => {$(
        impl PlainElement for $t {
            fn data_type() -> DataType {
                data_type::$d()
            }
        }
    )*};
}
plain!(f64 => float64, f32 => float32, u64 => uint64, u8 => uint8, i32 => int32);

/// The zstd level of plain arrays. The trace headers are most of their bytes (240 a trace,
/// mostly zeros and slowly changing fields); level 1 stores them about as small as level 3
/// without its double-fast match search (bench/RESULTS.md, ingest).
const PLAIN_ZSTD_LEVEL: i32 = 1;

impl Store {
    /// Creates a plain (unsharded) array with zstd and crc32c, creating any missing parent
    /// groups, and returns it to be written whole or chunk by chunk.
    pub fn create_plain<T: PlainElement>(
        &self,
        spec: &PlainSpec<'_>,
        fill: T,
    ) -> Result<PlainArray> {
        self.ensure_parent_groups(spec.path)?;
        let mut builder = ArrayBuilder::new(
            spec.shape.iter().map(|&n| n as u64).collect::<Vec<_>>(),
            spec.chunks
                .iter()
                .map(|&n| n.max(1) as u64)
                .collect::<Vec<_>>(),
            T::data_type(),
            fill,
        );
        builder
            .bytes_to_bytes_codecs(vec![
                Arc::new(ZstdCodec::new(PLAIN_ZSTD_LEVEL, false)),
                Arc::new(Crc32cCodec::new()),
            ])
            .chunk_key_encoding_default_separator(CHUNK_KEY_SEPARATOR)
            .dimension_names(Some(spec.dims.to_vec()))
            .attributes(spec.attrs.clone());
        let array = builder
            .build(self.zarr.clone(), spec.path)
            .map_err(|e| self.fail("", e))?;
        array
            .store_metadata()
            .map_err(|e| FileError::write(&self.path, spec.path, e))?;
        Ok(PlainArray {
            path: self.path.clone(),
            array,
        })
    }

    /// Writes a whole plain array (statistics, histograms, masks).
    pub fn write_plain<T: PlainElement>(
        &self,
        spec: &PlainSpec<'_>,
        data: Vec<T>,
        fill: T,
    ) -> Result<()> {
        let a = self.create_plain(spec, fill)?;
        a.array
            .store_array_subset(&a.array.subset_all(), data)
            .map_err(|e| FileError::write(&self.path, spec.path, e).into())
    }

    /// Creates the groups above `path` that do not exist yet.
    fn ensure_parent_groups(&self, path: &str) -> Result<()> {
        let parts: Vec<&str> = path.trim_matches('/').split('/').collect();
        for n in 1..parts.len() {
            let group = format!("/{}", parts[..n].join("/"));
            if !self.exists(&group) {
                GroupBuilder::new()
                    .build(self.zarr.clone(), &group)
                    .map_err(|e| self.fail("", e))?
                    .store_metadata()
                    .map_err(|e| FileError::write(&self.path, &group, e))?;
            }
        }
        Ok(())
    }

    /// Reads a plain array: (shape, values in C order, attributes).
    pub fn read_plain<T: ElementOwned + Default>(
        &self,
        path: &str,
    ) -> Result<(Vec<usize>, Vec<T>, Map<String, Value>)> {
        let array = Array::open(self.zarr.clone(), path).map_err(|e| self.fail(path, e))?;
        let shape = array.shape().to_vec();
        let data: Vec<T> = verified_region(&array, &vec![0; shape.len()], &shape)
            .map_err(|e| self.fail(path, e))?;
        let mut attrs = array.attributes().clone();
        crate::seal::strip(&mut attrs);
        Ok((shape.iter().map(|&n| n as usize).collect(), data, attrs))
    }

    /// Decodes every chunk of plain array `path`, whatever its element type, so that each
    /// chunk's checksum is verified; returns the number of chunks.
    pub fn verify_plain(&self, path: &str) -> Result<u64> {
        let array = Array::open(self.zarr.clone(), path).map_err(|e| self.fail(path, e))?;
        let grid = array.chunk_grid_shape().to_vec();
        let total: u64 = grid.iter().product();
        let mut index = vec![0u64; grid.len()];
        for n in 0..total {
            // Chunk n of the grid, the last axis fastest.
            let mut rest = n;
            for a in (0..grid.len()).rev() {
                index[a] = rest % grid[a];
                rest /= grid[a];
            }
            array
                .retrieve_chunk::<zarrs::array::ArrayBytes<'static>>(&index)
                .map_err(|e| self.fail(&format!("{path}, chunk {index:?}"), e))?;
        }
        Ok(total)
    }

    /// Reads `start .. start + shape` of a plain array, in C order.
    pub fn read_plain_region<T: ElementOwned + Default>(
        &self,
        path: &str,
        start: &[usize],
        shape: &[usize],
    ) -> Result<Vec<T>> {
        let array = Array::open(self.zarr.clone(), path).map_err(|e| self.fail(path, e))?;
        let start: Vec<u64> = start.iter().map(|&n| n as u64).collect();
        let shape: Vec<u64> = shape.iter().map(|&n| n as u64).collect();
        let inside = start.len() == array.shape().len()
            && shape.len() == start.len()
            && (0..start.len()).all(|a| {
                start[a]
                    .checked_add(shape[a])
                    .is_some_and(|end| end <= array.shape()[a])
            });
        if !inside {
            return Err(self.err(format!(
                "{path}: region {start:?} + {shape:?} is not inside its shape {:?}",
                array.shape()
            )));
        }
        verified_region(&array, &start, &shape).map_err(|e| self.fail(path, e))
    }
}

/// `start .. start + shape` of `array` (inside it), in C order, from its chunks each decoded
/// whole (which verifies its checksum), the part inside the region copied out row by row.
fn verified_region<T: ElementOwned + Clone + Default>(
    array: &Array<UnsyncedFilesystem>,
    start: &[u64],
    shape: &[u64],
) -> std::result::Result<Vec<T>, zarrs::array::ArrayError> {
    let d = shape.len();
    let total: u64 = shape.iter().product();
    let mut out = vec![T::default(); total as usize];
    if total == 0 {
        return Ok(out);
    }
    let chunk: Vec<u64> = array
        .chunk_shape(&vec![0; d])?
        .iter()
        .map(|n| n.get())
        .collect();
    let first: Vec<u64> = (0..d).map(|a| start[a] / chunk[a]).collect();
    let last: Vec<u64> = (0..d)
        .map(|a| (start[a] + shape[a] - 1) / chunk[a])
        .collect();
    let mut index = first.clone();
    loop {
        let values: Vec<T> = array.retrieve_chunk(&index)?;
        // The part of this chunk inside the region, in array coordinates.
        let lo: Vec<u64> = (0..d)
            .map(|a| (index[a] * chunk[a]).max(start[a]))
            .collect();
        let hi: Vec<u64> = (0..d)
            .map(|a| ((index[a] + 1) * chunk[a]).min(start[a] + shape[a]))
            .collect();
        let run = (hi[d - 1] - lo[d - 1]) as usize;
        let rows: u64 = (0..d - 1).map(|a| hi[a] - lo[a]).product();
        for r in 0..rows {
            // Row r's coordinates on every axis but the last (mixed radix), then its offsets
            // in the chunk and in the region.
            let mut at = lo.clone();
            let mut rest = r;
            for a in (0..d - 1).rev() {
                at[a] = lo[a] + rest % (hi[a] - lo[a]);
                rest /= hi[a] - lo[a];
            }
            let (mut from, mut to) = (0u64, 0u64);
            for a in 0..d {
                from = from * chunk[a] + (at[a] - index[a] * chunk[a]);
                to = to * shape[a] + (at[a] - start[a]);
            }
            let (from, to) = (from as usize, to as usize);
            out[to..to + run].clone_from_slice(&values[from..from + run]);
        }
        // The next chunk, odometer-wise.
        let mut a = d;
        loop {
            if a == 0 {
                return Ok(out);
            }
            a -= 1;
            index[a] += 1;
            if index[a] <= last[a] {
                break;
            }
            index[a] = first[a];
        }
    }
}

/// A plain array written chunk by chunk.
pub struct PlainArray {
    path: PathBuf,
    array: Array<UnsyncedFilesystem>,
}

impl PlainArray {
    /// Syncs chunk `index`'s file to disk, where it was written (a chunk of fill values is
    /// not stored).
    pub fn sync_chunk(&self, index: &[u64]) -> Result<()> {
        let file = self.path.join(self.array.chunk_key(index).as_str());
        match file.exists() {
            true => crate::durable::sync_file(&file),
            false => Ok(()),
        }
    }

    /// Writes chunk `index` (a whole chunk's elements in C order; edge chunks padded).
    pub fn store_chunk<T: Element>(&self, index: &[u64], data: Vec<T>) -> Result<()> {
        self.array.store_chunk(index, data).map_err(|e| {
            let what = format!("{} chunk {index:?}", self.array.path());
            BrickError::Io(FileError::write(&self.path, what, e))
        })
    }
}
