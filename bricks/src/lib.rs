//! bricks: chunked 3D volumes on disk, read and written brick by brick. Knows nothing of SEG-Y.
//!
//! The format, from the outside in:
//! - [`store`]: the Zarr v3 hierarchy (zarrs): groups, attributes, the store's state, the
//!   level arrays' metadata; [`plain`]: plain arrays beside the volumes (statistics, masks);
//! - [`volume`]: one volume's levels; [`write`](mod@write): its write path (columns into shards);
//!   [`read`]: its verified reads (crc32c, decode, dequantise), each from one version of its
//!   shard (`versions.rs`);
//! - [`codec`]: the bricks' codec chain (bytes, shuffle, zstd, crc32c) and chunk keys;
//!   [`shard`]: encoding a column's shard; [`shuffle`]: the byte shuffle; [`planes`]: zstd
//!   frames whose noise planes are stored raw; [`quantise`]: the stored encodings (f32, i16,
//!   i8), the quantiser and its error;
//! - [`fs`]: the file system under the store (atomic, unsynced whole-value writes);
//!   [`writer`]: the writer thread those writes queue on; [`aligned`]: page-aligned buffers;
//!   [`durable`]: syncing files and trees, and files staged under a temporary name;
//!   [`lock`]: one writer per volume; [`seal`]: the checksum in every metadata document;
//!
//! and what works on bricks:
//! - [`grid`]: how a volume is cut into bricks, level by level (the LOD pyramid's shapes);
//! - [`halo`]: a brick with a halo of radius r, assembled from neighbours, with boundary modes;
//! - [`cache`]: a thread-safe LRU brick cache with a byte budget and I/O counters;
//! - [`lod`]: halving for the LOD pyramid, per-brick statistics;
//! - [`error`]: the typed errors.

pub mod aligned;
pub mod cache;
pub mod codec;
pub mod durable;
pub mod error;
pub mod faces;
pub mod fs;
pub mod grid;
pub mod halo;
pub mod lock;
pub mod lod;
pub mod origin;
pub mod plain;
pub mod planes;
pub mod quantise;
pub mod read;
pub mod seal;
pub mod shard;
pub mod shuffle;
pub mod store;
pub(crate) mod versions;
pub mod volume;
pub mod write;
pub mod writer;

pub use cache::{BrickCache, CacheStats, CachedSource};
pub use codec::{BrickCodec, DEFAULT_ZSTD_LEVEL, ZSTD_LEVELS};
pub use error::{BrickError, FileError, Result};
pub use grid::{BrickGrid, BrickIndex};
pub use halo::{brick_with_halo, window, Boundary, BrickSource, HaloBrick};
pub use lock::WriteLock;
pub use lod::{halve, halve_brick, halve_brick_known, BrickStats};
pub use plain::{PlainArray, PlainSpec};
pub use quantise::{Encoding, QuantisationError};
pub use read::LevelSource;
pub use store::{Store, VolumeSpec};
pub use volume::Volume;
pub use write::ShardWrite;
