//! Bind-group layouts and bind groups for compute kernels, from their bindings listed in
//! binding order (binding i is the i-th of the list, as each shader declares them).

/// What one binding of a compute kernel is.
#[derive(Clone, Copy, Debug)]
pub enum Binding {
    Uniform,
    Storage {
        read_only: bool,
    },
    /// A 3D texture of unfilterable floats (`texture_3d<f32>` read with `textureLoad`).
    Texture3d,
}

/// The layout of `bindings`, visible to compute.
pub fn layout(device: &wgpu::Device, label: &str, bindings: &[Binding]) -> wgpu::BindGroupLayout {
    let buffer = |ty| wgpu::BindingType::Buffer {
        ty,
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let entries: Vec<_> = bindings
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupLayoutEntry {
            binding: i as u32,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: match *b {
                Binding::Uniform => buffer(wgpu::BufferBindingType::Uniform),
                Binding::Storage { read_only } => {
                    buffer(wgpu::BufferBindingType::Storage { read_only })
                }
                Binding::Texture3d => wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D3,
                    multisampled: false,
                },
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &entries,
    })
}

/// A bind group of `resources` in binding order.
pub fn group(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    resources: &[wgpu::BindingResource<'_>],
) -> wgpu::BindGroup {
    let entries: Vec<_> = resources
        .iter()
        .enumerate()
        .map(|(i, r)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: r.clone(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}
