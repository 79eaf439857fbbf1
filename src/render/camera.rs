//! The frame an orbit camera ([`super::options::Camera`]) gives around the survey in its true
//! proportions, in world units ([`Frame`]: eye, axes, field of view), with the projection of
//! world points to pixels.

use super::options::RenderOptions;
use super::scene::Scene;
use super::vector::{cross, dot, norm, sub, V3};

/// The camera's frame in world units (x inline, y crossline, z the samples, downwards; the
/// survey spans [0, extent) with voxel centres at (i + ½)·spacing).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub extent: V3,
    pub radius: f64,
    pub eye: V3,
    pub forward: V3,
    pub right: V3,
    pub up: V3,
    /// tan(fov / 2), and width / height.
    pub tan: f64,
    pub aspect: f64,
}

impl Frame {
    pub fn new(scene: &Scene, opts: &RenderOptions) -> Frame {
        let n0 = scene.amplitude.levels()[0].shape;
        let extent = [0, 1, 2].map(|a| n0[a] as f64 * scene.spacing[a]);
        let centre = extent.map(|e| e / 2.0);
        let radius = dot(extent, extent).sqrt() / 2.0;
        let cam = opts.camera;
        let (az, el) = (cam.azimuth.to_radians(), cam.elevation.to_radians());
        // The camera's up is −z (the samples point down).
        let dir_to_eye = [el.cos() * az.cos(), el.cos() * az.sin(), -el.sin()];
        let eye = [0, 1, 2].map(|a| centre[a] + cam.distance * radius * dir_to_eye[a]);
        let forward = norm(sub(centre, eye));
        let mut right = cross(forward, [0.0, 0.0, -1.0]);
        if dot(right, right) < 1e-12 {
            // Straight down (or up): crosslines to the right.
            right = [0.0, 1.0, 0.0];
        }
        let right = norm(right);
        Frame {
            extent,
            radius,
            eye,
            forward,
            right,
            up: cross(right, forward),
            tan: (cam.fov.to_radians() / 2.0).tan(),
            aspect: opts.width as f64 / opts.height as f64,
        }
    }

    /// The unit direction of the ray through the centre of pixel (px, py) of a width × height
    /// image (from the top left).
    pub fn ray(&self, px: usize, py: usize, width: usize, height: usize) -> V3 {
        let sx = (2.0 * (px as f64 + 0.5) / width as f64 - 1.0) * self.tan * self.aspect;
        let sy = (1.0 - 2.0 * (py as f64 + 0.5) / height as f64) * self.tan;
        norm([0, 1, 2].map(|a| self.forward[a] + sx * self.right[a] + sy * self.up[a]))
    }

    /// The pixel (x, y, from the top left, fractional) a world point projects to, if it is in
    /// front of the camera.
    pub fn project(&self, p: V3, width: usize, height: usize) -> Option<(f64, f64)> {
        let d = sub(p, self.eye);
        let z = dot(d, self.forward);
        if z <= 0.0 {
            return None;
        }
        let sx = dot(d, self.right) / z / (self.tan * self.aspect);
        let sy = dot(d, self.up) / z / self.tan;
        Some((
            (sx + 1.0) / 2.0 * width as f64,
            (1.0 - sy) / 2.0 * height as f64,
        ))
    }
}
