//! The LOD pyramid built during ingest: coarse columns assembled from their children's halves.
//!
//! A level-k column (ci, cj) covers level k−1 columns (2ci + a, 2cj + b), a, b ∈ {0, 1}, those
//! that exist. Each child, once complete, is halved and placed in its quadrant of the parent;
//! when the last child arrives the parent is complete. Children arrive in Morton order, so at
//! any time only a few parents per level are pending.

use std::collections::HashMap;

use ndarray::{s, Array3};

use bricks::BrickGrid;

struct Partial {
    data: Array3<f32>,
    remaining: usize,
}

/// Pending coarse columns.
pub struct Pyramid {
    levels: Vec<BrickGrid>,
    pending: HashMap<(usize, [usize; 2]), Partial>,
}

impl Pyramid {
    pub fn new(levels: Vec<BrickGrid>) -> Pyramid {
        Pyramid {
            levels,
            pending: HashMap::new(),
        }
    }

    /// The children of level-k column `parent` that exist at level k−1.
    pub fn children(&self, k: usize, parent: [usize; 2]) -> Vec<[usize; 2]> {
        let [ni, nj, _] = self.levels[k - 1].bricks();
        let mut out = Vec::new();
        for a in 0..2 {
            for b in 0..2 {
                let c = [2 * parent[0] + a, 2 * parent[1] + b];
                if c[0] < ni && c[1] < nj {
                    out.push(c);
                }
            }
        }
        out
    }

    /// Places `halved` (child column `child` of level k−1, halved) into its parent at level k.
    /// Returns the parent and its voxels when this was its last child.
    pub fn feed(
        &mut self,
        k: usize,
        child: [usize; 2],
        halved: Array3<f32>,
    ) -> Option<([usize; 2], Array3<f32>)> {
        let parent = [child[0] / 2, child[1] / 2];
        let grid = self.levels[k];
        let remaining = self.children(k, parent).len();
        let entry = self.pending.entry((k, parent)).or_insert_with(|| {
            let e = grid.extent([parent[0], parent[1], 0]);
            Partial {
                data: Array3::from_elem(
                    [e[0].1 - e[0].0, e[1].1 - e[1].0, grid.shape[2]],
                    f32::NAN,
                ),
                remaining,
            }
        });
        let half = grid.brick / 2;
        let (oi, oj) = ((child[0] % 2) * half, (child[1] % 2) * half);
        let (hi, hj) = (halved.shape()[0], halved.shape()[1]);
        entry
            .data
            .slice_mut(s![oi..oi + hi, oj..oj + hj, ..])
            .assign(&halved);
        entry.remaining -= 1;
        if entry.remaining == 0 {
            let done = self.pending.remove(&(k, parent)).expect("present");
            return Some((parent, done.data));
        }
        None
    }

    /// Coarse columns still waiting for children.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

/// How many of each column's level-0 descendants are done, per level: for resuming.
pub struct Progress {
    /// (level, column) → (descendants done, descendants in all).
    counts: HashMap<(usize, [usize; 2]), (usize, usize)>,
}

impl Progress {
    /// From the level-0 columns in order and how many of them are done.
    pub fn new(levels: usize, order: &[[usize; 2]], done: usize) -> Progress {
        let mut counts: HashMap<(usize, [usize; 2]), (usize, usize)> = HashMap::new();
        for (n, c) in order.iter().enumerate() {
            for k in 0..levels {
                let e = counts.entry((k, [c[0] >> k, c[1] >> k])).or_default();
                e.1 += 1;
                if n < done {
                    e.0 += 1;
                }
            }
        }
        Progress { counts }
    }

    pub fn is_complete(&self, k: usize, column: [usize; 2]) -> bool {
        self.counts.get(&(k, column)).is_some_and(|&(d, t)| d == t)
    }

    /// Level-k columns with some but not all descendants done.
    pub fn partial(&self, k: usize) -> Vec<[usize; 2]> {
        let mut v: Vec<[usize; 2]> = self
            .counts
            .iter()
            .filter(|((l, _), (d, t))| *l == k && *d > 0 && d < t)
            .map(|((_, c), _)| *c)
            .collect();
        v.sort();
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::columns::columns_in_order;
    use bricks::halve;

    #[test]
    fn assembled_parents_equal_halving_the_whole_level() {
        let shape = [37, 21, 10];
        let level0 = Array3::from_shape_fn(shape, |(x, y, z)| (x * 100 + y * 10 + z) as f32);
        let grid = BrickGrid::new(shape, 16);
        let levels = grid.levels();
        let mut pyramid = Pyramid::new(levels.clone());
        let mut level1 = Array3::from_elem(levels[1].shape, f32::NAN);
        for c in columns_in_order(&grid) {
            let e = grid.extent([c[0], c[1], 0]);
            let col = level0.slice(s![e[0].0..e[0].1, e[1].0..e[1].1, ..]);
            if let Some((p, data)) = pyramid.feed(1, c, halve(col)) {
                let pe = levels[1].extent([p[0], p[1], 0]);
                level1
                    .slice_mut(s![pe[0].0..pe[0].1, pe[1].0..pe[1].1, ..])
                    .assign(&data);
            }
        }
        assert_eq!(pyramid.pending(), 0);
        assert_eq!(level1, halve(level0.view()));
    }

    #[test]
    fn progress_counts_descendants() {
        let grid = BrickGrid::new([64, 64, 16], 16);
        let order = columns_in_order(&grid);
        let p = Progress::new(3, &order, 6);
        assert!(p.is_complete(1, [0, 0]));
        assert_eq!(p.partial(1), vec![[0, 1]]);
        assert_eq!(p.partial(2), vec![[0, 0]]);
    }
}
