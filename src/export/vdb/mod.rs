//! A native writer of OpenVDB files (`Tree_float_5_4_3` grids, file format 224, which
//! OpenVDB 10 and later read), streaming: memory holds the tree's plan and a few 128³ blocks,
//! never a whole grid.
//!
//! A file is the archive header (magic, format and library versions, a UUID), file metadata and
//! the grids. Each grid is a descriptor (name, type, and the byte offsets of the grid, its leaf
//! values and its end, patched in once known), its compression flags, its metadata, an
//! `AffineMap` transform, the topology and then every leaf's values ([`tree`], [`values`]).
//! Index (i, j, k) is (inline, crossline, sample) of the exported level, absolute in that level
//! so that exports of different regions line up; the transform puts each voxel where the survey
//! is ([`super::placement::Placement`]). Invalid voxels and missing traces are inactive;
//! uniform leaves and blocks become tiles. OpenVDB's own `io/` and `tree/` sources describe the
//! layout.

pub mod tree;
pub mod values;

use rayon::prelude::*;
use serde_json::Value;

use super::error::{refused, ExportError};
use super::layer::Layer;
use super::placement::Placement;
use super::staged::Staged;
use crate::store::names;
use crate::store::region::VoxelRegion;
use tree::{leaf_origin, plan_block, Block, Census, Lower, Plan, N4};
pub use values::Compression;
use values::{put, put_meta, put_string, through_half, Codec, Meta};

/// `OPENVDB_MAGIC`.
const MAGIC: i64 = 0x5644_4220;
/// `OPENVDB_FILE_VERSION_MULTIPASS_IO`, what OpenVDB 10 writes.
pub const FILE_VERSION: u32 = 224;
const GRID_TYPE: &str = "Tree_float_5_4_3";
/// The largest finite half float.
const HALF_MAX: f32 = 65504.0;
/// The smallest normal half float: below it halves are subnormal, their relative error large.
const HALF_MIN_NORMAL: f32 = 6.103_515_6e-5;

/// What was written for one grid.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GridReport {
    pub name: String,
    pub description: String,
    #[serde(flatten)]
    pub census: Census,
    /// Largest |v − half(v)| over the active voxels (with --half).
    pub half_max_abs_error: Option<f64>,
    /// Largest |v − half(v)| / |v| over the active voxels in half's normal range, |v| ≥ 2^-14
    /// (with --half; at most 2^-11).
    pub half_max_rel_error: Option<f64>,
    pub bytes: u64,
}

/// What a VDB file holds: `layers` at `level` over `region`, placed by `placement`.
pub struct Grids<'a> {
    pub layers: &'a [Layer],
    pub level: usize,
    pub region: VoxelRegion,
    pub placement: &'a Placement,
    /// The store's geometry, kept in each grid's metadata.
    pub geometry: &'a Value,
    pub codec: Codec,
}

