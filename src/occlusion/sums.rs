//! Where the sums of the column and convolution kernels (and the bilateral levels over them)
//! run: [`CpuSums`], the CPU kernels, or the GPU's (`gpu_masks.rs`). The pipeline around them
//! is one piece of code for both.

use super::ellipsoid::ellipsoid_sums;
use super::mask::Mask;
use super::params::ParamsError;
use super::separable::{separable, Pass};

/// Where the sums of the column and convolution kernels run: [`CpuSums`] (the CPU kernels), or
/// the GPU (`gpu_masks.rs`), which gives the same integers for the columns and f32 sums for
/// the convolutions. The rest of the pipeline (quantisation, divisors, division) is the same
/// code for both, so an exact kernel gives the same bits on either.
pub trait Sums {
    type Error: From<ParamsError>;
    /// The ellipsoid's sums of `field` (fixed-point integers, `shape` with the mask's halo).
    fn columns(
        &self,
        field: &[f64],
        shape: [usize; 3],
        mask: &Mask,
    ) -> Result<Vec<f64>, Self::Error>;
    /// Three 1D convolutions (x, y, z) with these weights (2r + 1 each).
    fn convolve(
        &self,
        field: &[f64],
        shape: [usize; 3],
        weights: [&[f64]; 3],
    ) -> Result<Vec<f64>, Self::Error>;
    /// Box sums of radii `r` (exact on fixed-point integers).
    fn running(
        &self,
        field: &[f64],
        shape: [usize; 3],
        r: [usize; 3],
    ) -> Result<Vec<f64>, Self::Error>;
}

/// The CPU kernels' sums.
pub struct CpuSums;

impl Sums for CpuSums {
    type Error = ParamsError;
    fn columns(
        &self,
        field: &[f64],
        shape: [usize; 3],
        mask: &Mask,
    ) -> Result<Vec<f64>, ParamsError> {
        Ok(ellipsoid_sums(field, shape, mask).0)
    }
    fn convolve(
        &self,
        field: &[f64],
        shape: [usize; 3],
        w: [&[f64]; 3],
    ) -> Result<Vec<f64>, ParamsError> {
        Ok(separable(field, shape, w.map(Pass::Conv)).0)
    }
    fn running(
        &self,
        field: &[f64],
        shape: [usize; 3],
        r: [usize; 3],
    ) -> Result<Vec<f64>, ParamsError> {
        Ok(separable(field, shape, r.map(Pass::Running)).0)
    }
}
