//! The frame's level-of-detail cut: which level each region of the survey is drawn at.
//!
//! A brick of level k covers exactly the 2×2×2 bricks of level k − 1 below it (levels halve
//! every axis, the brick size stays), so the bricks of all levels form an octree over level-0
//! voxels. The cut is the set of its nodes ("cells") each region is drawn from: from the
//! coarsest level down, a brick is a cell when its level's voxels, along their longest side, are
//! no larger than the pixel footprint at the brick's nearest point to the eye × `quality`;
//! otherwise its children are tried. Every level-0 voxel lies in exactly one cell, and near
//! bricks are drawn finer than far ones (thesis §7.4; a uniform cut when `--level` is given).
//!
//! A cell's box is in world units at level-0 voxel faces; rays sample it on its level's grid
//! and read its level's voxels (trilinear corners may lie in that level's neighbouring bricks).
//! The cut is looked up through a map over the bricks of its finest level (`Cut::cell_at`);
//! the shader's `cell_at` is its GPU twin.

use bricks::BrickGrid;

use super::vector::V3;

/// The cells of one frame.
#[derive(Clone, Debug)]
pub(super) struct Cut {
    /// The finest level of any cell.
    pub kmin: usize,
    /// Bricks of level `kmin` per axis.
    pub bricks: [usize; 3],
    /// World size of a brick of level `kmin` per axis.
    pub cell: V3,
    /// Per brick of level `kmin` (C order): the level of the cell holding it, less `kmin`.
    pub leaf: Vec<u8>,
    /// Cells per level, from `kmin` up.
    pub cells: Vec<u64>,
}

/// A cell a ray is in: its level (less `kmin`) and its box in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Cell {
    pub view: usize,
    pub lo: V3,
    pub hi: V3,
}

/// What the cut is chosen for.
pub(super) struct Footprint {
    pub eye: V3,
    /// World size of a level-0 voxel per axis.
    pub spacing: V3,
    /// A pixel's footprint per unit of distance: 2·tan(fov / 2) / height.
    pub pixel: f64,
    pub quality: f64,
}

impl Footprint {
    /// The coarsest level in `allowed` whose voxels are no larger than the footprint at
    /// `distance` (the finest allowed when none is).
    pub fn level(&self, distance: f64, allowed: [usize; 2]) -> usize {
        let vmax = self.spacing.iter().copied().fold(0.0, f64::max);
        let footprint = distance * self.pixel * self.quality;
        (allowed[0]..=allowed[1])
            .rev()
            .find(|&k| vmax * (1u64 << k) as f64 <= footprint)
            .unwrap_or(allowed[0])
    }
}

impl Footprint {
    /// The distance from the eye to a box of level-0 voxels ([lo, hi) per axis; 0 inside).
    pub fn distance(&self, v: [[usize; 2]; 3]) -> f64 {
        (0..3)
            .map(|a| {
                let (lo, hi) = (v[a][0] as f64, v[a][1] as f64);
                let s = self.spacing[a];
                (lo * s - self.eye[a])
                    .max(self.eye[a] - hi * s)
                    .max(0.0)
                    .powi(2)
            })
            .sum::<f64>()
            .sqrt()
    }
}

/// A brick's level-0 voxel box [lo, hi) per axis.
fn voxels(grid: &BrickGrid, level: usize, b: [usize; 3], n0: [usize; 3]) -> [[usize; 2]; 3] {
    let s = grid.brick << level;
    [0, 1, 2].map(|a| [(b[a] * s).min(n0[a]), ((b[a] + 1) * s).min(n0[a])])
}

impl Cut {
    /// Every brick of level `k`.
    pub fn uniform(levels: &[BrickGrid], k: usize) -> Cut {
        let bricks = levels[k].bricks();
        let leaves = (0..levels[k].brick_count())
            .map(|f| (k, unflatten(f, bricks)))
            .collect::<Vec<_>>();
        Cut::from_leaves(levels, &leaves)
    }

