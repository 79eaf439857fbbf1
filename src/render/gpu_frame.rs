//! The GPU raycaster's frame as the shader reads it: the `Frame` uniform word by word (camera,
//! clip box, cut, flags, atlas, planes, levels), the limits it sets (planes, levels), a ray's
//! state, and the bytes a frame's buffers take beside the brick pool (what `--vram` must hold).

use super::options::RenderOptions;
use super::raycast::{Mode, Tracer};
use super::scene::Scene;
use super::setup::FrameSetup;
use super::tf::BINS;
use crate::gpu::VramBudget;

/// Cutting planes the shader's frame holds.
pub const MAX_PLANES: usize = 8;
/// Levels one frame's cut may draw (the shader's frame describes each).
pub const MAX_LEVELS: usize = 16;
/// Bytes of one ray's state in the shader (`Ray`: a vec4 and six words, padded to 16).
pub(super) const RAY_BYTES: usize = 48;
/// Word 11 of a ray: no previous iso sample yet, or the iso surface met (`NO_SIDE`,
/// `ISO_HIT` in the shader).
pub(super) const ISO_NO_SIDE: u32 = 4;
pub(super) const ISO_HIT: u32 = 8;
/// The fewest slots that let any ray take its next sample (8 corners of two volumes).
pub const MIN_SLOTS: usize = 16;
/// Bytes of a frame's buffers beside the pool: the rays' state, the page table, feedback and
/// usage per entry, the bricks' flags, the cut's map, the tables (`rows` over all levels).
pub(super) fn frame_bytes(
    pixels: usize,
    bricks: usize,
    volumes: usize,
    rows: usize,
    leaf: usize,
) -> u64 {
    (pixels * RAY_BYTES + bricks * volumes * 12 + bricks * 8 + leaf * 4 + (rows + 1) * BINS * 16)
        as u64
}

/// The `--vram` that holds a pool of `slots` bricks of `brick`³ with their apron beside the
/// buffers of a frame of `pixels` drawn at one level of `bricks` bricks per volume, `volumes`
/// volumes and a 2D TF.
pub fn vram_for(
    slots: usize,
    brick: usize,
    pixels: usize,
    bricks: usize,
    volumes: usize,
) -> VramBudget {
    VramBudget(
        frame_bytes(pixels, bricks, volumes, BINS, bricks)
            + (slots * (brick + 1).pow(3) * 4) as u64,
    )
}

/// The words of the frame's uniform that hold the pass number (`image.z`) and the tile.
pub(super) const FRAME_PASS: usize = 4 * 9 + 2;
pub(super) const FRAME_TILE: usize = 4 * 12;

/// The shader's `Frame` uniform, word by word.
pub(super) fn frame_words(
    scene: &Scene,
    setup: &FrameSetup,
    opts: &RenderOptions,
    volumes: usize,
    (atlas, slot): ([usize; 3], usize),
    offsets: &[usize],
) -> Vec<u32> {
    let (f, t) = (&setup.frame, &setup.tracer);
    let (lo, inv) = scene.intensity_map();
    let v4 = |v: [f64; 3], w: f32| [v[0] as f32, v[1] as f32, v[2] as f32, w].map(f32::to_bits);
    let u4 = |v: [usize; 4]| v.map(|x| x as u32);
    let cut = &t.cut;
    let brick = t.views[0].grid.brick;
    let mut words = Vec::with_capacity(4 * (14 + MAX_PLANES + 3 * MAX_LEVELS));
    for w in [
        v4(f.eye, f.tan as f32),
        v4(f.forward, f.aspect as f32),
        v4(f.right, t.eps as f32),
        v4(f.up, lo),
        v4(t.clip.map(|c| c[0]), inv),
        v4(t.clip.map(|c| c[1]), 0.0),
        v4(t.spacing, 0.0),
        v4(cut.cell, 0.0),
        u4([cut.bricks[0], cut.bricks[1], cut.bricks[2], t.views.len()]),
        u4([opts.width, opts.height, 0, t.planes.len()]),
        u4([
            match t.mode {
                Mode::Composite => 0,
                Mode::Mip => 1,
                Mode::Iso => 2,
            },
            t.shading as usize,
            t.skip as usize,
            volumes,
        ]),
        u4([atlas[0], atlas[1], atlas[2], t.views[0].tables.rows]),
        u4([0, 0, opts.width, opts.height]),
        [
            brick as u32,
            entries_per_volume(t) as u32,
            t.iso.to_bits(),
            slot as u32,
        ],
    ] {
        words.extend(w);
    }
    for p in 0..MAX_PLANES {
        words.extend(match t.planes.get(p) {
            Some(pl) => [pl.axis as f32, pl.at as f32, 0.0, 0.0].map(f32::to_bits),
            None => [0; 4],
        });
    }
    for (v, &offset) in t.views.iter().zip(offsets) {
        let (s, nb) = (v.grid.shape, v.grid.bricks());
        words.extend(u4([s[0], s[1], s[2], v.grid.brick_count()]));
        words.extend(u4([nb[0], nb[1], nb[2], offset]));
        words.extend(v4(v.vs, v.step as f32));
    }
    words.resize(4 * (14 + MAX_PLANES + 3 * MAX_LEVELS), 0);
    words
}

/// Page entries per volume: the bricks of every level the cut draws.
pub(super) fn entries_per_volume(t: &Tracer) -> usize {
    t.views.iter().map(|v| v.grid.brick_count()).sum()
}
