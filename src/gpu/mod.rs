//! The GPU, shared by every kernel that runs on one (occlusion's box sums, the raycaster, and
//! the viewer's server after them), the way re_renderer's renderers share its render context:
//! - [`context`]: the adapter chosen, its limits and features, the device and queue
//!   ([`GpuContext`]), opened once per command; buffers and pipelines made from it;
//! - [`budget`]: the one `--vram` budget type and its default, and the ledger of bytes held
//!   by dispatches in flight;
//! - [`shaders`]: the registry of the kernels in `shaders/`, with `shaders/shared/` includes
//!   resolved in one place, and naga validation;
//! - [`bind`]: bind-group layouts and groups from a list of bindings in binding order;
//! - [`readback`]: mapping a buffer back to the host after a submission.
//!
//! Kernels themselves belong to their stages (`occlusion::gpu`, `render::gpu`), each with a CPU
//! twin of the same name as its shader.

pub mod bind;
pub mod budget;
pub mod context;
pub mod readback;
pub mod shaders;

pub use budget::{Ledger, VramBudget};
pub use context::{adapters, AdapterChoice, AdapterReport, GpuContext, GpuError};
pub use shaders::Shader;