    /// Each region at the coarsest level in `allowed` its footprint admits.
    pub fn by_footprint(levels: &[BrickGrid], f: &Footprint, allowed: [usize; 2]) -> Cut {
        let n0 = levels[0].shape;
        let mut leaves = Vec::new();
        let mut stack: Vec<(usize, [usize; 3])> = (0..levels[allowed[1]].brick_count())
            .map(|i| (allowed[1], unflatten(i, levels[allowed[1]].bricks())))
            .collect();
        while let Some((k, b)) = stack.pop() {
            let distance = f.distance(voxels(&levels[k], k, b, n0));
            if k == allowed[0] || f.level(distance, allowed) >= k {
                leaves.push((k, b));
                continue;
            }
            let nb = levels[k - 1].bricks();
            for c in 0..8 {
                let child = [0, 1, 2].map(|a| 2 * b[a] + ((c >> (2 - a)) & 1));
                if (0..3).all(|a| child[a] < nb[a]) {
                    stack.push((k - 1, child));
                }
            }
        }
        Cut::from_leaves(levels, &leaves)
    }

    fn from_leaves(levels: &[BrickGrid], leaves: &[(usize, [usize; 3])]) -> Cut {
        let kmin = leaves.iter().map(|l| l.0).min().unwrap_or(0);
        let kmax = leaves.iter().map(|l| l.0).max().unwrap_or(0);
        let bricks = levels[kmin].bricks();
        let mut leaf = vec![0u8; levels[kmin].brick_count()];
        let mut cells = vec![0u64; kmax - kmin + 1];
        for &(k, b) in leaves {
            cells[k - kmin] += 1;
            let s = 1usize << (k - kmin);
            let r = [0, 1, 2].map(|a| b[a] * s..((b[a] + 1) * s).min(bricks[a]));
            for i in r[0].clone() {
                for j in r[1].clone() {
                    for l in r[2].clone() {
                        leaf[(i * bricks[1] + j) * bricks[2] + l] = (k - kmin) as u8;
                    }
                }
            }
        }
        Cut {
            kmin,
            bricks,
            cell: [0.0; 3],
            leaf,
            cells,
        }
    }

    /// Sets the world size of a level-0 voxel (cells' boxes follow from it).
    pub fn with_spacing(mut self, brick: usize, spacing: V3) -> Cut {
        self.cell = spacing.map(|s| (brick << self.kmin) as f64 * s);
        self
    }

    /// The levels drawn, from `kmin` up.
    pub fn views(&self) -> usize {
        self.cells.len()
    }

    /// Each cell once: its level (less `kmin`) and its brick of that level.
    pub fn cells(&self) -> impl Iterator<Item = (usize, [usize; 3])> + '_ {
        (0..self.leaf.len()).filter_map(move |i| {
            let b = unflatten(i, self.bricks);
            let view = self.leaf[i] as usize;
            let m = (1usize << view) - 1;
            b.iter()
                .all(|x| x & m == 0)
                .then(|| (view, b.map(|x| x >> view)))
        })
    }

    /// The cell holding world point `p`, nudged along the ray's direction `d` by [`nudge`] (so
    /// that a ray at a cell's face gets the cell it enters).
    pub fn cell_at(&self, p: V3, d: V3, eps: f64) -> Cell {
        let i = [0, 1, 2].map(|a| {
            // WGSL's sign(): 0 for 0.
            let sign = if d[a] > 0.0 {
                1.0
            } else if d[a] < 0.0 {
                -1.0
            } else {
                0.0
            };
            let q = p[a] + nudge(eps, p[a]) * sign;
            ((q / self.cell[a]).floor().max(0.0) as usize).min(self.bricks[a] - 1)
        });
        let view = self.leaf[(i[0] * self.bricks[1] + i[1]) * self.bricks[2] + i[2]] as usize;
        let s = (1usize << view) as f64;
        let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
        for a in 0..3 {
            let size = self.cell[a] * s;
            let b = (i[a] >> view) as f64;
            lo[a] = b * size;
            hi[a] = (b + 1.0) * size;
        }
        Cell { view, lo, hi }
    }
}

impl Cell {
    /// Where a ray from `eye` along `d` leaves the cell.
    pub fn exit(&self, eye: V3, d: V3) -> f64 {
        let mut t = f64::INFINITY;
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                continue;
            }
            let face = if d[a] > 0.0 { self.hi[a] } else { self.lo[a] };
            t = t.min((face - eye[a]) / d[a]);
        }
        t
    }
}

/// Of a coordinate, the part of its magnitude added to a nudge: 2^-20, eight f32 ulps, so that
/// the shader's nudges move a point in f32 too, however far from the origin it is.
const RELATIVE: f64 = 1.0 / (1u64 << 20) as f64;

