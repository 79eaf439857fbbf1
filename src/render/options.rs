//! What a render is asked for ([`RenderOptions`], its [`Camera`]), what it gives ([`Image`])
//! and what it cost ([`RenderStats`], the `--stats` JSON).

use std::collections::BTreeMap;

use super::raycast::{Mode, Plane};

/// Where the camera is.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Camera {
    /// Degrees around the vertical axis, from the inline axis.
    pub azimuth: f64,
    /// Degrees above the horizontal.
    pub elevation: f64,
    /// Distance from the survey's centre in multiples of its bounding radius.
    pub distance: f64,
    /// Vertical field of view, degrees.
    pub fov: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            azimuth: 35.0,
            elevation: 25.0,
            distance: 2.2,
            fov: 35.0,
        }
    }
}

/// What to draw.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    /// LOD: a voxel may be up to `quality` pixels wide (1: full detail where a pixel needs it).
    pub quality: f64,
    /// A level to use whatever the footprint.
    pub level: Option<usize>,
    /// Samples per voxel of the chosen level along a ray.
    pub samples_per_voxel: f64,
    pub skip: bool,
    pub background: [f32; 3],
    pub mode: Mode,
    /// The iso value of [`Mode::Iso`], amplitude units.
    pub iso: f64,
    /// Phong shading from the amplitude's gradient.
    pub shading: bool,
    /// Only this box of level-0 voxels, [first, last] per axis (inclusive).
    pub clip: Option<[[usize; 2]; 3]>,
    /// Opaque cutting planes drawn into the scene.
    pub planes: Vec<Plane>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 800,
            height: 600,
            camera: Camera::default(),
            quality: 1.0,
            level: None,
            samples_per_voxel: 2.0,
            skip: true,
            background: [0.08, 0.08, 0.1],
            mode: Mode::Composite,
            iso: 0.0,
            shading: false,
            clip: None,
            planes: Vec::new(),
        }
    }
}

/// What a frame cost; the `--stats` JSON.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    /// The finest level drawn.
    pub level: usize,
    /// Cells of the LOD cut drawn at each level (bricks of that level).
    pub cells_per_level: BTreeMap<usize, u64>,
    /// Cells of the cut, per volume read (with one level: that level's bricks).
    pub bricks_total: u64,
    /// Cells the TF leaves any opacity in (empty-space skipping keeps the rest out); in iso
    /// mode, those whose range holds the iso value.
    pub bricks_visible: u64,
    /// Distinct bricks decoded from the store, over all levels: those rays sampled, and where
    /// the store has no faces, the neighbours whose first voxels their trilinear samples read.
    pub bricks_loaded: u64,
    /// Bricks whose stored faces (3 planes, a few percent of a brick) were read to give
    /// decoded bricks their apron (the CPU).
    pub faces_loaded: u64,
    /// Bricks sent to a GPU (none on the CPU); more than loaded when a small pool evicted
    /// bricks that rays needed again.
    pub bricks_uploaded: u64,
    /// Bricks the GPU's pool holds at once (what `--vram` left room for).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pool_slots: Option<u64>,
    pub samples_taken: u64,
    /// Samples on the rays' grid jumped over in transparent bricks.
    pub samples_skipped: u64,
    /// Passes until nothing was missing (the CPU loads what it needs within one).
    pub frames: u64,
    pub seconds: f64,
    pub device: String,
    /// With `--count-selected`: bricks of the finest level drawn holding a voxel the TF gives
    /// opacity, per volume.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bricks_selected: Option<u64>,
    /// Occlusion on demand, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occlusion_on_demand: Option<OnDemandStats>,
}

/// What occlusion on demand did for a frame.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct OnDemandStats {
    /// Occlusion bricks the frame's rays reach (amplitude-visible, any occlusion).
    pub bricks_reached: u64,
    /// Of those, computed now (the rest were in the store from earlier pictures).
    pub bricks_computed: u64,
    /// Bricks the partial volume now holds.
    pub bricks_held: u64,
}

/// An RGB image, rows top to bottom.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// Accumulated opacity per pixel.
    pub alpha: Vec<f32>,
    /// Iso mode: per pixel, the world distance from the eye along its ray to the surface (∞
    /// where the ray meets none); empty in the other modes.
    pub depth: Vec<f32>,
}
