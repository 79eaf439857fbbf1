//! Bricks with a halo: a brick's voxels plus `r` voxels on every side, assembled from its
//! neighbours, with a boundary rule outside the volume.
//!
//! Each output axis is first mapped to source coordinates (or to "outside"); the source bricks
//! touched are then fetched once each and their voxels copied, so a halo of any radius (larger
//! than a brick, or than the volume) costs one fetch per distinct source brick.

use std::sync::Arc;

use ndarray::Array3;

use crate::error::Result;
use crate::grid::{BrickGrid, BrickIndex};

/// What lies outside the volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Boundary {
    /// Zeros (OpenVDB's and the thesis's convention: they count in sums).
    Zero,
    /// The nearest edge voxel repeated.
    Clamp,
    /// Reflected about the edge voxel, which is not repeated (numpy's `reflect`, scipy.ndimage's
    /// `mirror`): … c b | a b c … x y | x w ….
    Mirror,
    /// Not data: NaN, and false in the validity mask.
    Invalid,
}

/// Where bricks come from (a store, a cache, a test volume).
pub trait BrickSource: Sync {
    /// The voxels of brick `b` of `grid` (its extent's shape: edge bricks are partial), or `None`
    /// where nothing is stored (every voxel invalid). Invalid voxels are NaN.
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> Result<Option<Arc<Array3<f32>>>>;
}

/// A brick and its halo.
#[derive(Clone, Debug)]
pub struct HaloBrick {
    /// Voxel coordinates of `data[[0, 0, 0]]` (negative in the halo before the volume's start).
    pub origin: [isize; 3],
    /// The voxels: the brick's extent plus `r` on every side. NaN where invalid.
    pub data: Array3<f32>,
    /// With [`Boundary::Invalid`]: whether each voxel is inside the volume and not NaN.
    pub valid: Option<Array3<bool>>,
}

/// Maps output coordinate `c` of an axis of length `n` to a source coordinate, or `None` outside.
pub fn source_coordinate(c: isize, n: usize, boundary: Boundary) -> Option<usize> {
    if (0..n as isize).contains(&c) {
        return Some(c as usize);
    }
    match boundary {
        Boundary::Zero | Boundary::Invalid => None,
        Boundary::Clamp => Some(c.clamp(0, n as isize - 1) as usize),
        Boundary::Mirror => {
            if n == 1 {
                return Some(0);
            }
            let period = 2 * (n as isize - 1);
            let m = c.rem_euclid(period);
            Some(if m >= n as isize { period - m } else { m } as usize)
        }
    }
}

/// Per axis: for each source brick touched, the (output offset, offset within the brick) pairs.
fn axis_segments(
    start: isize,
    len: usize,
    n: usize,
    brick: usize,
    boundary: Boundary,
) -> Vec<(usize, Vec<(usize, usize)>)> {
    let mut segments: Vec<(usize, Vec<(usize, usize)>)> = Vec::new();
    for o in 0..len {
        if let Some(s) = source_coordinate(start + o as isize, n, boundary) {
            let (b, within) = (s / brick, s % brick);
            match segments.iter_mut().find(|(sb, _)| *sb == b) {
                Some((_, v)) => v.push((o, within)),
                None => segments.push((b, vec![(o, within)])),
            }
        }
    }
    segments
}

/// Brick `b` of `grid` with `r` voxels of halo on every side.
pub fn brick_with_halo(
    source: &dyn BrickSource,
    grid: &BrickGrid,
    b: BrickIndex,
    r: usize,
    boundary: Boundary,
) -> Result<HaloBrick> {
    let extent = grid.extent(b);
    let origin = [0, 1, 2].map(|a| extent[a].0 as isize - r as isize);
    let shape = [0, 1, 2].map(|a| extent[a].1 - extent[a].0 + 2 * r);
    window(source, grid, origin, shape, boundary)
}

