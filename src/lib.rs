//! seisocc: out-of-core inspection and occlusion-spectrum classification of 3D seismic surveys.
//!
//! The library holds every stage; the `seisocc` binary is a thin command line over it. Stages so
//! far:
//! - [`segy`]: SEG-Y reading, geometry and writing;
//! - [`attributes`]: envelope, instantaneous phase and frequency, sweetness of stored volumes;
//! - [`stats`]: amplitude statistics over every sample, in one parallel pass;
//! - [`synth`]: deterministic synthetic surveys written as SEG-Y;
//! - [`per_thread`]: per-thread accumulators for parallel folds;
//! - [`huge_pages`]: large buffers on transparent huge pages;
//! - [`info`]: the survey report behind `seisocc info`;
//! - [`store_info`]: the report behind `seisocc info STORE.zarr`;
//! - [`levels`]: a stored volume's LOD pyramid, brick statistics and histogram;
//! - [`ingest`]: SEG-Y into a brick store (the `bricks` crate), with LODs and statistics;
//! - [`region`]: subvolumes in survey units, resolved to voxel ranges;
//! - [`occlusion`]: the occlusion attribute (mappings, masks, algorithms, brick by brick, on
//!   the CPU or a GPU);
//! - [`spectrum`]: the occlusion spectrum, a 2D histogram of (intensity, occlusion);
//! - [`export`]: stored arrays out as OpenVDB, SEG-Y or RAW, for cross-checking in other tools;
//! - [`import_raw`]: a RAW volume into a store (the thesis's RAW path);
//! - [`render`]: slices through a colour map and the CPU raycaster with transfer functions.

pub mod adaptive;
pub mod attributes;
pub mod export;
pub mod huge_pages;
pub mod import_raw;
pub mod info;
pub mod ingest;
pub mod levels;
pub mod occlusion;
pub mod per_thread;
pub mod region;
pub mod render;
pub mod segy;
pub mod spectrum;
pub mod stats;
pub mod store_info;
pub mod synth;
