//! Brick grids: how a volume of a given shape is cut into cubic bricks, level by level.
//!
//! Level 0 is the volume itself; level k+1 halves every axis of level k (rounding up, so a
//! partial edge keeps its voxels), down to the first level that fits in one brick.

/// Index of a brick in its level's grid: (inline, crossline, sample) brick coordinates.
pub type BrickIndex = [usize; 3];

/// The brick grid of one level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BrickGrid {
    /// Voxels along each axis.
    pub shape: [usize; 3],
    /// Edge length of a brick (a power of two, 16 to 256).
    pub brick: usize,
}

impl BrickGrid {
    pub fn new(shape: [usize; 3], brick: usize) -> BrickGrid {
        BrickGrid { shape, brick }
    }

    /// Bricks along each axis.
    #[inline]
    pub fn bricks(&self) -> [usize; 3] {
        self.shape.map(|n| n.div_ceil(self.brick))
    }

    pub fn brick_count(&self) -> usize {
        self.bricks().iter().product()
    }

    /// Voxel origin of a brick.
    pub fn origin(&self, b: BrickIndex) -> [usize; 3] {
        b.map(|i| i * self.brick)
    }

    /// The voxels a brick covers inside the volume: (start, end) per axis; edge bricks are
    /// partial.
    pub fn extent(&self, b: BrickIndex) -> [(usize, usize); 3] {
        let o = self.origin(b);
        [0, 1, 2].map(|a| (o[a], (o[a] + self.brick).min(self.shape[a])))
    }

    /// The grid of the next coarser level.
    pub fn coarser(&self) -> BrickGrid {
        BrickGrid {
            shape: self.shape.map(|n| n.div_ceil(2)),
            brick: self.brick,
        }
    }

    /// Whether the whole level fits in one brick.
    pub fn fits_one_brick(&self) -> bool {
        self.shape.iter().all(|&n| n <= self.brick)
    }

    /// Every level from this one down to the first that fits one brick.
    pub fn levels(&self) -> Vec<BrickGrid> {
        let mut out = vec![*self];
        while !out.last().expect("non-empty").fits_one_brick() {
            let next = out.last().expect("non-empty").coarser();
            out.push(next);
        }
        out
    }

    /// Every brick index, in C order.
    pub fn all_bricks(&self) -> impl Iterator<Item = BrickIndex> {
        let [a, b, c] = self.bricks();
        (0..a).flat_map(move |i| (0..b).flat_map(move |j| (0..c).map(move |k| [i, j, k])))
    }
}

/// Whether `n` is a brick size this crate accepts: a power of two from 16 to 256.
pub fn valid_brick_size(n: usize) -> bool {
    n.is_power_of_two() && (16..=256).contains(&n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_halve_down_to_one_brick() {
        let g = BrickGrid::new([400, 300, 1500], 64);
        let shapes: Vec<[usize; 3]> = g.levels().iter().map(|l| l.shape).collect();
        assert_eq!(
            shapes,
            vec![
                [400, 300, 1500],
                [200, 150, 750],
                [100, 75, 375],
                [50, 38, 188],
                [25, 19, 94],
                [13, 10, 47]
            ]
        );
        assert_eq!(g.bricks(), [7, 5, 24]);
        assert_eq!(g.extent([6, 4, 23]), [(384, 400), (256, 300), (1472, 1500)]);
        assert_eq!(BrickGrid::new([10, 10, 10], 16).levels().len(), 1);
    }
}
