//! Each brick's lower faces, stored beside its level, and bricks with the one-voxel apron that
//! trilinear samples read.
//!
//! A trilinear sample whose cell starts in a brick reads, near the brick's upper faces, the
//! first voxels of its upper neighbours (up to seven of them). Without them at hand a reader
//! decodes whole neighbours for one plane each: on a sparse transfer function, several times
//! the bricks that hold anything visible. So every brick's three lower planes are written with
//! it, at `/{volume}/brick_faces/{k}` (a sharded array of the level's encoding and codec: per
//! brick one inner chunk of `3·brick²` values, a column of bricks one shard), and
//! [`with_apron`] assembles a brick and its apron from its neighbours' faces.
//!
//! The planes of a brick of `b`³ (C order, `[i][j][k]`), in order: `i = 0` (`[j][k]`), `j = 0`
//! (`[i][k]`), `k = 0` (`[i][j]`), each `b × b` with the fill value outside the volume. A
//! brick none of whose faces holds a valid voxel has no stored faces.

use std::sync::Arc;

use ndarray::{s, Array3};

use crate::error::Result;
use crate::grid::{BrickGrid, BrickIndex};
use crate::volume::{Part, Volume};

/// The group under a volume holding its levels' faces.
pub const FACES: &str = "brick_faces";

/// The array attribute `faces` says how an inner chunk is laid out.
pub const LAYOUT: &str = "per brick of b³ (C order [i][j][k]): its planes i = 0 ([j][k]), \
                          j = 0 ([i][k]) and k = 0 ([i][j]), each b × b";

/// The node path of level `k`'s faces of volume `name`.
pub fn faces_path(name: &str, k: usize) -> String {
    format!("/{name}/{FACES}/{k}")
}

/// Values of one brick's faces.
pub fn face_values(brick: usize) -> usize {
    3 * brick * brick
}

/// Appends the lower faces of a brick of `b`³ values (C order) to `out`.
pub fn lower_faces<T: Copy>(values: &[T], b: usize, out: &mut Vec<T>) {
    let n2 = b * b;
    out.extend_from_slice(&values[..n2]);
    for i in 0..b {
        out.extend_from_slice(&values[i * n2..i * n2 + b]);
    }
    out.extend(values.iter().step_by(b).copied());
}

impl Volume {
    /// Whether `level` has stored faces (stores written before them have none).
    pub fn has_faces(&self, level: usize) -> bool {
        self.faces.get(level).is_some_and(Option::is_some)
    }

    /// Brick `b`'s lower faces (`[plane][row][column]`, the layout above), `None` where none
    /// is stored (no valid voxel on them). An error where the level has no faces.
    pub fn read_faces(&self, level: usize, b: BrickIndex) -> Result<Option<Array3<f32>>> {
        let n = self.check_level(level)?.brick;
        let Some(encoded) = self.encoded((level, Part::Faces), b)? else {
            return Ok(None);
        };
        let values = self.decode(level, b, encoded, face_values(n))?;
        Array3::from_shape_vec([3, n, n], values)
            .map(Some)
            .map_err(|e| self.corrupt(level, b, e))
    }
}

/// Brick `index` of `grid` (`own`: its voxels, its extent's shape) with its apron: one voxel
/// more along each axis where it has an upper neighbour, those voxels from the neighbours'
/// faces (`faces_of(neighbour)`; `None`: no valid voxel on them), NaN where invalid.
pub fn with_apron(
    grid: &BrickGrid,
    index: BrickIndex,
    own: &Array3<f32>,
    mut faces_of: impl FnMut(BrickIndex) -> Result<Option<Arc<Array3<f32>>>>,
) -> Result<Array3<f32>> {
    let n = grid.bricks();
    let s = [own.shape()[0], own.shape()[1], own.shape()[2]];
    let upper = [0, 1, 2].map(|a| index[a] + 1 < n[a]);
    let dims = [0, 1, 2].map(|a| s[a] + upper[a] as usize);
    let mut out = Array3::from_elem(dims, f32::NAN);
    out.slice_mut(s![..s[0], ..s[1], ..s[2]]).assign(own);
    for d in (1..8).map(|c| [c >> 2, (c >> 1) & 1, c & 1]) {
        if (0..3).any(|a| d[a] == 1 && !upper[a]) {
            continue;
        }
        let Some(faces) = faces_of([0, 1, 2].map(|a| index[a] + d[a]))? else {
            continue;
        };
        // The neighbour's plane across its first offset axis; the other two axes, in order,
        // index it (at 0 along an offset axis, else along the brick's own extent).
        let p = (0..3).find(|&a| d[a] == 1).expect("an offset");
        let (q, r) = match p {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let plane = faces.index_axis(ndarray::Axis(0), p);
        let span = |a: usize| if d[a] == 1 { 0..1 } else { 0..s[a] };
        for x in span(q) {
            for y in span(r) {
                let mut at = [0; 3];
                at[p] = s[p];
                at[q] = if d[q] == 1 { s[q] } else { x };
                at[r] = if d[r] == 1 { s[r] } else { y };
                out[at] = plane[[x, y]];
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level's voxels, its bricks' faces taken as the writer takes them, and every brick
    /// with its apron equal to the level's voxels over the brick and one voxel more.
    #[test]
    fn aprons_from_faces_equal_the_voxels_they_stand_for() {
        let grid = BrickGrid::new([20, 16, 9], 16);
        let voxel = |p: [usize; 3]| (p[0] * 1000 + p[1] * 31 + p[2]) as f32;
        let b = grid.brick;
        let n = grid.bricks();
        let brick_values = |idx: BrickIndex| {
            let mut v = vec![f32::NAN; b * b * b];
            for (m, x) in v.iter_mut().enumerate() {
                let p = [
                    idx[0] * b + m / (b * b),
                    idx[1] * b + m / b % b,
                    idx[2] * b + m % b,
                ];
                if (0..3).all(|a| p[a] < grid.shape[a]) {
                    *x = voxel(p);
                }
            }
            v
        };
        for i in 0..n[0] {
            for j in 0..n[1] {
                for k in 0..n[2] {
                    let idx = [i, j, k];
                    let e = grid.extent(idx);
                    let own = Array3::from_shape_fn(
                        [e[0].1 - e[0].0, e[1].1 - e[1].0, e[2].1 - e[2].0],
                        |(x, y, z)| voxel([e[0].0 + x, e[1].0 + y, e[2].0 + z]),
                    );
                    let apron = with_apron(&grid, idx, &own, |nb| {
                        let mut f = Vec::new();
                        lower_faces(&brick_values(nb), b, &mut f);
                        Ok(Some(Arc::new(
                            Array3::from_shape_vec([3, b, b], f).unwrap(),
                        )))
                    })
                    .unwrap();
                    for ((x, y, z), &v) in apron.indexed_iter() {
                        let p = [e[0].0 + x, e[1].0 + y, e[2].0 + z];
                        assert_eq!(v, voxel(p), "brick {idx:?} at {p:?}");
                    }
                    let want = [0, 1, 2].map(|a| (e[a].1 + 1).min(grid.shape[a]) - e[a].0);
                    assert_eq!(apron.shape(), want, "brick {idx:?}");
                }
            }
        }
    }
}