/// Writes `grids` as one VDB file into `out`. `progress` receives voxels done (each voxel is
/// read twice: plan, then values).
pub fn write(
    grids: &Grids<'_>,
    out: &mut Staged,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<GridReport>, ExportError> {
    let mut head = Vec::new();
    put(&mut head, MAGIC.to_le_bytes());
    put(&mut head, FILE_VERSION.to_le_bytes());
    put(&mut head, 10u32.to_le_bytes());
    put(&mut head, 0u32.to_le_bytes());
    // Grid offsets follow each descriptor.
    head.push(1);
    // The UUID is the content's (patched in at the end): the same export, the same bytes.
    let uuid_at = out.position()? + head.len() as u64;
    head.extend_from_slice(&[b'0'; 36]);
    put_meta(&mut head, &[("creator".into(), Meta::String(creator()))]);
    put(&mut head, (grids.layers.len() as i32).to_le_bytes());
    out.write(&head)?;
    let mut reports = Vec::new();
    for layer in grids.layers {
        reports.push(write_grid(grids, layer, out, progress)?);
    }
    let uuid = content_uuid(out)?;
    out.patch(uuid_at, uuid.as_bytes())?;
    Ok(reports)
}

fn creator() -> String {
    format!("seisocc {}", env!("CARGO_PKG_VERSION"))
}

/// Origins of the 128³ blocks that overlap `region`, x-major.
fn blocks(region: VoxelRegion) -> Vec<[usize; 3]> {
    let r = |a: usize| (region.lo[a] / N4..region.hi[a].div_ceil(N4)).map(|b| b * N4);
    let mut out = Vec::new();
    for x in r(0) {
        for y in r(1) {
            for z in r(2) {
                out.push([x, y, z]);
            }
        }
    }
    out
}

fn read_block(
    layer: &Layer,
    level: usize,
    region: VoxelRegion,
    origin: [usize; 3],
) -> Result<Block, ExportError> {
    let mut data = vec![f32::NAN; N4 * N4 * N4];
    let lo = [0, 1, 2].map(|a| origin[a].max(region.lo[a]));
    let hi = [0, 1, 2].map(|a| (origin[a] + N4).min(region.hi[a]));
    if (0..3).all(|a| lo[a] < hi[a]) {
        let shape = [0, 1, 2].map(|a| hi[a] - lo[a]);
        let sub = layer.read(level, lo, shape)?;
        let sub = sub.as_standard_layout();
        let sub = sub.as_slice().expect("standard layout");
        for x in 0..shape[0] {
            for y in 0..shape[1] {
                let src = (x * shape[1] + y) * shape[2];
                let dst =
                    ((lo[0] - origin[0] + x) * N4 + lo[1] - origin[1] + y) * N4 + lo[2] - origin[2];
                data[dst..dst + shape[2]].copy_from_slice(&sub[src..src + shape[2]]);
            }
        }
    }
    Ok(Block { origin, data })
}

fn voxels_in(region: VoxelRegion, origin: [usize; 3]) -> u64 {
    (0..3)
        .map(|a| {
            (origin[a] + N4)
                .min(region.hi[a])
                .saturating_sub(origin[a].max(region.lo[a])) as u64
        })
        .product()
}

fn write_grid(
    grids: &Grids<'_>,
    layer: &Layer,
    out: &mut Staged,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<GridReport, ExportError> {
    let Grids {
        level,
        region,
        placement,
        codec,
        ..
    } = *grids;
    // Pass 1: the plan.
    let planned = blocks(region)
        .into_par_iter()
        .map(|o| {
            let block = read_block(layer, level, region, o)?;
            let (p, c) = plan_block(&block);
            progress(voxels_in(region, o));
            Ok((o, p, c))
        })
        .collect::<Result<Vec<_>, ExportError>>()?;
    let mut plan = Plan::default();
    for (o, p, c) in planned {
        plan.add(o, p, &c);
    }
    let census = plan.census;
    if codec.half && census.active_voxels > 0 && census.min.abs().max(census.max.abs()) > HALF_MAX {
        return Err(refused(out.path(), format!("--half: '{}' holds values up to {:e}, beyond a half float's ±{HALF_MAX}; export it without --half", layer.name, census.min.abs().max(census.max.abs()))));
    }
    let start = out.position()?;

    let mut head = Vec::new();
    put_string(&mut head, &layer.name);
    put_string(
        &mut head,
        &if codec.half {
            format!("{GRID_TYPE}_HalfFloat")
        } else {
            GRID_TYPE.into()
        },
    );
    put_string(&mut head, "");
    out.write(&head)?;
    let offsets_at = out.position()?;
    out.write(&[0u8; 24])?;
    let grid_pos = out.position()?;

    let mut body = Vec::new();
    put(&mut body, codec.flags().to_le_bytes());
    put_meta(&mut body, &grid_metadata(grids, layer, &census));
    put_string(&mut body, "AffineMap");
    for row in 0..4 {
        let r = if row < 3 {
            placement.axes[row]
        } else {
            placement.origin
        };
        for v in r
            .iter()
            .chain(std::iter::once(&if row < 3 { 0.0 } else { 1.0 }))
        {
            put(&mut body, v.to_le_bytes());
        }
    }
    plan.write_topology(&mut body, &codec);
    out.write(&body)?;
    drop(body);
    let block_pos = out.position()?;

    // Pass 2: the leaves' values, lower node by lower node in file order, a few in parallel.
    let lowers: Vec<&Lower> = plan.lowers().collect();
    let batch = rayon::current_num_threads().max(1) * 2;
    let mut errors = HalfError::default();
    let mut done_voxels = 0u64;
    for chunk in lowers.chunks(batch) {
        let encoded = chunk
            .par_iter()
            .map(|lower| {
                let block = read_block(layer, level, region, lower.origin)?;
                let (bytes, e) = encode_leaves(lower, &block, codec);
                progress(voxels_in(region, lower.origin));
                Ok((bytes, e))
            })
            .collect::<Result<Vec<_>, ExportError>>()?;
        for (bytes, e) in encoded {
            out.write(&bytes)?;
            errors.add(e);
        }
        done_voxels += chunk
            .iter()
            .map(|l| voxels_in(region, l.origin))
            .sum::<u64>();
    }
    // Blocks without leaves (tiles only) were planned but have no values to write.
    let planned_voxels = region.shape().iter().map(|&s| s as u64).product::<u64>();
    progress(planned_voxels.saturating_sub(done_voxels));
    let end_pos = out.position()?;
    let mut offsets = Vec::new();
    for p in [grid_pos, block_pos, end_pos] {
        put(&mut offsets, (p as i64).to_le_bytes());
    }
    out.patch(offsets_at, &offsets)?;
    Ok(GridReport {
        name: layer.name.clone(),
        description: layer.description.clone(),
        census,
        half_max_abs_error: codec.half.then_some(errors.abs),
        half_max_rel_error: codec.half.then_some(errors.rel),
        bytes: end_pos - start,
    })
}

/// The error half floats introduced.
#[derive(Clone, Copy, Default)]
struct HalfError {
    abs: f64,
    rel: f64,
}

impl HalfError {
    fn add(&mut self, o: HalfError) {
        self.abs = self.abs.max(o.abs);
        self.rel = self.rel.max(o.rel);
    }
}

/// `LeafNode::writeBuffers` for every leaf of `lower`: value mask, then values.
fn encode_leaves(lower: &Lower, block: &Block, codec: Codec) -> (Vec<u8>, HalfError) {
    let mut out = Vec::new();
    let mut values = Vec::with_capacity(512);
    let mut e = HalfError::default();
    for (n, mask) in lower.leaves() {
        values::put_mask(&mut out, &mask);
        block.leaf_values(leaf_origin(n), &mask, &mut values);
        if codec.half {
            for &v in &values {
                let d = (v as f64 - through_half(v) as f64).abs();
                e.abs = e.abs.max(d);
                if v.abs() >= HALF_MIN_NORMAL {
                    e.rel = e.rel.max(d / (v as f64).abs());
                }
            }
        }
        codec.write_values(&mut out, &values);
    }
    (out, e)
}

fn grid_metadata(grids: &Grids<'_>, layer: &Layer, census: &Census) -> Vec<(String, Meta)> {
    let Grids {
        level,
        region,
        placement,
        geometry,
        codec,
        ..
    } = *grids;
    // Occlusion and visibility lie in [0, 1] over a background of 0: fog volumes.
    let fog = !layer.is_stored() || layer.name.starts_with(names::OCCLUSION);
    let class = if fog { "fog volume" } else { "unknown" };
    let mut m: Vec<(String, Meta)> = vec![
        ("class".into(), Meta::String(class.into())),
        ("creator".into(), Meta::String(creator())),
        ("name".into(), Meta::String(layer.name.clone())),
        ("is_saved_as_half_float".into(), Meta::Bool(codec.half)),
        ("file_compression".into(), Meta::String(codec.describe().into())),
        ("file_voxel_count".into(), Meta::Int64(census.active_voxels as i64)),
        ("file_mem_bytes".into(), Meta::Int64((census.leaves * (512 * 4 + 64 + 32)) as i64)),
        ("seisocc_array".into(), Meta::String(layer.description.clone())),
        ("seisocc_level".into(), Meta::Int64(level as i64)),
        ("seisocc_region_lo".into(), Meta::Vec3i(region.lo.map(|v| v as i32))),
        ("seisocc_region_hi".into(), Meta::Vec3i(region.hi.map(|v| v as i32))),
        ("seisocc_axes".into(), Meta::String("index x: inline, y: crossline, z: sample; world z: the sample axis in its unit (ms for time), increasing downwards".into())),
        ("seisocc_geometry".into(), Meta::String(geometry.to_string())),
        ("seisocc_world".into(), Meta::String(format!("world x, y: {}", placement.world))),
    ];
    if census.active_voxels > 0 {
        m.push(("seisocc_min".into(), Meta::Double(census.min as f64)));
        m.push(("seisocc_max".into(), Meta::Double(census.max as f64)));
    }
    if let Some((lo, hi)) = census.bbox {
        m.push(("file_bbox_min".into(), Meta::Vec3i(lo.map(|v| v as i32))));
        m.push(("file_bbox_max".into(), Meta::Vec3i(hi.map(|v| v as i32))));
    }
    m.sort_by(|a, b| a.0.cmp(&b.0));
    m
}

/// A UUID as OpenVDB writes it (36 characters, 8-4-4-4-12 hexadecimal digits) named by the
/// file's content: four crc32c lanes over its 1 MiB chunks, taken in turn. OpenVDB draws a
/// random one; one derived from the bytes tells files apart as well and keeps an export
/// reproducible (a rerun writes the same file).
fn content_uuid(out: &mut Staged) -> Result<String, ExportError> {
    let mut lanes = [0u32, 1, 2, 3];
    let mut n = 0usize;
    out.read_back(|chunk| {
        lanes[n % 4] = crc32c::crc32c_append(lanes[n % 4], chunk);
        n += 1;
    })?;
    let digits: String = lanes.iter().map(|l| format!("{l:08X}")).collect();
    Ok(format!(
        "{}-{}-{}-{}-{}",
        &digits[0..8],
        &digits[8..12],
        &digits[12..16],
        &digits[16..20],
        &digits[20..32]
    ))
}
