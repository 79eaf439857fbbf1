//! The CPU reference raycaster: the frame's rows in parallel, each ray traced by the march
//! ([`super::raycast`]) through readers that decode bricks only when a ray samples them, so a
//! sparse TF loads few. Skipped samples would have been transparent, so empty-space skipping
//! never changes the picture. With `record`, a frame draws nothing and returns the bricks its
//! rays reach instead (what occlusion on demand computes).

use std::collections::HashSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use super::error::RenderError;
use super::options::{Image, RenderOptions, RenderStats};
use super::raycast::Mode;
use super::reader::{Level, Loaded, Reader};
use super::scene::{byte, Scene};
use super::setup::{cut_counts, setup_frame, FrameSetup};
use super::tf::Tables;

/// Renders one frame on the CPU.
pub fn render_cpu(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
) -> Result<(Image, RenderStats), RenderError> {
    let (image, stats, _) = frame_cpu(scene, tables, opts, false)?;
    Ok((image, stats))
}

/// The bricks (at the frame's level) that the frame's rays reach where the amplitude alone
/// leaves the TF any opacity, whatever the occlusion — every brick a 2D TF's frame can read
/// (early termination aside): what occlusion on demand computes.
pub fn bricks_reached(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
) -> Result<(usize, HashSet<[usize; 3]>), RenderError> {
    let (_, stats, reached) = frame_cpu(scene, tables, opts, true)?;
    Ok((stats.level, reached))
}

/// A frame; with `record`, no picture but the bricks every sample's corners lie in.
fn frame_cpu(
    scene: &Scene,
    tables: &Tables,
    opts: &RenderOptions,
    record: bool,
) -> Result<(Image, RenderStats, HashSet<[usize; 3]>), RenderError> {
    let start = Instant::now();
    let FrameSetup {
        frame,
        occlusion,
        tracer,
    } = setup_frame(scene, tables, opts, record)?;
    let eye = frame.eye;
    let (amp_loaded, occ_loaded) = (Loaded::default(), Loaded::default());
    let levels = |volume, loaded| -> Vec<Level> {
        tracer
            .views
            .iter()
            .map(|v| Level::new((volume, scene), v.grid, v.level, loaded))
            .collect()
    };
    let amp = levels(&scene.amplitude, &amp_loaded);
    let occ = occlusion.map(|volume| levels(volume, &occ_loaded));
    let taken = AtomicU64::new(0);
    let skipped = AtomicU64::new(0);

    // Each row: its RGB bytes and opacities, and the bricks it reached (recording).
    type Row = Result<(Vec<u8>, Vec<f32>, Vec<f32>, HashSet<[usize; 3]>), RenderError>;
    let iso = opts.mode == Mode::Iso;
    let rows: Vec<Row> = (0..opts.height)
        .into_par_iter()
        .map(|py| {
            let mut rgb = vec![0u8; 3 * opts.width];
            let mut alpha = vec![0f32; opts.width];
            let mut depth = Vec::with_capacity(if iso { opts.width } else { 0 });
            let mut ra: Vec<Reader> = amp.iter().map(Reader::new).collect();
            let mut ro: Option<Vec<Reader>> =
                occ.as_ref().map(|o| o.iter().map(Reader::new).collect());
            let (mut t_taken, mut t_skipped) = (0u64, 0u64);
            let mut reached = HashSet::new();
            for px in 0..opts.width {
                let d = frame.ray(px, py, opts.width, opts.height);
                let ray = tracer.trace(
                    &mut ra,
                    ro.as_deref_mut(),
                    eye,
                    d,
                    record.then_some(&mut reached),
                )?;
                for ch in 0..3 {
                    rgb[3 * px + ch] =
                        byte(ray.colour[ch] + (1.0 - ray.alpha) * opts.background[ch]);
                }
                alpha[px] = ray.alpha;
                if iso {
                    depth.push(ray.depth as f32);
                }
                t_taken += ray.taken;
                t_skipped += ray.skipped;
            }
            taken.fetch_add(t_taken, Ordering::Relaxed);
            skipped.fetch_add(t_skipped, Ordering::Relaxed);
            Ok((rgb, alpha, depth, reached))
        })
        .collect();
    let mut image = Image {
        width: opts.width,
        height: opts.height,
        rgb: Vec::with_capacity(3 * opts.width * opts.height),
        alpha: Vec::with_capacity(opts.width * opts.height),
        depth: Vec::new(),
    };
    let mut reached = HashSet::new();
    for row in rows {
        let (rgb, alpha, depth, r) = row?;
        image.rgb.extend(rgb);
        image.alpha.extend(alpha);
        image.depth.extend(depth);
        reached.extend(r);
    }
    // Counted per volume read (amplitude, and occlusion when the TF classifies by it).
    let (bricks_total, bricks_visible, cells_per_level) =
        cut_counts(&tracer, 1 + occ.is_some() as u64);
    let ((amp_bricks, amp_faces), (occ_bricks, occ_faces)) =
        (amp_loaded.counts(), occ_loaded.counts());
    let stats = RenderStats {
        level: tracer.cut.kmin,
        cells_per_level,
        bricks_total,
        bricks_visible,
        bricks_loaded: (amp_bricks + occ_bricks) as u64,
        faces_loaded: (amp_faces + occ_faces) as u64,
        bricks_selected: None,
        bricks_uploaded: 0,
        pool_slots: None,
        samples_taken: taken.into_inner(),
        samples_skipped: skipped.into_inner(),
        frames: 1,
        seconds: start.elapsed().as_secs_f64(),
        device: format!("CPU ({} threads)", rayon::current_num_threads()),
        occlusion_on_demand: None,
    };
    Ok((image, stats, reached))
}
