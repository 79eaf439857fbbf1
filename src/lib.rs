//! seisocc: out-of-core inspection and occlusion-spectrum classification of 3D seismic surveys.
//!
//! The library holds every stage; the `seisocc` binary (`src/cli/`) is a thin command line over
//! it. The stages, in the order data flows through them, each reading and writing the brick
//! store (the `bricks` crate) and meeting the others only through their roots:
//! - [`synth`]: seeded synthetic surveys, written as SEG-Y (the demo's and the tests' input);
//! - [`segy`]: SEG-Y reading, geometry, the survey report (`seisocc info`), writing;
//! - [`ingest`]: SEG-Y (or RAW) into a brick store with levels and statistics;
//! - [`store`]: what seisocc keeps in a store beside the bricks: array names, levels and
//!   statistics, regions in survey units, the store report;
//! - [`occlusion`]: the occlusion attribute, brick by brick, on the CPU or a GPU;
//! - [`attributes`]: envelope, instantaneous phase and frequency, sweetness;
//! - [`adaptive`]: the adaptive choice of the visibility mapping (local histograms, k-means);
//! - [`spectrum`]: the occlusion spectrum, a 2D histogram of (intensity, occlusion);
//! - [`render`]: slices and the raycaster (CPU and GPU) with 2D transfer functions;
//! - [`export`]: stored arrays out as OpenVDB, SEG-Y or RAW, for cross-checking in other tools;
//! - [`serve`]: the HTTP server and browser page that stream a store's slices, bricks and
//!   statistics for inspection (`seisocc serve`).
//!
//! Shared by the stages:
//! - [`gpu`]: the one GPU context (adapter, limits, `--vram` budget, shaders, readback);
//! - [`util`]: statistics accumulators, per-thread folds, huge pages, colour maps, PNG files.

pub mod adaptive;
pub mod attributes;
pub mod export;
pub mod ingest;
pub mod occlusion;
pub mod render;
pub mod segy;
pub mod serve;
pub mod spectrum;
pub mod store;
pub mod synth;

pub mod gpu;
pub mod util;
