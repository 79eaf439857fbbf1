//! Writing a volume's levels: the LOD pyramid built from columns of its base level, per-brick
//! statistics, and the histogram — shared by every stage that stores a volume (ingest,
//! occlusion, attributes).
//!
//! A level-k column (ci, cj) covers level k−1 columns (2ci + a, 2cj + b), a, b ∈ {0, 1}, those
//! that exist. Each child, once complete, is halved and placed in its quadrant of the parent;
//! when the last child arrives the parent is complete. Children that arrive in Morton order
//! keep only a few parents per level pending.

use std::collections::{HashMap, HashSet};
use std::sync::Mutex;

use ndarray::{s, Array3};
use rayon::prelude::*;
use serde_json::json;

use bricks::lod::{add_to_faces, NO_FACES};
use bricks::{halve, BrickError, BrickGrid, BrickStats, PlainSpec, ShardWrite, Store, Volume};

use super::names;
use crate::util::per_thread::PerThread;
use crate::util::stats::{StatsAccumulator, DEFAULT_PERCENTILES};

/// Interleaves the bits of (i, j): the Morton code. A level-k parent's code is a level-0 code
/// shifted right by 2k, so visiting level-0 columns by code completes parents in code order.
pub fn morton(i: usize, j: usize) -> u64 {
    let spread = |mut v: u64| {
        v &= 0xFFFF_FFFF;
        v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
        v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        (v | (v << 1)) & 0x5555_5555_5555_5555
    };
    spread(i as u64) << 1 | spread(j as u64)
}

/// The columns (ci, cj) of a grid in Morton order.
pub fn columns_in_order(grid: &BrickGrid) -> Vec<[usize; 2]> {
    let [ni, nj, _] = grid.bricks();
    let mut cols: Vec<[usize; 2]> = (0..ni).flat_map(|i| (0..nj).map(move |j| [i, j])).collect();
    cols.sort_by_key(|c| morton(c[0], c[1]));
    cols
}

struct Partial {
    data: Array3<f32>,
    remaining: usize,
}

/// Pending coarse columns.
pub struct Pyramid {
    levels: Vec<BrickGrid>,
    pending: HashMap<(usize, [usize; 2]), Partial>,
    /// Per level, the columns that will arrive (None: all of them).
    needed: Option<Vec<HashSet<[usize; 2]>>>,
    /// The last level built: halves fed above it are dropped.
    top: usize,
}

impl Pyramid {
    pub fn new(levels: Vec<BrickGrid>) -> Pyramid {
        let top = levels.len().saturating_sub(1);
        Pyramid {
            levels,
            pending: HashMap::new(),
            needed: None,
            top,
        }
    }

    /// This pyramid built only up to level `top` (a task's block, whose coarser columns take
    /// children from other blocks): halves fed above it are dropped.
    pub fn up_to(mut self, top: usize) -> Pyramid {
        self.top = top.min(self.top);
        self
    }

    /// A pyramid above level `base` of which only `columns` will be fed (a region): a coarse
    /// column waits for its children among those, and no others.
    pub fn for_columns(levels: Vec<BrickGrid>, base: usize, columns: &[[usize; 2]]) -> Pyramid {
        let mut needed = vec![HashSet::new(); levels.len()];
        needed[base] = columns.iter().copied().collect();
        for k in base + 1..levels.len() {
            needed[k] = needed[k - 1].iter().map(|c| [c[0] / 2, c[1] / 2]).collect();
        }
        let top = levels.len().saturating_sub(1);
        Pyramid {
            levels,
            pending: HashMap::new(),
            needed: Some(needed),
            top,
        }
    }

