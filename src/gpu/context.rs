//! The device context: which adapter (hardware first, discrete before integrated; software
//! ones such as lavapipe only when asked), its limits and features, the device and queue with
//! the adapter's full limits, and the buffers and pipelines the kernels make from it.

use std::sync::Arc;

use wgpu::util::DeviceExt;

use super::shaders::Shader;

/// Why no GPU work could be done.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter{0}")]
    NoAdapter(String),
    #[error("GPU device: {0}")]
    Device(String),
    /// A request a kernel does not compute; the message says what to use instead.
    #[error("{0}")]
    Unsupported(String),
}

impl GpuError {
    /// Whether the request is at fault (exit code 2), not the device.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, GpuError::Device(_))
    }
}

/// Which adapters a command may run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A discrete or integrated GPU (`--device auto`: software adapters are slower than the CPU).
    Hardware,
    /// Any adapter, software ones (lavapipe, llvmpipe, WARP) included (`--device gpu`).
    AnyIncludingSoftware,
}

/// An adapter as `seisocc gpu-info` lists it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroups_per_dimension: u32,
    pub shader_f64: bool,
    pub shader_int64: bool,
}

impl AdapterReport {
    fn of(a: &wgpu::Adapter) -> AdapterReport {
        let i = a.get_info();
        let l = a.limits();
        let f = a.features();
        AdapterReport {
            name: i.name,
            backend: format!("{:?}", i.backend),
            device_type: format!("{:?}", i.device_type),
            driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            shader_f64: f.contains(wgpu::Features::SHADER_F64),
            shader_int64: f.contains(wgpu::Features::SHADER_INT64),
        }
    }
}

/// Vulkan, Metal, DX12 (not GL: compute through GL adds nothing, and probing it without a
/// display prints errors).
const BACKENDS: wgpu::Backends = wgpu::Backends::PRIMARY;

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// Every adapter wgpu finds.
pub fn adapters() -> Vec<AdapterReport> {
    pollster::block_on(instance().enumerate_adapters(BACKENDS))
        .iter()
        .map(AdapterReport::of)
        .collect()
}

/// One device and its queue, with what the kernels need to know of the adapter.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub limits: wgpu::Limits,
    pub adapter: AdapterReport,
}

impl GpuContext {
    /// The first adapter `choice` allows (discrete before integrated, Vulkan first), and a
    /// device with its full limits.
    pub fn open(choice: AdapterChoice) -> Result<Arc<GpuContext>, GpuError> {
        let software = choice == AdapterChoice::AnyIncludingSoftware;
        let mut found = pollster::block_on(instance().enumerate_adapters(BACKENDS));
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu | wgpu::DeviceType::Other => 2,
            wgpu::DeviceType::Cpu => 3,
        };
        found.retain(|a| software || rank(a) < 3);
        found.sort_by_key(|a| (rank(a), a.get_info().backend != wgpu::Backend::Vulkan));
        let adapter = found.into_iter().next().ok_or_else(|| {
            GpuError::NoAdapter(if software {
                String::new()
            } else {
                " (hardware; software adapters are used only when asked)".into()
            })
        })?;
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("seisocc"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Arc::new(GpuContext {
            device,
            queue,
            limits,
            adapter: AdapterReport::of(&adapter),
        }))
    }

    /// Bytes one storage buffer binding may hold.
    pub fn max_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// "GPU: name (backend)", as reports say which device computed.
    pub fn describe(&self) -> String {
        format!("GPU: {} ({})", self.adapter.name, self.adapter.backend)
    }

    /// The compute pipeline of `entry` in `shader` (its includes resolved), over `layout`.
    pub fn compute_pipeline(
        &self,
        shader: &Shader,
        entry: &str,
        layout: &wgpu::BindGroupLayout,
    ) -> wgpu::ComputePipeline {
        let pipeline_layout = self
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(shader.name),
                bind_group_layouts: &[Some(layout)],
                immediate_size: 0,
            });
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(shader.name),
                source: wgpu::ShaderSource::Wgsl(shader.source().into()),
            });
        self.device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
    }

    /// A buffer holding `bytes`, for `usage`.
    pub fn buffer_with(
        &self,
        label: &str,
        bytes: &[u8],
        usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage,
            })
    }

    /// An empty buffer of `size` bytes, for `usage`.
    pub fn buffer(&self, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage,
            mapped_at_creation: false,
        })
    }

    /// A buffer the host maps to read `size` bytes copied into it.
    pub fn readback_buffer(&self, size: u64) -> wgpu::Buffer {
        self.buffer(
            "readback",
            size,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )
    }
}
