//! The occlusion attribute (Correa & Ma 2009; the thesis, ch. 1.2, 5, 6.2):
//! `O(x) = Σ_y w(y−x)·M(S(y)) / Σ_y w(y−x)` over a mask, M a visibility mapping of the
//! normalised intensity S.
//!
//! The files, in the order a computation passes them:
//! - [`params`]: what defines a volume (mapping, mask, boundary, kernel) and which kernel
//!   `auto` stands for; [`mapping`]: normalisation and visibility mappings; [`mask`]: masks;
//! - [`prepare`]: the tile, and the fields kernels sum (fixed-point visibility, validity);
//! - the kernels: [`box_sweep`] (boxes, one cache-friendly O(1) sweep: the default),
//!   [`separable`] (three 1D passes: Gaussians, distance weights), [`ellipsoid`] (ellipsoids
//!   and spheres by column prefix sums), [`occlusion_cached`] (the thesis's cached sweep, twin
//!   of `shaders/occlusion_cached.wgsl`), [`occlusion_box`] (running sums axis by axis, twin of
//!   `shaders/occlusion_box.wgsl`), [`brute`] (f64, any mask: the reference); [`bilateral`]
//!   (edge-preserving masks: a brute force, intensity levels summed by the kernels above, and
//!   for boxes [`bilateral_sweep`], one sweep of local histograms, its lanes in
//!   [`bilateral_lanes`]);
//! - [`divide`]: the divisor and the final division;
//! - [`pipeline`]: the one place that calls them in that order, per unit of work; [`sums`]:
//!   where the column and convolution sums run (the CPU, or the GPU);
//! - [`gpu`]: the box kernels on the GPU, the same integers as their twins, over
//!   [`gpu_dispatch`] (device, budget, submissions); [`gpu_masks`]:
//!   the other masks on the GPU ([`occlusion_columns`], twin of `occlusion_columns.wgsl`, the
//!   ellipsoid's integers; [`occlusion_conv`], twin of `occlusion_conv.wgsl`, Gaussians in f32);
//! - [`job`]: a job on a store, its errors, report and recorded parameters; [`volume`]: the
//!   store driver (`seisocc occlusion STORE.zarr`), tile by tile with halos; [`scratch`]:
//!   reused buffers.
//!
//! Invalid voxels (missing traces, NaN, ±Inf, and outside the volume) never enter a sum; an
//! invalid centre gives NaN. `zero` divides by the full mask weight, `normalized` by the weight
//! of the valid voxels. Exact kernels sum fixed-point integers, so bricking, thread count and
//! kernel do not change a bit.

pub mod bilateral;
pub mod bilateral_basis;
pub mod bilateral_lanes;
pub mod bilateral_sweep;
pub mod box_sweep;
pub mod brute;
pub mod divide;
pub mod ellipsoid;
pub mod gpu;
pub mod gpu_dispatch;
pub mod gpu_masks;
pub mod job;
pub mod mapping;
pub mod mask;
pub mod occlusion_box;
pub mod occlusion_cached;
pub mod occlusion_columns;
pub mod occlusion_conv;
pub mod params;
pub mod pipeline;
pub mod prepare;
pub mod request;
pub mod scratch;
pub mod separable;
pub mod sums;
pub mod tasks;
pub mod volume;

pub use job::{mask_at_level, record, resolve, Device, Job, OcclusionError, Summary};
pub use mapping::{Mapping, MappingError, Normalisation};
pub use mask::{Mask, MaskShape};
pub use occlusion_cached::Accumulator;
pub use params::{Algorithm, BoundaryMode, Params, ParamsError};
pub use pipeline::{occlusion_into, occlusion_of, occlusion_tile, occlusion_tile_in, TileReport};
pub use prepare::Tile;
pub use request::{JobRequest, KernelKind, MaskKind, RequestError};
pub use volume::{run, run_on, run_until};