/// How far to nudge coordinate (or ray parameter) `x`: `eps`, and enough to move it in f32.
pub(super) fn nudge(eps: f64, x: f64) -> f64 {
    eps + x.abs() * RELATIVE
}

/// A brick's grid index from its C-order number.
pub(super) fn unflatten(flat: usize, n: [usize; 3]) -> [usize; 3] {
    [flat / (n[1] * n[2]), (flat / n[2]) % n[1], flat % n[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pyramid(mut shape: [usize; 3], brick: usize) -> Vec<BrickGrid> {
        let mut levels = vec![BrickGrid::new(shape, brick)];
        while shape.iter().any(|&n| n > brick) {
            shape = shape.map(|n| n.div_ceil(2));
            levels.push(BrickGrid::new(shape, brick));
        }
        levels
    }

    #[test]
    fn cells_cover_every_voxel_once_at_the_coarsest_level_their_footprint_admits() {
        let levels = pyramid([150, 90, 200], 16);
        let spacing = [1.0, 1.0, 0.5];
        let f = Footprint {
            eye: [-20.0, 45.0, 50.0],
            spacing,
            pixel: 0.05,
            quality: 1.0,
        };
        let top = levels.len() - 1;
        let cut = Cut::by_footprint(&levels, &f, [0, top]).with_spacing(16, spacing);
        assert!(
            cut.views() >= 3,
            "near and far drawn alike: {:?}",
            cut.cells
        );
        // Every level-0 voxel in exactly one cell: the cells' volumes add up.
        let n0 = levels[0].shape;
        // The distance from the eye to a box, written apart from `Footprint::distance`.
        let nearest = |v: [[usize; 2]; 3]| {
            let mut d2 = 0.0;
            for a in 0..3 {
                let (lo, hi) = (v[a][0] as f64 * spacing[a], v[a][1] as f64 * spacing[a]);
                let x = f.eye[a];
                let g = if x < lo {
                    lo - x
                } else if x > hi {
                    x - hi
                } else {
                    0.0
                };
                d2 += g * g;
            }
            d2.sqrt()
        };
        let mut covered = 0usize;
        let mut seen = std::collections::HashSet::new();
        for i in 0..cut.leaf.len() {
            let b = unflatten(i, cut.bricks);
            let view = cut.leaf[i] as usize;
            let k = cut.kmin + view;
            let parent = b.map(|x| x >> view);
            if seen.insert((k, parent)) {
                let v = voxels(&levels[k], k, parent, n0);
                covered += (0..3).map(|a| v[a][1] - v[a][0]).product::<usize>();
                // The rule: the cell's level is admitted at its nearest point, its parent's not.
                let want = f.level(nearest(v), [0, top]);
                assert!(want >= k || k == 0, "cell {k} {parent:?} too coarse");
                if k < top {
                    let up = parent.map(|x| x / 2);
                    let pv = voxels(&levels[k + 1], k + 1, up, n0);
                    let pd = nearest(pv);
                    assert!(
                        f.level(pd, [0, top]) < k + 1,
                        "cell {k} {parent:?} too fine"
                    );
                }
            }
        }
        assert_eq!(covered, n0.iter().product::<usize>());
        assert_eq!(seen.len() as u64, cut.cells.iter().sum::<u64>());
    }

    #[test]
    fn the_cell_at_a_face_is_the_one_the_ray_enters() {
        let levels = pyramid([64, 64, 64], 16);
        let cut = Cut::uniform(&levels, 0).with_spacing(16, [1.0; 3]);
        assert_eq!(cut.cells, vec![64]);
        let c = cut.cell_at([16.0, 5.0, 5.0], [1.0, 0.0, 0.0], 1e-3);
        assert_eq!((c.lo[0], c.hi[0]), (16.0, 32.0));
        let c = cut.cell_at([16.0, 5.0, 5.0], [-1.0, 0.0, 0.0], 1e-3);
        assert_eq!((c.lo[0], c.hi[0]), (0.0, 16.0));
        assert_eq!(c.exit([16.0, 5.0, 5.0], [-1.0, 0.0, 0.0]), 16.0);
        let coarse = Cut::uniform(&levels, 1).with_spacing(16, [1.0; 3]);
        let c = coarse.cell_at([40.0, 5.0, 5.0], [1.0, 0.0, 0.0], 1e-3);
        assert_eq!((c.view, c.lo[0], c.hi[0]), (0, 32.0, 64.0));
    }
}
