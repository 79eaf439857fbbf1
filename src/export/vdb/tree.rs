//! The shape of a `Tree_float_5_4_3` over an exported region, and its nodes' bytes.
//!
//! OpenVDB's float tree is a sorted root table of 4096³ internal nodes (32³ children each), of
//! 128³ internal nodes (16³ children), of 8³ leaves. A file stores the whole topology (every
//! node's masks and tile values, depth first) before any leaf's values, so export plans the
//! tree in a first pass: each 128³ block (one lower internal node) is read and its 4096 leaves
//! classified as empty (no valid voxel: no node, an inactive tile of background 0), full,
//! partial (a value mask) or uniform (every voxel valid and bit-identical: an active tile), and
//! a block of uniform leaves of one value becomes an active tile itself. The plan costs a byte
//! per leaf plus the partial leaves' masks; the second pass reads the blocks again, in the
//! file's order, for the leaves' values.
//!
//! Offsets follow OpenVDB: x (inline) is the slowest axis and z (sample) the fastest, in leaves
//! (`x<<6 | y<<3 | z`) and in internal nodes alike.

use std::collections::BTreeMap;

use super::values::{put, put_mask, Codec};

/// log2 of a leaf's side.
pub const LEAF_LOG2: u32 = 3;
/// Side of a lower internal node (16 leaves), in voxels.
pub const N4: usize = 128;
/// Side of an upper internal node (32 lower nodes), in voxels.
pub const N5: usize = 4096;
const LEAVES: usize = 16 * 16 * 16;

const EMPTY: u8 = 0;
const FULL: u8 = 1;
const PARTIAL: u8 = 2;
const UNIFORM: u8 = 3;

/// A 128³ block: the voxels of one lower internal node, NaN where invalid or outside.
pub struct Block {
    pub origin: [usize; 3],
    pub data: Vec<f32>,
}

impl Block {
    #[inline]
    fn at(&self, x: usize, y: usize, z: usize) -> f32 {
        self.data[(x * N4 + y) * N4 + z]
    }

    /// The value mask (word x holds y·8 + z) and active count of the leaf at local `l`.
    fn leaf_mask(&self, l: [usize; 3]) -> ([u64; 8], u32) {
        let mut words = [0u64; 8];
        let mut count = 0;
        for (x, word) in words.iter_mut().enumerate() {
            for y in 0..8 {
                let base = ((l[0] + x) * N4 + l[1] + y) * N4 + l[2];
                for (z, v) in self.data[base..base + 8].iter().enumerate() {
                    if v.is_finite() {
                        *word |= 1 << (y * 8 + z);
                        count += 1;
                    }
                }
            }
        }
        (words, count)
    }

    /// The active values of the leaf at local `l` with `mask`, in offset order.
    pub fn leaf_values(&self, l: [usize; 3], mask: &[u64; 8], out: &mut Vec<f32>) {
        out.clear();
        for (x, word) in mask.iter().enumerate() {
            for yz in 0..64 {
                if word >> yz & 1 == 1 {
                    out.push(self.at(l[0] + x, l[1] + yz / 8, l[2] + yz % 8));
                }
            }
        }
    }
}

/// Local origin of leaf `n` (offset order) in a lower node.
pub fn leaf_origin(n: usize) -> [usize; 3] {
    [(n >> 8) * 8, (n >> 4 & 15) * 8, (n & 15) * 8]
}

/// Statistics of the active voxels.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Census {
    pub active_voxels: u64,
    pub leaves: u64,
    pub tiles: u64,
    pub min: f32,
    pub max: f32,
    /// Inclusive index bounding box of the active voxels.
    pub bbox: Option<([i64; 3], [i64; 3])>,
}

impl Census {
    fn add(&mut self, other: &Census) {
        if other.active_voxels == 0 {
            return;
        }
        if self.active_voxels == 0 {
            self.min = other.min;
            self.max = other.max;
        } else {
            self.min = self.min.min(other.min);
            self.max = self.max.max(other.max);
        }
        self.active_voxels += other.active_voxels;
        self.leaves += other.leaves;
        self.tiles += other.tiles;
        self.bbox = match (self.bbox, other.bbox) {
            (Some(a), Some(b)) => Some((
                [0, 1, 2].map(|d| a.0[d].min(b.0[d])),
                [0, 1, 2].map(|d| a.1[d].max(b.1[d])),
            )),
            (a, b) => a.or(b),
        };
    }
}

/// The plan of one lower internal node.
pub struct Lower {
    pub origin: [usize; 3],
    kinds: Vec<u8>,
    uniform: BTreeMap<u16, f32>,
    partial: BTreeMap<u16, [u64; 8]>,
}

/// What a block becomes.
pub enum Planned {
    Empty,
    /// Every voxel valid and of this value: an active tile of the upper node.
    Tile(f32),
    Node(Lower),
}

