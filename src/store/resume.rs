//! Picking up a volume whose writer was killed: which coarse columns its done base columns
//! complete ([`Progress`]), and the state rebuilt from what is stored: the done columns' brick
//! statistics and histogram counts ([`rebuild_columns`]) and the pyramid's pending coarse
//! columns ([`rebuild_pyramid`]). Statistics and histograms are exact and merge in any order, so
//! a resumed writer stores what an uninterrupted one would. Used by ingest and by every derived
//! volume written under a staging name.

use std::collections::HashMap;

use rayon::prelude::*;

use bricks::{halve, BrickError, BrickStats, Volume};

use super::levels::{column_stats, Histograms, Pyramid};

/// How many of each column's base-level descendants are done, per level.
pub struct Progress {
    /// (level, column) → (descendants done, descendants in all).
    counts: HashMap<(usize, [usize; 2]), (usize, usize)>,
}

impl Progress {
    /// From the columns of level `base` that will be written, in the order they are written,
    /// and how many of them are done; for the levels `base..levels`.
    pub fn new(levels: usize, base: usize, order: &[[usize; 2]], done: usize) -> Progress {
        let mut counts: HashMap<(usize, [usize; 2]), (usize, usize)> = HashMap::new();
        for (n, c) in order.iter().enumerate() {
            for k in base..levels {
                let up = k - base;
                let e = counts.entry((k, [c[0] >> up, c[1] >> up])).or_default();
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

/// Reads the stored columns `done` of `level` back (checksums verified), adds them to
/// `histograms`, and returns each one's brick statistics, in the order given.
pub fn rebuild_columns(
    volume: &Volume,
    level: usize,
    done: &[[usize; 2]],
    histograms: &Histograms,
) -> Result<Vec<Vec<BrickStats>>, BrickError> {
    let grid = volume.levels()[level];
    done.par_iter()
        .map(|&c| {
            let voxels = read_column(volume, level, c)?;
            histograms.add(voxels.view());
            Ok(column_stats(&grid, voxels.view()))
        })
        .collect()
}

/// Feeds `pyramid` the stored, complete children of every coarse column above `base` that the
/// first `done` columns of `order` leave partly done, so that the remaining columns complete
/// them as in an uninterrupted run.
pub fn rebuild_pyramid(
    volume: &Volume,
    base: usize,
    order: &[[usize; 2]],
    done: usize,
    pyramid: &mut Pyramid,
) -> Result<(), BrickError> {
    let levels = volume.levels().len();
    let progress = Progress::new(levels, base, order, done);
    for k in base + 1..levels {
        for parent in progress.partial(k) {
            for child in pyramid.children(k, parent) {
                if progress.is_complete(k - 1, child) {
                    let data = read_column(volume, k - 1, child)?;
                    let completed = pyramid.feed(k, child, halve(data.view()));
                    debug_assert!(
                        completed.is_none(),
                        "a partial parent cannot complete from stored children"
                    );
                }
            }
        }
    }
    Ok(())
}

/// Column `c` of `level`, every sample.
fn read_column(
    volume: &Volume,
    level: usize,
    c: [usize; 2],
) -> Result<ndarray::Array3<f32>, BrickError> {
    let g = volume.levels()[level];
    let e = g.extent([c[0], c[1], 0]);
    volume.read_region(
        level,
        [e[0].0, e[1].0, 0],
        [e[0].1 - e[0].0, e[1].1 - e[1].0, g.shape[2]],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::levels::columns_in_order;
    use bricks::BrickGrid;

    #[test]
    fn progress_counts_descendants() {
        let grid = BrickGrid::new([64, 64, 16], 16);
        let order = columns_in_order(&grid);
        let p = Progress::new(3, 0, &order, 6);
        assert!(p.is_complete(1, [0, 0]));
        assert_eq!(p.partial(1), vec![[0, 1]]);
        assert_eq!(p.partial(2), vec![[0, 0]]);
        assert!(!p.is_complete(2, [0, 0]));
    }

    #[test]
    fn progress_above_a_base_level() {
        // Level 1's columns of a 128² grid of 16-bricks: 4 × 4, parents at level 2 of 2 × 2.
        let grid = BrickGrid::new([64, 64, 16], 16);
        let order = columns_in_order(&grid);
        let p = Progress::new(4, 1, &order, 4);
        assert!(p.is_complete(1, order[3]));
        assert!(p.is_complete(2, [0, 0]));
        assert_eq!(p.partial(2), Vec::<[usize; 2]>::new());
        assert_eq!(p.partial(3), vec![[0, 0]]);
    }
}
