//! The parameters that define an occlusion volume — normalisation, visibility mapping, mask,
//! boundary, kernel — and which kernel `auto` stands for, or why a kernel cannot compute a
//! mask.

use super::bilateral_sweep::{fixed_scale, MAX_BINS, MAX_VOXELS};
use super::mapping::{Mapping, Normalisation};
use super::mask::{self, Mask, MaskShape};
use super::occlusion_cached::Accumulator;

/// What lies outside the volume, and what divides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryMode {
    /// Outside counts as 0 and the divisor is the full mask weight (the thesis, OpenVDB).
    Zero,
    /// The divisor is the weight of the valid voxels (VTK).
    Normalized,
}

/// Which kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// The fastest exact kernel for the mask.
    Auto,
    Brute,
    Cached(Accumulator),
    /// Separable running sums (box) or convolutions (Gaussian, distance weights).
    Separable,
    /// Column prefix sums (ellipsoid, sphere).
    Columns,
    /// Bilateral masks: this many intensity levels, each summed by the mask's fast kernel.
    Levels(usize),
    /// Bilateral boxes without a distance weight, on the CPU: one sweep of local histograms
    /// over this many intensity nodes (`bilateral_sweep.rs`).
    Histogram(usize),
}

impl Algorithm {
    /// The name recorded in attributes and reports.
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Auto => "auto",
            Algorithm::Brute => "brute",
            Algorithm::Cached(_) => "cached",
            Algorithm::Separable => "separable",
            Algorithm::Columns => "columns",
            Algorithm::Levels(_) => "levels",
            Algorithm::Histogram(_) => "histogram",
        }
    }
}

/// Everything that defines an occlusion volume.
#[derive(Clone, Debug)]
pub struct Params {
    pub norm: Normalisation,
    pub mapping: Mapping,
    pub mask: Mask,
    pub boundary: BoundaryMode,
    pub algorithm: Algorithm,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParamsError {
    #[error(
        "--algorithm {algorithm} works with box masks without distance weights; use brute, or auto"
    )]
    CachedNeedsBox { algorithm: &'static str },
    #[error("--algorithm {algorithm} does not compute a {mask} mask; use auto or brute")]
    Unsupported {
        algorithm: &'static str,
        mask: &'static str,
    },
    #[error("radius {0} is larger than the largest supported ({max})", max = mask::MAX_RADIUS)]
    Radius(usize),
    #[error("--range-levels {0}: the bilateral kernel needs 4 to 4096 levels")]
    Levels(usize),
    #[error("the histogram kernel takes a box mask without a distance weight, of at most {max_voxels} voxels, with 4 to {max_bins} levels (not {bins} levels on a {voxels}-voxel {mask}); use the levels kernel", max_voxels = MAX_VOXELS, max_bins = MAX_BINS)]
    Histogram {
        bins: usize,
        voxels: u64,
        mask: &'static str,
    },
}

/// A bilateral mask's fast kernel with `levels` levels: the histogram sweep where it can run (a
/// box without a distance weight that its fixed point holds, at most its bins), else the level
/// kernel.
pub fn fast_bilateral(mask: &Mask, weighted: bool, levels: usize) -> Algorithm {
    let fits = mask.shape == MaskShape::Box
        && !weighted
        && (4..=MAX_BINS).contains(&levels)
        && fixed_scale(mask.box_voxels()).is_some();
    if fits {
        Algorithm::Histogram(levels)
    } else {
        Algorithm::Levels(levels)
    }
}

/// The levels `auto` takes for σr with the level kernel: a spacing h ≤ 0.35·σr (the error
/// falls as (h/σr)⁴; tests/occlusion_bilateral.rs holds the default to 1e-3 on the hard cases,
/// bench/RESULTS.md `bilateral` reports it against B), at least 4, at most 256.
pub fn default_levels(sigma: f64) -> usize {
    ((1.0 / (0.35 * sigma)).ceil() as usize + 1).clamp(4, 256)
}

/// The basis functions `auto` takes for σr with the histogram kernel: a spacing h ≤ 0.6·σr
/// (B = 1/h + 3; tests/occlusion_bilateral.rs holds the default to 1e-3 on the hard cases),
/// rounded up to fill its lanes of eight (the extra functions cost nothing; bench/RESULTS.md
/// `bilateral` reports the error and time against B).
pub fn default_bins(sigma: f64) -> usize {
    ((1.0 / (0.6 * sigma)).ceil() as usize + 3)
        .next_multiple_of(8)
        .clamp(8, MAX_BINS)
}

impl Params {
    /// These parameters as the GPU computes them: its bilateral kernel is the level kernel (the
    /// histogram sweep is the CPU's), with the same levels.
    pub fn on_gpu(&self) -> Params {
        let algorithm = match (self.mask.range_sigma, self.algorithm) {
            (Some(sigma), Algorithm::Auto)
                if self
                    .resolved_algorithm()
                    .is_ok_and(|a| matches!(a, Algorithm::Histogram(_))) =>
            {
                Algorithm::Levels(default_levels(sigma))
            }
            (Some(_), Algorithm::Histogram(b)) => Algorithm::Levels(b),
            (_, a) => a,
        };
        Params {
            algorithm,
            ..self.clone()
        }
    }

