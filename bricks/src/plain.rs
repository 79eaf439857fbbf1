//! Plain arrays: unsharded Zarr arrays beside the volumes (statistics, histograms, masks, trace
//! headers), zstd and crc32c, written whole or chunk by chunk, and read whole or by region.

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
    pub fn read_plain<T: ElementOwned>(
        &self,
        path: &str,
    ) -> Result<(Vec<usize>, Vec<T>, Map<String, Value>)> {
        let array = Array::open(self.zarr.clone(), path).map_err(|e| self.fail(path, e))?;
        let data: Vec<T> = array
            .retrieve_array_subset(&array.subset_all())
            .map_err(|e| self.fail(path, e))?;
        Ok((
            array.shape().iter().map(|&n| n as usize).collect(),
            data,
            array.attributes().clone(),
        ))
    }

    /// Reads `start .. start + shape` of a plain array, in C order.
    pub fn read_plain_region<T: ElementOwned>(
        &self,
        path: &str,
        start: &[usize],
        shape: &[usize],
    ) -> Result<Vec<T>> {
        let array = Array::open(self.zarr.clone(), path).map_err(|e| self.fail(path, e))?;
        let subset = zarrs::array::ArraySubset::new_with_start_shape(
            start.iter().map(|&n| n as u64).collect(),
            shape.iter().map(|&n| n as u64).collect(),
        )
        .map_err(|e| self.fail(path, e))?;
        array
            .retrieve_array_subset(&subset)
            .map_err(|e| self.fail(path, e))
    }
}

/// A plain array written chunk by chunk.
pub struct PlainArray {
    path: PathBuf,
    array: Array<UnsyncedFilesystem>,
}

impl PlainArray {
    /// Writes chunk `index` (a whole chunk's elements in C order; edge chunks padded).
    pub fn store_chunk<T: Element>(&self, index: &[u64], data: Vec<T>) -> Result<()> {
        self.array.store_chunk(index, data).map_err(|e| {
            let what = format!("{} chunk {index:?}", self.array.path());
            BrickError::Io(FileError::write(&self.path, what, e))
        })
    }
}