/// Any box of voxels, `shape` voxels from `origin` (which may lie outside the volume, in any
/// part), assembled from the bricks it touches with `boundary` outside the volume: a brick
/// with per-axis halos, or a compute tile larger than a brick.
pub fn window(
    source: &dyn BrickSource,
    grid: &BrickGrid,
    origin: [isize; 3],
    shape: [usize; 3],
    boundary: Boundary,
) -> Result<HaloBrick> {
    let outside = if boundary == Boundary::Zero {
        0.0
    } else {
        f32::NAN
    };
    let segments: Vec<_> = (0..3)
        .map(|a| axis_segments(origin[a], shape[a], grid.shape[a], grid.brick, boundary))
        .collect();
    // Zeroed memory comes from the OS untouched (no fill pass); only the voxels that no
    // brick supplies — outside the volume — get the outside value.
    let mut data = Array3::zeros(shape);
    if outside != 0.0 {
        let covered: Vec<Vec<bool>> = (0..3)
            .map(|a| {
                let mut c = vec![false; shape[a]];
                for (_, pairs) in &segments[a] {
                    for &(o, _) in pairs {
                        c[o] = true;
                    }
                }
                c
            })
            .collect();
        let dst = data.as_slice_mut().expect("standard layout");
        for ox in 0..shape[0] {
            for oy in 0..shape[1] {
                let row =
                    &mut dst[(ox * shape[1] + oy) * shape[2]..(ox * shape[1] + oy + 1) * shape[2]];
                if !covered[0][ox] || !covered[1][oy] {
                    row.fill(outside);
                } else {
                    for (v, &c) in row.iter_mut().zip(&covered[2]) {
                        if !c {
                            *v = outside;
                        }
                    }
                }
            }
        }
    }
    for (bi, xs) in &segments[0] {
        for (bj, ys) in &segments[1] {
            for (bk, zs) in &segments[2] {
                let brick = source.brick(grid, [*bi, *bj, *bk])?;
                // Runs of consecutive samples on both sides copy as slices (by index: both
                // arrays are in standard layout, and per-row ndarray slicing costs more than
                // the copy).
                let runs = runs(zs);
                let dst = data.as_slice_mut().expect("standard layout");
                let src = brick
                    .as_ref()
                    .map(|b| (b.shape().to_vec(), b.as_slice().expect("standard layout")));
                for &(ox, sx) in xs {
                    for &(oy, sy) in ys {
                        let d0 = (ox * shape[1] + oy) * shape[2];
                        match &src {
                            Some((bs, v)) => {
                                let s0 = (sx * bs[1] + sy) * bs[2];
                                for &(o, s, n) in &runs {
                                    dst[d0 + o..d0 + o + n].copy_from_slice(&v[s0 + s..s0 + s + n]);
                                }
                            }
                            None => {
                                for &(o, _, n) in &runs {
                                    dst[d0 + o..d0 + o + n].fill(f32::NAN);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    let valid = (boundary == Boundary::Invalid).then(|| data.mapv(|v| !v.is_nan()));
    Ok(HaloBrick {
        origin,
        data,
        valid,
    })
}

/// (output offset, source offset, length) runs where both offsets advance together.
fn runs(pairs: &[(usize, usize)]) -> Vec<(usize, usize, usize)> {
    let mut out: Vec<(usize, usize, usize)> = Vec::new();
    for &(o, s) in pairs {
        match out.last_mut() {
            Some((lo, ls, n)) if *lo + *n == o && *ls + *n == s => *n += 1,
            _ => out.push((o, s, 1)),
        }
    }
    out
}

/// A whole volume held in memory, as a brick source (for tests and small volumes).
pub struct InMemoryVolume {
    pub volume: Array3<f32>,
}

impl BrickSource for InMemoryVolume {
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> Result<Option<Arc<Array3<f32>>>> {
        let e = grid.extent(b);
        let view = self
            .volume
            .slice(ndarray::s![e[0].0..e[0].1, e[1].0..e[1].1, e[2].0..e[2].1]);
        if view.iter().all(|v| v.is_nan()) {
            return Ok(None);
        }
        Ok(Some(Arc::new(view.to_owned())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_reflects_without_repeating_the_edge() {
        let m: Vec<usize> = (-4..8)
            .map(|c| source_coordinate(c, 4, Boundary::Mirror).unwrap())
            .collect();
        assert_eq!(m, vec![2, 3, 2, 1, 0, 1, 2, 3, 2, 1, 0, 1]);
        assert_eq!(source_coordinate(-3, 1, Boundary::Mirror), Some(0));
        assert_eq!(source_coordinate(9, 4, Boundary::Clamp), Some(3));
        assert_eq!(source_coordinate(-1, 4, Boundary::Zero), None);
    }

    fn reference(
        volume: &Array3<f32>,
        origin: [isize; 3],
        shape: [usize; 3],
        boundary: Boundary,
    ) -> Array3<f32> {
        let n = volume.shape();
        Array3::from_shape_fn(shape, |(x, y, z)| {
            let c = [
                x as isize + origin[0],
                y as isize + origin[1],
                z as isize + origin[2],
            ];
            match (
                source_coordinate(c[0], n[0], boundary),
                source_coordinate(c[1], n[1], boundary),
                source_coordinate(c[2], n[2], boundary),
            ) {
                (Some(a), Some(b), Some(d)) => volume[[a, b, d]],
                _ if boundary == Boundary::Zero => 0.0,
                _ => f32::NAN,
            }
        })
    }

    #[test]
    fn halo_equals_padding_for_every_mode_and_radius() {
        let shape = [37, 20, 45];
        let volume = Array3::from_shape_fn(shape, |(x, y, z)| {
            if (x, y) == (3, 4) {
                f32::NAN
            } else {
                (x * 10000 + y * 100 + z) as f32
            }
        });
        let source = InMemoryVolume {
            volume: volume.clone(),
        };
        let grid = BrickGrid::new(shape, 16);
        for boundary in [
            Boundary::Zero,
            Boundary::Clamp,
            Boundary::Mirror,
            Boundary::Invalid,
        ] {
            for r in [0, 1, 5, 16, 32] {
                for b in grid.all_bricks() {
                    let h = brick_with_halo(&source, &grid, b, r, boundary).unwrap();
                    let want = reference(
                        &volume,
                        h.origin,
                        [h.data.shape()[0], h.data.shape()[1], h.data.shape()[2]],
                        boundary,
                    );
                    let same = h
                        .data
                        .iter()
                        .zip(want.iter())
                        .all(|(a, b)| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
                    assert!(same, "{boundary:?} r {r} brick {b:?}");
                    if let Some(v) = &h.valid {
                        assert!(v
                            .iter()
                            .zip(h.data.iter())
                            .all(|(ok, d)| *ok == !d.is_nan()));
                    }
                }
            }
        }
    }
}