    /// The children of level-k column `parent` that exist at level k−1.
    pub fn children(&self, k: usize, parent: [usize; 2]) -> Vec<[usize; 2]> {
        let [ni, nj, _] = self.levels[k - 1].bricks();
        let mut out = Vec::new();
        for a in 0..2 {
            for b in 0..2 {
                let c = [2 * parent[0] + a, 2 * parent[1] + b];
                let wanted = self.needed.as_ref().is_none_or(|n| n[k - 1].contains(&c));
                if c[0] < ni && c[1] < nj && wanted {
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
        if k > self.top {
            return None;
        }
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

/// Brick statistics of one column, brick by brick down the samples (trace by trace, over
/// contiguous segments).
pub fn column_stats(grid: &BrickGrid, voxels: ndarray::ArrayView3<f32>) -> Vec<BrickStats> {
    let b = grid.brick;
    let mut stats = vec![BrickStats::EMPTY; grid.bricks()[2]];
    let mut faces = vec![NO_FACES; stats.len()];
    let mut bins = Vec::with_capacity(b);
    for (i, plane) in voxels.outer_iter().enumerate() {
        for (j, trace) in plane.outer_iter().enumerate() {
            let t = trace.to_slice().expect("standard layout");
            for ((s, f), segment) in stats.iter_mut().zip(&mut faces).zip(t.chunks(b)) {
                let seg = segment_stats(segment, &mut bins, None);
                add_to_faces(f, (i, j), [seg.min, seg.max], segment[0]);
                *s = s.merge(seg);
            }
        }
    }
    for (s, f) in stats.iter_mut().zip(faces) {
        s.faces = Some(f);
    }
    stats
}

/// Statistics of brick z of a column whose extent is `extent` (inlines, crosslines, samples),
/// from the brick's values (brick³, C order), its valid voxels added to `acc` as well: the
/// segments and arithmetic of [`column_stats`], each segment's moments taken once for both.
/// `valid[x·n + y]` is set to whether trace (x, y) of the brick is wholly valid (for
/// [`bricks::halve_brick_known`]).
pub fn brick_stats_into(
    (brick, n, z): (&[f32], usize, usize),
    extent: [usize; 3],
    acc: &mut StatsAccumulator,
    valid: &mut Vec<bool>,
) -> BrickStats {
    let len = extent[2].saturating_sub(z * n).min(n);
    valid.clear();
    valid.resize(n * n, false);
    let mut stats = BrickStats::EMPTY;
    let mut faces = NO_FACES;
    let mut bins = Vec::with_capacity(len);
    for i in 0..extent[0] {
        for j in 0..extent[1] {
            let segment = &brick[(i * n + j) * n..][..len];
            let s = segment_stats(segment, &mut bins, Some(&mut *acc));
            valid[i * n + j] = len == n && s.valid == n as u64;
            add_to_faces(&mut faces, (i, j), [s.min, s.max], segment[0]);
            stats = stats.merge(s);
        }
    }
    stats.faces = Some(faces);
    stats
}

/// One trace segment's statistics (valid voxels only), also added to `acc` if given; `bins`
/// is a buffer for the segment's histogram bins. Resume rebuilds statistics with this too, so
/// that they equal those taken while ingesting.
fn segment_stats(
    segment: &[f32],
    bins: &mut Vec<u32>,
    acc: Option<&mut StatsAccumulator>,
) -> BrickStats {
    bins.resize(segment.len(), 0);
    let Some((sum, sum_sq, min, max)) = crate::util::stats::moments_and_bins(segment, bins) else {
        if let Some(acc) = acc {
            let valid: Vec<f32> = segment.iter().copied().filter(|v| !v.is_nan()).collect();
            acc.add(&valid);
        }
        return BrickStats::of(segment.iter().copied());
    };
    if let Some(acc) = acc {
        acc.add_binned(bins, sum, sum_sq, min, max);
    }
    BrickStats {
        min,
        max,
        valid: segment.len() as u64,
        sum,
        faces: None,
    }
}

/// Feeds halved children into level `k` and writes every parent they complete (in parallel),
/// then carries those parents' halves up. The pyramid is locked only while fed, so that
/// several writers (ingest's workers) can climb it at once. `how`: how each parent's shard is
/// written.
pub fn cascade(
    volume: &Volume,
    pyramid: &Mutex<Pyramid>,
    mut children: Vec<([usize; 2], Array3<f32>)>,
    (first_level, how): (usize, ShardWrite),
) -> Result<(), BrickError> {
    let levels = volume.levels().len();
    for k in first_level..levels {
        let completed: Vec<([usize; 2], Array3<f32>)> = {
            let mut pyramid = pyramid.lock().unwrap_or_else(|p| p.into_inner());
            children
                .into_iter()
                .filter_map(|(c, h)| pyramid.feed(k, c, h))
                .collect()
        };
        children = completed
            .into_par_iter()
            .map(|(p, mut data)| {
                // Halved as stored, so that the next level is built from what reads back.
                volume.write_column_stored(k, p, &mut data, how)?;
                Ok((p, halve(data.view())))
            })
            .collect::<Result<_, BrickError>>()?;
        if children.is_empty() {
            break;
        }
    }
    Ok(())
}

/// Per-thread histogram accumulators (4 MiB each), merged at the end.
#[derive(Default)]
pub struct Histograms(PerThread<StatsAccumulator>);

impl Histograms {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add(&self, voxels: ndarray::ArrayView3<f32>) {
        self.0.with(StatsAccumulator::new, |acc| {
            let mut valid = Vec::new();
            for trace in voxels.rows() {
                let t = trace.as_slice().expect("contiguous");
                // Invalid voxels (NaN: missing traces, NaN/Inf samples) are left out of the counts.
                if t.iter().any(|v| v.is_nan()) {
                    valid.clear();
                    valid.extend(t.iter().copied().filter(|v| !v.is_nan()));
                    acc.add(&valid);
                } else {
                    acc.add(t);
                }
            }
        })
    }

    /// Runs `f` on this thread's accumulator.
    pub fn with<R>(&self, f: impl FnOnce(&mut StatsAccumulator) -> R) -> R {
        self.0.with(StatsAccumulator::new, f)
    }

    pub fn total(self) -> StatsAccumulator {
        let mut total = StatsAccumulator::new();
        for a in self.0.into_values() {
            total.merge(&a);
        }
        total
    }
}

/// Writes per-brick statistics of levels `base..` (from `base_stats`, level `base`'s bricks;
/// coarse bricks merge their children) and the volume's histogram with its summary under
/// `NAME/brick_stats/k` and `NAME/histogram`; returns (bricks stored, bricks empty) over those
/// levels.
pub fn write_statistics(
    store: &Store,
    volume: &Volume,
    base: usize,
    base_stats: Array3<BrickStats>,
    total: &StatsAccumulator,
) -> Result<(u64, u64), BrickError> {
    let levels = volume.levels();
    let name = volume.name();
    let mut per_level: Vec<Array3<BrickStats>> = vec![base_stats];
    for l in &levels[base + 1..] {
        let prev = per_level.last().expect("level 0");
        let ps = prev.shape().to_vec();
        per_level.push(Array3::from_shape_fn(l.bricks(), |(i, j, k)| {
            let mut s = BrickStats::EMPTY;
            for a in 2 * i..(2 * i + 2).min(ps[0]) {
                for b in 2 * j..(2 * j + 2).min(ps[1]) {
                    for c in 2 * k..(2 * k + 2).min(ps[2]) {
                        s = s.merge(prev[[a, b, c]]);
                    }
                }
            }
            s
        }));
    }
    let (mut stored, mut empty) = (0, 0);
    for (k, st) in (base..).zip(&per_level) {
        let mut flat = Vec::with_capacity(st.len() * 4);
        for s in st.iter() {
            let none = s.valid == 0;
            flat.extend([
                if none { f64::NAN } else { s.min as f64 },
                if none { f64::NAN } else { s.max as f64 },
                s.valid as f64,
                s.sum,
            ]);
            if none {
                empty += 1;
            } else {
                stored += 1;
            }
        }
        let attrs = json!({"fields": ["min", "max", "valid", "sum"], "note": format!("coarse bricks: statistics of the level-{base} voxels below them")});
        write_per_brick(
            store,
            &names::brick_stats(name, k),
            k,
            st.shape(),
            4,
            flat,
            f64::NAN,
            attrs,
        )?;
        write_reach(store, name, k, st)?;
    }
    let summary = total.finish(&DEFAULT_PERCENTILES);
    let attrs = json!({
        "encoding": "order-preserving f32 bits >> 13 (sign, exponent, 10 mantissa bits), 2^19 bins",
        "statistics": summary,
    });
    let path = names::histogram(name);
    let histogram = total.histogram();
    let spec = PlainSpec {
        path: &path,
        shape: &[histogram.len()],
        chunks: &[65536],
        dims: &["histogram_bin"],
        attrs: attrs.as_object().cloned().unwrap_or_default(),
    };
    store.write_plain(&spec, histogram, 0u64)?;
    Ok((stored, empty))
}

/// Per brick, the range of every voxel its trilinear samples read: its own voxels and its
/// upper neighbours' lower faces (exact where the faces are known, at the level computed from
/// voxels; coarser bricks stand for their faces with their whole range). NaN: nothing valid.
pub fn reach_ranges(st: &Array3<BrickStats>) -> Vec<[f32; 2]> {
    let n = st.shape().to_vec();
    let mut out = Vec::with_capacity(st.len());
    for ((i, j, k), own) in st.indexed_iter() {
        let mut r = if own.valid > 0 {
            [own.min, own.max]
        } else {
            [f32::INFINITY, f32::NEG_INFINITY]
        };
        for c in 1..8usize {
            let at = [i + (c >> 2), j + ((c >> 1) & 1), k + (c & 1)];
            if at[0] < n[0] && at[1] < n[1] && at[2] < n[2] {
                let nb = &st[at];
                if nb.valid > 0 {
                    let f = nb.face(c);
                    r = [r[0].min(f[0]), r[1].max(f[1])];
                }
            }
        }
        out.push(if r[0] <= r[1] { r } else { [f32::NAN; 2] });
    }
    out
}

/// Writes `NAME/brick_reach/k` ([`reach_ranges`]).
fn write_reach(
    store: &Store,
    name: &str,
    k: usize,
    st: &Array3<BrickStats>,
) -> Result<(), BrickError> {
    let flat: Vec<f32> = reach_ranges(st).into_iter().flatten().collect();
    let attrs = json!({
        "fields": ["min", "max"],
        "note": "the range of every voxel a trilinear sample inside the brick reads: its own and its upper neighbours' first planes",
    });
    write_per_brick(
        store,
        &names::brick_reach(name, k),
        k,
        st.shape(),
        2,
        flat,
        f32::NAN,
        attrs,
    )
}

/// Writes `fields` values per brick of level `k` (`shape`: its bricks) as the plain array
/// `path`, of shape bricks × fields.
#[allow(clippy::too_many_arguments)]
fn write_per_brick<T: bricks::plain::PlainElement>(
    store: &Store,
    path: &str,
    k: usize,
    shape: &[usize],
    fields: usize,
    values: Vec<T>,
    fill: T,
    attrs: serde_json::Value,
) -> Result<(), BrickError> {
    let dims = [
        format!("brick_inline_{k}"),
        format!("brick_crossline_{k}"),
        format!("brick_sample_{k}"),
        "field".to_string(),
    ];
    let dims: Vec<&str> = dims.iter().map(String::as_str).collect();
    let spec = PlainSpec {
        path,
        shape: &[shape[0], shape[1], shape[2], fields],
        chunks: &[shape[0].min(64), shape[1].min(64), shape[2].min(64), fields],
        dims: &dims,
        attrs: attrs.as_object().cloned().unwrap_or_default(),
    };
    store.write_plain(&spec, values, fill)
}

/// Level-0 brick statistics of a volume from its columns' statistics (one per brick down the
/// column; columns not given stay empty).
pub fn stats_grid(
    grid: &BrickGrid,
    columns: impl IntoIterator<Item = ([usize; 2], Vec<BrickStats>)>,
) -> Array3<BrickStats> {
    let mut out = Array3::from_elem(grid.bricks(), BrickStats::EMPTY);
    for (c, s) in columns {
        for (k, s) in s.into_iter().enumerate().take(grid.bricks()[2]) {
            out[[c[0], c[1], k]] = s;
        }
    }
    out
}

/// Writes `/trace_mask` (inline × crossline, 1 where a trace is live).
pub fn write_trace_mask(store: &Store, grid: &BrickGrid, mask: Vec<u8>) -> Result<(), BrickError> {
    let chunk = (4 * grid.brick).min(4096);
    let spec = PlainSpec {
        path: "/trace_mask",
        shape: &[grid.shape[0], grid.shape[1]],
        chunks: &[chunk, chunk],
        dims: &["inline", "crossline"],
        attrs: serde_json::Map::new(),
    };
    store.write_plain(&spec, mask, 0u8)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