/// Classifies the leaves of `block`.
pub fn plan_block(block: &Block) -> (Planned, Census) {
    let mut kinds = vec![EMPTY; LEAVES];
    let mut uniform = BTreeMap::new();
    let mut partial = BTreeMap::new();
    let mut census = Census::default();
    let mut values = Vec::with_capacity(512);
    for (n, kind) in kinds.iter_mut().enumerate() {
        let l = leaf_origin(n);
        let (mask, count) = block.leaf_mask(l);
        if count == 0 {
            continue;
        }
        let g = [0, 1, 2].map(|d| (block.origin[d] + l[d]) as i64);
        let mut leaf = leaf_census(block, l, &mask, count, g, &mut values);
        let first = block.at(l[0], l[1], l[2]);
        if count == 512
            && leaf.min.to_bits() == leaf.max.to_bits()
            && all_bits_equal(block, l, first)
        {
            *kind = UNIFORM;
            uniform.insert(n as u16, first);
            leaf.tiles = 1;
        } else if count == 512 {
            *kind = FULL;
            leaf.leaves = 1;
        } else {
            *kind = PARTIAL;
            partial.insert(n as u16, mask);
            leaf.leaves = 1;
        }
        census.add(&leaf);
    }
    if census.active_voxels == 0 {
        return (Planned::Empty, census);
    }
    if uniform.len() == LEAVES {
        let v = uniform[&0];
        if uniform.values().all(|u| u.to_bits() == v.to_bits()) {
            census.tiles = 1;
            return (Planned::Tile(v), census);
        }
    }
    (
        Planned::Node(Lower {
            origin: block.origin,
            kinds,
            uniform,
            partial,
        }),
        census,
    )
}

/// The census of one leaf with `mask` (`count` active voxels) at global origin `g`: value
/// range over the active voxels, bounding box from the mask's bits.
fn leaf_census(
    block: &Block,
    l: [usize; 3],
    mask: &[u64; 8],
    count: u32,
    g: [i64; 3],
    values: &mut Vec<f32>,
) -> Census {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    block.leaf_values(l, mask, values);
    for &v in values.iter() {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    // The occupied range of each axis as the lowest and highest set bit of a byte: words (x),
    // bytes of their union (y), bits of the bytes' union (z).
    let xs = mask
        .iter()
        .enumerate()
        .fold(0u8, |a, (x, w)| a | (((*w != 0) as u8) << x));
    let union = mask.iter().fold(0u64, |a, w| a | w);
    let ys = (0..8).fold(0u8, |a, y| {
        a | ((((union >> (8 * y)) & 0xff != 0) as u8) << y)
    });
    let zs = (0..8).fold(0u8, |a, y| a | (union >> (8 * y)) as u8);
    let span = |bits: u8| {
        (
            bits.trailing_zeros() as i64,
            7 - bits.leading_zeros() as i64,
        )
    };
    let (x, y, z) = (span(xs), span(ys), span(zs));
    Census {
        active_voxels: count as u64,
        leaves: 0,
        tiles: 0,
        min: lo,
        max: hi,
        bbox: Some((
            [g[0] + x.0, g[1] + y.0, g[2] + z.0],
            [g[0] + x.1, g[1] + y.1, g[2] + z.1],
        )),
    }
}

fn all_bits_equal(block: &Block, l: [usize; 3], v: f32) -> bool {
    (0..8).all(|x| {
        (0..8).all(|y| {
            (0..8).all(|z| block.at(l[0] + x, l[1] + y, l[2] + z).to_bits() == v.to_bits())
        })
    })
}

impl Lower {
    /// Leaves with nodes, in offset order, with their masks.
    pub fn leaves(&self) -> impl Iterator<Item = (usize, [u64; 8])> + '_ {
        self.kinds.iter().enumerate().filter_map(|(n, &k)| match k {
            FULL => Some((n, [u64::MAX; 8])),
            PARTIAL => Some((n, self.partial[&(n as u16)])),
            _ => None,
        })
    }

    pub fn has_leaves(&self) -> bool {
        self.kinds.iter().any(|&k| k == FULL || k == PARTIAL)
    }

    /// `InternalNode<Leaf, 4>::writeTopology`: child mask, value mask, tile values, leaves'
    /// value masks.
    pub fn write_topology(&self, out: &mut Vec<u8>, codec: &Codec) {
        let mut child = [0u64; LEAVES / 64];
        let mut value = [0u64; LEAVES / 64];
        for (n, &k) in self.kinds.iter().enumerate() {
            match k {
                FULL | PARTIAL => child[n / 64] |= 1 << (n % 64),
                UNIFORM => value[n / 64] |= 1 << (n % 64),
                _ => {}
            }
        }
        put_mask(out, &child);
        put_mask(out, &value);
        let tiles: Vec<f32> = self.uniform.values().copied().collect();
        codec.write_values(out, &tiles);
        for (_, mask) in self.leaves() {
            put_mask(out, &mask);
        }
    }
}

/// The plan of one upper internal node (4096³).
pub struct Upper {
    pub origin: [usize; 3],
    /// Lower nodes by offset.
    pub children: BTreeMap<u16, Lower>,
    /// Active tiles (uniform blocks) by offset.
    pub tiles: BTreeMap<u16, f32>,
}

