//! Resume bookkeeping for ingest's LOD pyramid (the pyramid itself is
//! [`crate::store::levels`]): which coarse columns are complete, or partly done, given how many
//! level-0 columns are stored.

use std::collections::HashMap;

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
    use bricks::BrickGrid;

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
