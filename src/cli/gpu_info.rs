//! `seisocc gpu-info`: the GPU adapters wgpu finds, their limits and features.

use anyhow::Result;
use clap::Args;

use seisocc::gpu::adapters;

#[derive(Args)]
#[command(after_help = "Examples:
  seisocc gpu-info
  seisocc gpu-info --json

`seisocc occlusion --device auto` takes a discrete or integrated GPU when there is one;
`--device gpu` also takes a software adapter (lavapipe), which is not faster than the CPU path.")]
pub struct GpuInfoArgs {
    /// Print the adapters as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: GpuInfoArgs) -> Result<()> {
    let list = adapters();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    if list.is_empty() {
        println!("no GPU adapter (Vulkan, Metal or DX12); occlusion runs on the CPU");
    }
    for a in &list {
        println!(
            "{} ({}, {}; {})",
            a.name, a.backend, a.device_type, a.driver
        );
        println!(
            "  max storage binding {} MiB, max buffer {} MiB, {} workgroups per dimension; SHADER_F64 {}, SHADER_INT64 {} (neither is needed)",
            a.max_storage_buffer_binding_size >> 20,
            a.max_buffer_size >> 20,
            a.max_compute_workgroups_per_dimension,
            a.shader_f64,
            a.shader_int64
        );
    }
    Ok(())
}