/// Offset of the lower node at global `origin` in its upper node.
pub fn lower_offset(origin: [usize; 3]) -> u16 {
    let o = origin.map(|c| (c % N5) / N4);
    ((o[0] << 10) | (o[1] << 5) | o[2]) as u16
}

/// The upper node holding global `origin`.
pub fn upper_origin(origin: [usize; 3]) -> [usize; 3] {
    origin.map(|c| c / N5 * N5)
}

impl Upper {
    /// `InternalNode<…, 5>::writeTopology`, then its children's.
    pub fn write_topology(&self, out: &mut Vec<u8>, codec: &Codec) {
        const WORDS: usize = 32 * 32 * 32 / 64;
        let mut child = vec![0u64; WORDS];
        let mut value = vec![0u64; WORDS];
        for &n in self.children.keys() {
            child[n as usize / 64] |= 1 << (n % 64);
        }
        for &n in self.tiles.keys() {
            value[n as usize / 64] |= 1 << (n % 64);
        }
        put_mask(out, &child);
        put_mask(out, &value);
        let tiles: Vec<f32> = self.tiles.values().copied().collect();
        codec.write_values(out, &tiles);
        for lower in self.children.values() {
            lower.write_topology(out, codec);
        }
    }
}

/// The whole tree: upper nodes sorted as the root's table sorts them (x, then y, then z).
#[derive(Default)]
pub struct Plan {
    pub uppers: BTreeMap<[usize; 3], Upper>,
    pub census: Census,
}

impl Plan {
    pub fn add(&mut self, origin: [usize; 3], planned: Planned, census: &Census) {
        self.census.add(census);
        let up = upper_origin(origin);
        let upper = || Upper {
            origin: up,
            children: BTreeMap::new(),
            tiles: BTreeMap::new(),
        };
        match planned {
            Planned::Empty => {}
            Planned::Tile(v) => {
                self.uppers
                    .entry(up)
                    .or_insert_with(upper)
                    .tiles
                    .insert(lower_offset(origin), v);
            }
            Planned::Node(lower) => {
                self.uppers
                    .entry(up)
                    .or_insert_with(upper)
                    .children
                    .insert(lower_offset(origin), lower);
            }
        }
    }

    /// `Tree::writeTopology` and `RootNode::writeTopology`: buffer count, background, no
    /// root tiles, the upper nodes.
    pub fn write_topology(&self, out: &mut Vec<u8>, codec: &Codec) {
        put(out, 1i32.to_le_bytes());
        put(out, 0f32.to_le_bytes());
        put(out, 0u32.to_le_bytes());
        put(out, (self.uppers.len() as u32).to_le_bytes());
        for (origin, upper) in &self.uppers {
            for c in origin {
                put(out, (*c as i32).to_le_bytes());
            }
            upper.write_topology(out, codec);
        }
    }

    /// Lower nodes with leaves, in the order their leaves' values are written.
    pub fn lowers(&self) -> impl Iterator<Item = &Lower> {
        self.uppers
            .values()
            .flat_map(|u| u.children.values())
            .filter(|l| l.has_leaves())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(f: impl Fn(usize, usize, usize) -> f32) -> Block {
        let mut data = vec![0.0; N4 * N4 * N4];
        for x in 0..N4 {
            for y in 0..N4 {
                for z in 0..N4 {
                    data[(x * N4 + y) * N4 + z] = f(x, y, z);
                }
            }
        }
        Block {
            origin: [128, 0, 256],
            data,
        }
    }

    #[test]
    fn a_constant_block_is_one_tile_and_nan_is_empty() {
        assert!(matches!(plan_block(&block(|_, _, _| 2.5)).0, Planned::Tile(v) if v == 2.5));
        assert!(matches!(
            plan_block(&block(|_, _, _| f32::NAN)).0,
            Planned::Empty
        ));
    }

    #[test]
    fn leaves_are_classified_and_counted() {
        // x < 8: partial (z < 4 valid) in leaf row 0; elsewhere a ramp (full), except x ≥ 120
        // constant.
        let b = block(|x, y, z| {
            if x < 8 {
                if z < 4 {
                    1.0
                } else {
                    f32::NAN
                }
            } else if x >= 120 {
                7.0
            } else {
                (x + y + z) as f32
            }
        });
        let (Planned::Node(lower), census) = plan_block(&b) else {
            panic!("a node")
        };
        let leaves: Vec<_> = lower.leaves().collect();
        // Leaf row x=0 (256 leaves): those at z-leaf 0 are partial, the rest empty.
        assert_eq!(
            leaves
                .iter()
                .filter(|(n, m)| *n < 256 && m[0] == 0x0f0f_0f0f_0f0f_0f0f)
                .count(),
            16
        );
        assert_eq!(lower.uniform.len(), 256);
        assert_eq!(
            census.active_voxels,
            16 * 8 * 8 * 4 + 14 * 256 * 512 + 256 * 512
        );
        assert_eq!(census.bbox, Some(([128, 0, 256], [255, 127, 383])));
        assert_eq!(lower_offset([128 + 4096, 0, 256]), (1 << 10) | 2);
    }
}
