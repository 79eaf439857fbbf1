//! Looking at a survey: slices of stored volumes through a colour map ([`slice`](mod@slice)), and the
//! raycaster over the brick store (CPU [`cpu`], GPU [`gpu`]), classifying with a transfer
//! function ([`tf`]) over amplitude, or over (amplitude, occlusion) with selection polygons,
//! skipping bricks the TF makes transparent (their min/max answered by a summed-area table),
//! and loading only the bricks its rays reach.
//!
//! A frame, in order: the [`scene`] (volumes, intensity range, spacing, brick min/max), the
//! [`camera`], the frame's setup ([`setup`]: the LOD cut of [`lod`], per level its step, tables
//! and visible bricks), then per pixel the march ([`raycast`], the CPU twin of
//! `shaders/raycast.wgsl`) over samples from [`reader`]; on a GPU the same march in WGSL over a
//! brick pool ([`pool`]) streamed as rays ask. [`ondemand`] computes occlusion for only the
//! bricks a picture's rays reach. [`options`] holds what is asked and what it cost.

pub mod camera;
pub mod cpu;
pub mod error;
pub mod gpu;
pub mod gpu_frame;
pub mod lod;
pub mod ondemand;
pub mod options;
pub mod outline;
pub mod pool;
pub mod raycast;
pub mod reader;
pub mod scene;
pub mod setup;
pub mod slice;
pub mod tf;
pub mod vector;

pub use camera::Frame;
pub use cpu::{bricks_reached, render_cpu};
pub use error::RenderError;
pub use gpu::GpuRenderer;
pub use gpu_frame::MAX_PLANES;
pub use options::{Camera, Image, OnDemandStats, RenderOptions, RenderStats};
pub use outline::draw_outline;
pub use raycast::{Mode, Plane};
pub use scene::{byte, spacing_of, write_png, BrickRanges, Scene};
pub use setup::{frame_level, occlusion_levels};
pub use tf::{Tables, TransferFunction};
pub use vector::V3;
