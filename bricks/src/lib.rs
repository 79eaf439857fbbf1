//! bricks: chunked 3D volumes on disk, read and written brick by brick. Knows nothing of SEG-Y.
//!
//! - [`grid`]: how a volume is cut into bricks, level by level (the LOD pyramid's shapes);
//! - [`halo`]: a brick with a halo of radius r, assembled from neighbours, with boundary modes;
//! - [`store`]: the Zarr v3 store (zarrs): volumes of sharded brick columns, plain arrays;
//! - [`quantise`]: the stored encodings (f32, i16, i8), the quantiser and its error;
//! - [`lod`]: halving for the LOD pyramid, per-brick statistics;
//! - [`cache`]: a thread-safe LRU brick cache with a byte budget and I/O counters;
//! - [`fs`]: the file system under the store (atomic, unsynced whole-value writes);
//! - [`shard`]: encoding a column's shard (zstd bricks, crc32c, the shard index) for writing;
//! - [`shuffle`]: the byte shuffle before zstd (`numcodecs.shuffle`);
//! - [`writer`]: the writer thread that writes shards with `O_DIRECT`, and the queue each store
//!   waits on;
//! - [`error`]: the typed errors.

pub mod cache;
pub mod error;
pub mod fs;
pub mod grid;
pub mod halo;
pub mod lod;
pub mod planes;
pub mod quantise;
pub mod shard;
pub mod shuffle;
pub mod store;
pub mod writer;

pub use cache::{BrickCache, CacheStats, CachedSource};
pub use error::{BrickError, Result};
pub use grid::{BrickGrid, BrickIndex};
pub use halo::{brick_with_halo, window, Boundary, BrickSource, HaloBrick};
pub use lod::{halve, halve_brick, halve_brick_known, BrickStats};
pub use quantise::QuantisationError;
pub use shard::{BrickCodec, DEFAULT_ZSTD_LEVEL, ZSTD_LEVELS};
pub use store::{
    Encoding, LevelSource, PlainArray, PlainSpec, ShardWrite, Store, Volume, VolumeSpec,
};
