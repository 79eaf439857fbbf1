//! Sampling masks: which neighbours y of x enter O(x), with which weight.
//!
//! - `box`: the thesis's (2r+1)³ cube, or an anisotropic box with radii (rx, ry, rz);
//! - `ellipsoid`: Σ (d_a / r_a)² ≤ 1, decided in integers (exact); `sphere` is the ellipsoid
//!   with equal radii (Correa & Ma's mask);
//! - `gauss`: e^(−|d|²/2σ²) on the box |d_a| ≤ r_a (truncated per axis, so it stays separable).
//!
//! A bilateral range weight (`--range-sigma`) multiplies both by e^(−ΔS²/2σr²), ΔS the
//! difference of the neighbour's normalised intensity from the centre's (`bilateral.rs`).
//!
//! A distance-weighted mapping multiplies the numerator's weights by e^(−|d|²/2σ²) and leaves
//! the divisor's alone (Correa & Ma's `M(x) = S(x)·e^(−|x−x_c|²)`).

/// The shape of a mask.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum MaskShape {
    Box,
    Ellipsoid,
    Gauss { sigma: f64 },
}

impl MaskShape {
    /// The shape's name, as `--mask` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            MaskShape::Box => "box",
            MaskShape::Ellipsoid => "ellipsoid",
            MaskShape::Gauss { .. } => "gauss",
        }
    }
}

/// A mask: a shape, its radii along (inline, crossline, sample), and an optional distance
/// weight on the numerator.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Mask {
    pub shape: MaskShape,
    pub radii: [usize; 3],
    pub distance_sigma: Option<f64>,
    /// A bilateral range weight e^(−ΔS²/2σr²) on every neighbour, σr in normalised intensity
    /// (`bilateral.rs`).
    pub range_sigma: Option<f64>,
}

/// The largest radius accepted: a mask of (2·1024+1)³ voxels is already 8.6·10⁹ samples per voxel
/// for the brute force, and halos beyond that are not a neighbourhood any more.
pub const MAX_RADIUS: usize = 1024;

impl Mask {
    pub fn new(shape: MaskShape, radii: [usize; 3]) -> Mask {
        Mask {
            shape,
            radii,
            distance_sigma: None,
            range_sigma: None,
        }
    }

    /// The numerator's and the divisor's weight at offset d (zero outside the mask).
    #[inline]
    pub fn weights(&self, d: [isize; 3]) -> (f64, f64) {
        let r = self.radii.map(|r| r as isize);
        if (0..3).any(|a| d[a].abs() > r[a]) {
            return (0.0, 0.0);
        }
        let d2 = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f64;
        let w = match self.shape {
            MaskShape::Box => 1.0,
            MaskShape::Ellipsoid => {
                if self.inside_ellipsoid(d) {
                    1.0
                } else {
                    0.0
                }
            }
            MaskShape::Gauss { sigma } => {
                gauss1(d[0], sigma) * gauss1(d[1], sigma) * gauss1(d[2], sigma)
            }
        };
        match self.distance_sigma {
            Some(s) if w > 0.0 => (w * (-d2 / (2.0 * s * s)).exp(), w),
            _ => (w, w),
        }
    }

    /// Σ_a d_a² / r_a² ≤ 1 in exact integer arithmetic (an axis of radius 0 admits only d = 0).
    pub fn inside_ellipsoid(&self, d: [isize; 3]) -> bool {
        let mut denom: i128 = 1;
        for a in 0..3 {
            if self.radii[a] == 0 {
                if d[a] != 0 {
                    return false;
                }
            } else {
                denom *= (self.radii[a] * self.radii[a]) as i128;
            }
        }
        let mut lhs: i128 = 0;
        for a in 0..3 {
            if self.radii[a] > 0 {
                let r2 = (self.radii[a] * self.radii[a]) as i128;
                lhs += (d[a] * d[a]) as i128 * (denom / r2);
            }
        }
        lhs <= denom
    }

