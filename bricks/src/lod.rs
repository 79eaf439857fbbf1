//! The LOD pyramid's arithmetic: halving a region (mean of the existing, valid voxels of each
//! 2×2×2 block, in f64, rounded once to f32) and per-brick statistics.

use ndarray::{Array3, ArrayView3};

/// Halves every axis of `src` (an even-aligned region of a level; NaN = invalid). A partial block
/// at an odd edge averages the voxels that exist; a block with no valid voxel is NaN.
pub fn halve(src: ArrayView3<f32>) -> Array3<f32> {
    let [a, b, c] = [src.shape()[0], src.shape()[1], src.shape()[2]];
    Array3::from_shape_fn(
        [a.div_ceil(2), b.div_ceil(2), c.div_ceil(2)],
        |(i, j, k)| {
            let (mut sum, mut n) = (0f64, 0u32);
            for x in 2 * i..(2 * i + 2).min(a) {
                for y in 2 * j..(2 * j + 2).min(b) {
                    for z in 2 * k..(2 * k + 2).min(c) {
                        let v = src[[x, y, z]];
                        if !v.is_nan() {
                            sum += v as f64;
                            n += 1;
                        }
                    }
                }
            }
            if n == 0 {
                f32::NAN
            } else {
                (sum / n as f64) as f32
            }
        },
    )
}

/// Statistics of one brick's valid voxels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrickStats {
    pub min: f32,
    pub max: f32,
    /// Valid (non-NaN) voxels.
    pub valid: u64,
    pub sum: f64,
}

impl BrickStats {
    pub const EMPTY: BrickStats = BrickStats {
        min: f32::INFINITY,
        max: f32::NEG_INFINITY,
        valid: 0,
        sum: 0.0,
    };

    pub fn of(values: impl IntoIterator<Item = f32>) -> BrickStats {
        let mut s = BrickStats::EMPTY;
        for v in values {
            if !v.is_nan() {
                s.min = s.min.min(v);
                s.max = s.max.max(v);
                s.valid += 1;
                s.sum += v as f64;
            }
        }
        s
    }

    /// Combines two bricks' statistics (a coarse brick's min/max bound its children's).
    pub fn merge(self, o: BrickStats) -> BrickStats {
        BrickStats {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
            valid: self.valid + o.valid,
            sum: self.sum + o.sum,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halving_averages_existing_valid_voxels() {
        let mut v = Array3::from_shape_fn([3, 2, 2], |(x, y, z)| (x * 4 + y * 2 + z) as f32);
        v[[0, 0, 0]] = f32::NAN;
        let h = halve(v.view());
        assert_eq!(h.shape(), &[2, 1, 1]);
        assert_eq!(
            h[[0, 0, 0]],
            (1.0 + 2.0 + 3.0 + 4.0 + 5.0 + 6.0 + 7.0) / 7.0
        );
        assert_eq!(h[[1, 0, 0]], (8.0 + 9.0 + 10.0 + 11.0) / 4.0);
        let all_nan = Array3::from_elem([2, 2, 2], f32::NAN);
        assert!(halve(all_nan.view())[[0, 0, 0]].is_nan());
    }
}