    /// The kernel `auto` stands for, or an error if the chosen one cannot do this mask.
    pub fn resolved_algorithm(&self) -> Result<Algorithm, ParamsError> {
        if let Some(&r) = self.mask.radii.iter().find(|&&r| r > mask::MAX_RADIUS) {
            return Err(ParamsError::Radius(r));
        }
        let weighted = self.mapping.distance_sigma().is_some();
        let mask_name = self.mask.shape.name();
        let exact_box = self.mask.shape == MaskShape::Box && !weighted;
        if let Some(sigma) = self.mask.range_sigma {
            // Bilateral: the brute force, or levels summed by the mask's fast kernel (none for
            // an ellipsoid with a distance weight).
            let no_fast = self.mask.shape == MaskShape::Ellipsoid && weighted;
            return match self.algorithm {
                Algorithm::Brute => Ok(Algorithm::Brute),
                Algorithm::Auto if no_fast => Ok(Algorithm::Brute),
                Algorithm::Auto => Ok(
                    match fast_bilateral(&self.mask, weighted, default_bins(sigma)) {
                        Algorithm::Histogram(b) => Algorithm::Histogram(b),
                        _ => Algorithm::Levels(default_levels(sigma)),
                    },
                ),
                Algorithm::Histogram(b) => match fast_bilateral(&self.mask, weighted, b) {
                    Algorithm::Histogram(b) => Ok(Algorithm::Histogram(b)),
                    _ => Err(ParamsError::Histogram {
                        bins: b,
                        voxels: self.mask.box_voxels(),
                        mask: if weighted {
                            "distance-weighted mask"
                        } else {
                            mask_name
                        },
                    }),
                },
                Algorithm::Levels(b) if !(4..=4096).contains(&b) => Err(ParamsError::Levels(b)),
                Algorithm::Levels(_) if no_fast => Err(ParamsError::Unsupported {
                    algorithm: "levels",
                    mask: "distance-weighted ellipsoid",
                }),
                Algorithm::Levels(b) => Ok(Algorithm::Levels(b)),
                a => Err(ParamsError::Unsupported {
                    algorithm: a.name(),
                    mask: "bilateral",
                }),
            };
        }
        match self.algorithm {
            a @ (Algorithm::Levels(_) | Algorithm::Histogram(_)) => Err(ParamsError::Unsupported {
                algorithm: a.name(),
                mask: "non-bilateral (no --range-sigma)",
            }),
            Algorithm::Auto => Ok(match self.mask.shape {
                MaskShape::Ellipsoid if !weighted => Algorithm::Columns,
                MaskShape::Ellipsoid => Algorithm::Brute,
                _ => Algorithm::Separable,
            }),
            Algorithm::Cached(_) if !exact_box => Err(ParamsError::CachedNeedsBox {
                algorithm: "cached",
            }),
            Algorithm::Columns if self.mask.shape != MaskShape::Ellipsoid || weighted => {
                Err(ParamsError::Unsupported {
                    algorithm: "columns",
                    mask: mask_name,
                })
            }
            Algorithm::Separable if self.mask.shape == MaskShape::Ellipsoid => {
                Err(ParamsError::Unsupported {
                    algorithm: "separable",
                    mask: mask_name,
                })
            }
            a => Ok(a),
        }
    }

    /// The mask with the distance weight of the mapping (the one place σ of `distance:` lives).
    pub fn effective_mask(&self) -> Mask {
        let mut m = self.mask;
        m.distance_sigma = self.mapping.distance_sigma();
        m
    }

    /// Whether `algorithm` (resolved) runs as the box plane sweep (`box_sweep.rs`): separable,
    /// and a box without distance weights.
    pub fn is_box_sweep(&self, algorithm: Algorithm) -> bool {
        algorithm == Algorithm::Separable && self.weights_1d().is_none()
    }

    /// The numerator's separable 1D passes (x, y, z), when the mask is separable.
    pub(crate) fn weights_1d(&self) -> Option<[Vec<f64>; 3]> {
        let sigma = match (self.mask.shape, self.mapping.distance_sigma()) {
            (MaskShape::Gauss { sigma }, None) => sigma,
            (MaskShape::Box, Some(s)) => s,
            // A Gaussian mask with a distance weight: the product of two Gaussians.
            (MaskShape::Gauss { sigma }, Some(s)) => {
                1.0 / (1.0 / (sigma * sigma) + 1.0 / (s * s)).sqrt()
            }
            _ => return None,
        };
        Some([0, 1, 2].map(|a| self.mask.axis_weights(a, sigma)))
    }
}