    /// Voxels in the bounding box of the mask.
    pub fn box_voxels(&self) -> u64 {
        // Saturating: radii are checked against the supported maximum later (`Params`), and an
        // unchecked mask must not overflow on the way there.
        self.radii.iter().fold(1u64, |n, &r| {
            n.saturating_mul((r as u64).saturating_mul(2).saturating_add(1))
        })
    }

    /// The divisor of the `zero` boundary: the sum of the mask's weights.
    pub fn full_weight(&self) -> f64 {
        match self.shape {
            MaskShape::Box => self.box_voxels() as f64,
            MaskShape::Ellipsoid => self.columns().iter().map(|c| (2 * c.2 + 1) as f64).sum(),
            MaskShape::Gauss { sigma } => {
                let axis = |r: usize| -> f64 {
                    (-(r as isize)..=r as isize).map(|d| gauss1(d, sigma)).sum()
                };
                axis(self.radii[0]) * axis(self.radii[1]) * axis(self.radii[2])
            }
        }
    }

    /// The ellipsoid as columns along the sample axis: (dx, dy, h) for every (dx, dy) inside,
    /// covering dz ∈ [−h, h].
    pub fn columns(&self) -> Vec<(isize, isize, usize)> {
        let [rx, ry, rz] = self.radii.map(|r| r as isize);
        let mut out = Vec::new();
        for dx in -rx..=rx {
            for dy in -ry..=ry {
                if !self.inside_ellipsoid([dx, dy, 0]) {
                    continue;
                }
                let mut h = 0;
                while h < rz && self.inside_ellipsoid([dx, dy, h + 1]) {
                    h += 1;
                }
                out.push((dx, dy, h as usize));
            }
        }
        out
    }

    /// Voxels in the mask (the samples the brute force takes per voxel).
    pub fn voxels(&self) -> u64 {
        match self.shape {
            MaskShape::Ellipsoid => self.columns().iter().map(|c| 2 * c.2 as u64 + 1).sum(),
            _ => self.box_voxels(),
        }
    }

    /// The 1D weights of a separable mask along axis a (the Gaussian, or the distance weight).
    pub fn axis_weights(&self, a: usize, sigma: f64) -> Vec<f64> {
        let r = self.radii[a] as isize;
        (-r..=r).map(|d| gauss1(d, sigma)).collect()
    }
}

#[inline]
fn gauss1(d: isize, sigma: f64) -> f64 {
    (-((d * d) as f64) / (2.0 * sigma * sigma)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_columns_match_the_definition() {
        let m = Mask::new(MaskShape::Ellipsoid, [3, 3, 3]);
        let brute = (-3isize..=3)
            .flat_map(|x| (-3isize..=3).flat_map(move |y| (-3isize..=3).map(move |z| [x, y, z])))
            .filter(|d| d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= 9)
            .count() as u64;
        assert_eq!(m.voxels(), brute);
        assert_eq!(m.full_weight(), brute as f64);
    }

    #[test]
    fn flat_ellipsoid_and_zero_radii() {
        let m = Mask::new(MaskShape::Ellipsoid, [4, 4, 0]);
        assert!(m.columns().iter().all(|c| c.2 == 0));
        assert!(m.inside_ellipsoid([4, 0, 0]) && !m.inside_ellipsoid([3, 3, 0]));
        assert_eq!(Mask::new(MaskShape::Box, [0, 0, 0]).voxels(), 1);
    }

    #[test]
    fn distance_weights_only_the_numerator() {
        let mut m = Mask::new(MaskShape::Box, [2, 2, 2]);
        m.distance_sigma = Some(1.0);
        let (n, d) = m.weights([1, 0, 0]);
        assert!((n - (-0.5f64).exp()).abs() < 1e-15 && d == 1.0);
        assert_eq!(m.weights([3, 0, 0]), (0.0, 0.0));
    }
}
