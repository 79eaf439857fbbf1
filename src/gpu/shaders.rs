//! The registry of GPU kernels: every file in `shaders/` with its name, the `shaders/shared/`
//! files it includes (a line `// #include shared/FILE.wgsl`, replaced by that file: WGSL has no
//! includes of its own), and naga validation of exactly what the device compiles. Each kernel's
//! CPU twin is the Rust module of the same name (see `shaders/README.md`).

/// One kernel: its name (the file's stem) and its text as in `shaders/`.
#[derive(Clone, Copy, Debug)]
pub struct Shader {
    pub name: &'static str,
    /// The file's text, includes unresolved.
    pub text: &'static str,
}

/// Running window sums along one axis of a grid: three dispatches make occlusion's box sums.
pub const OCCLUSION_BOX: Shader = Shader {
    name: "occlusion_box",
    text: include_str!("../../shaders/occlusion_box.wgsl"),
};

/// The thesis's cached occlusion sweep.
pub const OCCLUSION_CACHED: Shader = Shader {
    name: "occlusion_cached",
    text: include_str!("../../shaders/occlusion_cached.wgsl"),
};

/// Ellipsoid and sphere sums: prefix sums per trace, then the mask's columns.
pub const OCCLUSION_COLUMNS: Shader = Shader {
    name: "occlusion_columns",
    text: include_str!("../../shaders/occlusion_columns.wgsl"),
};

/// Gaussian and distance-weighted sums: a 1D convolution along one axis.
pub const OCCLUSION_CONV: Shader = Shader {
    name: "occlusion_conv",
    text: include_str!("../../shaders/occlusion_conv.wgsl"),
};

/// The raycaster over the brick pool.
pub const RAYCAST: Shader = Shader {
    name: "raycast",
    text: include_str!("../../shaders/raycast.wgsl"),
};

/// Every kernel in `shaders/`.
pub const KERNELS: [Shader; 5] = [
    OCCLUSION_BOX,
    OCCLUSION_CACHED,
    OCCLUSION_COLUMNS,
    OCCLUSION_CONV,
    RAYCAST,
];

/// The shared files kernels include, by their path below `shaders/`.
pub const SHARED: [(&str, &str); 2] = [
    (
        "shared/int64.wgsl",
        include_str!("../../shaders/shared/int64.wgsl"),
    ),
    (
        "shared/axis_pass.wgsl",
        include_str!("../../shaders/shared/axis_pass.wgsl"),
    ),
];

const INCLUDE: &str = "// #include ";

impl Shader {
    /// The source as the device compiles it: every include line replaced by the shared file.
    pub fn source(&self) -> String {
        let mut out = String::with_capacity(self.text.len());
        for line in self.text.lines() {
            match line.strip_prefix(INCLUDE) {
                Some(file) => {
                    let (_, text) = SHARED
                        .iter()
                        .find(|(name, _)| *name == file.trim())
                        .unwrap_or_else(|| panic!("{}: no shared file {file}", self.name));
                    out.push_str(text);
                }
                None => out.push_str(line),
            }
            out.push('\n');
        }
        out
    }

    /// The shared files this kernel includes.
    pub fn includes(&self) -> Vec<&'static str> {
        self.text
            .lines()
            .filter_map(|l| l.strip_prefix(INCLUDE))
            .map(str::trim)
            .collect()
    }

    /// Validates [`Shader::source`] with naga, for a device without optional features.
    pub fn validate(&self) -> Result<(), String> {
        validate_wgsl(self.name, &self.source())
    }
}

/// Parses and validates WGSL with naga (no optional capabilities: what any adapter runs).
pub fn validate_wgsl(name: &str, text: &str) -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(text)
        .map_err(|e| format!("{name}: {}", e.emit_to_string(text)))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map(|_| ())
    .map_err(|e| format!("{name}: {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn includes_are_resolved_in_place() {
        let source = OCCLUSION_BOX.source();
        assert_eq!(
            OCCLUSION_BOX.includes(),
            vec!["shared/int64.wgsl", "shared/axis_pass.wgsl"]
        );
        assert!(source.contains("fn add64"));
        assert!(!source.lines().any(|l| l.starts_with(INCLUDE)));
        assert!(RAYCAST.includes().is_empty());
    }
}
