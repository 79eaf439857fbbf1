//! Adaptive visibility-mapping selection (thesis ch. 6, §8.3): which mapping makes the occlusion
//! spectrum separate the structures of an intensity interval of interest best.
//!
//! 1. Voxels whose normalised intensity lies in the interval are sampled, the same ones for any
//!    brick size: the `sample` whose seeded hash of their voxel index is smallest (bricks whose
//!    min/max miss the interval are not read). A first pass over the bricks finds those keys; a
//!    second reads with a halo only the bricks holding a chosen voxel.
//! 2. Each sampled voxel's local histogram ([`histogram`]: box of radius r, `bins` bins over the
//!    normalised intensity [0, 1], valid neighbours only) is taken once.
//! 3. For every candidate mapping M ([`candidates`]: linear, truncated to the interval, and the
//!    seismic-ramp families of the thesis's Fig. 6.4, varying the intersection point c1…c8 and
//!    the upper point s1…s7), the temporary spectrum gives each sample the occlusion
//!    Σ_b h\[b\]·M(centre of b) / Σ_b h\[b\]: a weighted combination of its histogram, not a new
//!    sweep over the volume.
//! 4. k-means ([`kmeans`](mod@kmeans), deterministic) clusters each spectrum (along its occlusion axis,
//!    intensity weighted by `intensity_weight`, default 0); a mapping is rated by the variance
//!    of its cluster centres' occlusion, and the best one wins.

pub mod histogram;
pub mod kmeans;

use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use bricks::{brick_with_halo, Boundary, BrickCache, BrickError, BrickSource, CachedSource};

use crate::occlusion::Mapping;
use crate::occlusion::Normalisation;
use crate::store::names;
use crate::store::ranges::stored_range;
use histogram::{bin_indices, brute, INVALID};
use kmeans::{kmeans, Clusters, SplitMix};

/// Why a selection failed.
#[derive(Debug, thiserror::Error)]
pub enum AdaptiveError {
    #[error(transparent)]
    Store(#[from] BrickError),
    #[error("{0}")]
    Request(String),
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl AdaptiveError {
    /// Whether the request is at fault (exit code 2), not the machine.
    pub fn is_bad_input(&self) -> bool {
        match self {
            AdaptiveError::Store(e) => !matches!(e, BrickError::Io(_)),
            AdaptiveError::Request(_) => true,
            AdaptiveError::Write { .. } => false,
        }
    }
}

/// What to select over.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SelectOptions {
    pub input: String,
    pub level: usize,
    /// The box neighbourhood's radius (voxels of the level).
    pub radius: usize,
    /// The interval of interest, normalised intensity (0.1..99.9 percentiles → 0..1).
    pub interval: (f64, f64),
    pub bins: usize,
    pub k: usize,
    /// Voxels sampled from the interval.
    pub sample: usize,
    pub seed: u64,
    /// As the occlusion's: the valid neighbours alone are averaged (`Normalized`, the default:
    /// with `Zero` the survey's faces darken, and their spread outweighs the structures'), or
    /// outside voxels count as zero visibility over the full box (`Zero`).
    pub boundary: crate::occlusion::BoundaryMode,
    /// The weight of intensity beside occlusion in k-means (the interval stretched to [0, 1]
    /// times this). Default 0: clusters along the spectrum's occlusion axis alone, because
    /// within an interval the intensity spread is mostly noise, which k-means splits before it
    /// isolates a small structure: a weight large enough to matter lets a mapping that does not
    /// separate the structures win.
    pub intensity_weight: f64,
    /// Bytes of decoded bricks kept.
    #[serde(skip)]
    pub memory: usize,
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            input: names::AMPLITUDE.into(),
            level: 0,
            radius: 4,
            interval: (0.0, 1.0),
            bins: 64,
            k: 4,
            sample: 20_000,
            seed: 1,
            boundary: crate::occlusion::BoundaryMode::Normalized,
            intensity_weight: 0.0,
            memory: 512 << 20,
        }
    }
}

/// A candidate visibility mapping.
#[derive(Clone, Debug)]
pub struct Candidate {
    /// As `seisocc occlusion --mapping` takes it.
    pub spec: String,
    pub family: String,
}

/// A number as a mapping spec writes it (no float noise).
fn num(x: f64) -> String {
    let s = format!("{x:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The candidates for an interval: linear; truncated to the interval; the seismic ramps with
/// the intersection point c = 0, 0.025, …, 0.175 (c1…c8, upper point 0.5) and with the upper
/// point s = 0.1, 0.2, 0.3, 0.4, 0.6, 0.7, 0.8 (s1…s7, c = 0), about the survey's median.
pub fn candidates(interval: (f64, f64)) -> Vec<Candidate> {
    let mut v = vec![Candidate {
        spec: "linear".into(),
        family: "linear".into(),
    }];
    if interval.0 > 0.0 || interval.1 < 1.0 {
        v.push(Candidate {
            spec: format!("truncated:{},{}", num(interval.0), num(interval.1)),
            family: "truncated".into(),
        });
    }
    for i in 0..8 {
        v.push(Candidate {
            spec: format!("seismic-ramp:{},0.5", num(0.025 * i as f64)),
            family: format!("seismic ramp c{}", i + 1),
        });
    }
    // (0, 0.5) is c1 already.
    for (j, s) in [0.1, 0.2, 0.3, 0.4, 0.6, 0.7, 0.8].iter().enumerate() {
        v.push(Candidate {
            spec: format!("seismic-ramp:0,{}", num(*s)),
            family: format!("seismic ramp s{}", j + 1),
        });
    }
    v
}

/// A candidate's rating.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rated {
    pub rank: usize,
    pub mapping: String,
    pub family: String,
    /// The variance of the cluster centres' occlusion.
    pub score: f64,
    pub clusters: Clusters,
}

/// The outcome of a selection.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Selection {
    pub store: String,
    pub options: SelectOptions,
    /// Voxels sampled (all in the interval when it holds fewer than asked).
    pub samples: usize,
    pub bricks_read: u64,
    pub seconds: f64,
    /// Best first.
    pub ranking: Vec<Rated>,
    pub winner: String,
    /// Each ranked candidate's spectrum: (normalised intensity, occlusion) per sample.
    #[serde(skip)]
    pub spectra: Vec<Vec<[f64; 2]>>,
}

/// A sampled voxel: its key (hash, index), normalised intensity, local histogram.
struct Sampled {
    key: (u64, u64),
    intensity: f64,
    hist: Vec<u32>,
}

/// The largest neighbourhood radius: a brick of 64 with a halo of 128 is 320³ values (131 MB)
/// per thread.
pub const MAX_RADIUS: usize = 128;

/// Runs the selection on the store at `path`.
pub fn select(path: &Path, opts: &SelectOptions) -> Result<Selection, AdaptiveError> {
    let start = Instant::now();
    let bad = |m: String| AdaptiveError::Request(m);
    let (lo_i, hi_i) = opts.interval;
    if !(0.0..=1.0).contains(&lo_i) || !(0.0..=1.0).contains(&hi_i) || lo_i >= hi_i {
        return Err(bad(format!(
            "--interval {lo_i}:{hi_i}: needs 0 <= LO < HI <= 1 (normalised intensity)"
        )));
    }
    if !(opts.intensity_weight >= 0.0 && opts.intensity_weight.is_finite()) {
        return Err(bad(format!(
            "--intensity-weight {}: needs a finite weight >= 0",
            opts.intensity_weight
        )));
    }
    if opts.radius > MAX_RADIUS {
        // Each sampled brick is read with a halo of the radius: (brick + 2r)³ values at once.
        return Err(bad(format!(
            "--radius {}: at most {MAX_RADIUS} (each sampled brick is read with a halo of the radius)",
            opts.radius
        )));
    }
    if !(2..=4096).contains(&opts.bins) || opts.k == 0 || opts.sample == 0 {
        return Err(bad(
            "--bins must be 2..4096, --k and --sample at least 1".into()
        ));
    }
    let store = crate::store::open::open_complete(path)?;
    let volume = store.volume(&opts.input)?;
    let levels = volume.levels();
    let grid = *levels.get(opts.level).ok_or_else(|| {
        bad(format!(
            "--level {}: '{}' has levels 0..{}",
            opts.level,
            opts.input,
            levels.len() - 1
        ))
    })?;
    let (lo, hi, median) = stored_range(&store, &opts.input)?.ok_or_else(|| {
        bad(format!(
            "'{}' has no stored percentiles to normalise by",
            opts.input
        ))
    })?;
    let norm = Normalisation { lo, hi };
    let median = median.map(|m| norm.apply(m));
    // Bricks whose own min/max meet the interval.
    let (_, stats, _) = store.read_plain::<f64>(&names::brick_stats(&opts.input, opts.level))?;
    let nb = grid.bricks();
    let mut bricks = Vec::new();
    for i in 0..nb[0] {
        for j in 0..nb[1] {
            for k in 0..nb[2] {
                let f = (i * nb[1] + j) * nb[2] + k;
                let s = stats.get(4 * f..4 * f + 4).ok_or_else(|| {
                    bad(format!(
                        "{}/brick_stats/{} is short",
                        opts.input, opts.level
                    ))
                })?;
                if s[2] > 0.0 && norm.apply(s[1]) >= lo_i && norm.apply(s[0]) <= hi_i {
                    bricks.push([i, j, k]);
                }
            }
        }
    }
    let cache = BrickCache::new(opts.memory);
    let level_source = volume.level(opts.level);
    let source = CachedSource {
        source: &level_source,
        cache: &cache,
        array: Arc::from(opts.input.as_str()),
        level: opts.level,
    };
    let (r, bins, n) = (opts.radius, opts.bins, opts.sample);
    let shape = grid.shape;
    // The key of a voxel: its seeded hash, then its index (the sample is the n smallest).
    let key_of = |b: [usize; 3], l: [usize; 3]| {
        let g = [0, 1, 2].map(|a| b[a] * grid.brick + l[a]);
        let flat = ((g[0] * shape[1] + g[1]) * shape[2] + g[2]) as u64;
        (
            SplitMix(opts.seed ^ flat.wrapping_mul(0x2545_f491_4f6c_dd1d)).next_u64(),
            flat,
        )
    };
    let in_interval = |a: f32| {
        a.is_finite() && {
            let s = norm.apply(a as f64);
            (lo_i..=hi_i).contains(&s)
        }
    };
    // Pass 1, keys only: the n smallest over the survey, and each brick's smallest.
    type Keys = (BinaryHeap<(u64, u64)>, Vec<([usize; 3], (u64, u64))>);
    let (heap, firsts): Keys = bricks
        .par_iter()
        .try_fold(
            || (BinaryHeap::new(), Vec::new()),
            |(mut heap, mut firsts): Keys, &b| {
                let Some(data) = source.brick(&grid, b)? else {
                    return Ok((heap, firsts));
                };
                let mut first = (u64::MAX, u64::MAX);
                for ((i, j, k), a) in data.indexed_iter() {
                    if !in_interval(*a) {
                        continue;
                    }
                    let key = key_of(b, [i, j, k]);
                    first = first.min(key);
                    if heap.len() < n {
                        heap.push(key);
                    } else if heap.peek().is_some_and(|t| key < *t) {
                        heap.pop();
                        heap.push(key);
                    }
                }
                if first != (u64::MAX, u64::MAX) {
                    firsts.push((b, first));
                }
                Ok::<_, BrickError>((heap, firsts))
            },
        )
        .try_reduce(
            || (BinaryHeap::new(), Vec::new()),
            |(a, mut fa), (b, fb)| {
                let (mut big, small) = if a.len() >= b.len() { (a, b) } else { (b, a) };
                for key in small {
                    if big.len() < n {
                        big.push(key);
                    } else if big.peek().is_some_and(|t| key < *t) {
                        big.pop();
                        big.push(key);
                    }
                }
                fa.extend(fb);
                Ok((big, fa))
            },
        )?;
    let threshold = heap.peek().copied().unwrap_or((0, 0));
    // Pass 2: the local histograms of exactly those voxels, from each brick with its halo.
    let mut samples: Vec<Sampled> = firsts
        .par_iter()
        .filter(|(_, first)| *first <= threshold)
        .map(|&(b, _)| {
            let halo = brick_with_halo(&source, &grid, b, r, Boundary::Invalid)?;
            let idx = bin_indices(halo.data.view(), |a| norm.apply(a), bins);
            let v = idx.view();
            let e = grid.extent(b);
            let mut out = Vec::new();
            for i in 0..e[0].1 - e[0].0 {
                for j in 0..e[1].1 - e[1].0 {
                    for k in 0..e[2].1 - e[2].0 {
                        let at = [i + r, j + r, k + r];
                        let a = halo.data[at];
                        if idx[at] == INVALID || !in_interval(a) {
                            continue;
                        }
                        let key = key_of(b, [i, j, k]);
                        if key <= threshold {
                            out.push(Sampled {
                                key,
                                intensity: norm.apply(a as f64),
                                hist: brute(&v, bins, r, at),
                            });
                        }
                    }
                }
            }
            Ok::<_, BrickError>(out)
        })
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    samples.sort_by_key(|s| s.key);
    if samples.is_empty() {
        return Err(bad(format!(
            "no valid voxel of '{}' at level {} lies in the interval {lo_i}:{hi_i}",
            opts.input, opts.level
        )));
    }
    let centre = |b: usize| (b as f64 + 0.5) / bins as f64;
    let full = (2 * r as u64 + 1).pow(3);
    let width = hi_i - lo_i;
    let mut rated: Vec<(usize, Rated, Vec<[f64; 2]>)> = candidates(opts.interval)
        .into_par_iter()
        .enumerate()
        .map(|(order, c)| {
            let mapping: Mapping = c.spec.parse().expect("candidate specs parse");
            let mapping = mapping.resolved(median).at_level(opts.level);
            let mv: Vec<f64> = (0..bins).map(|b| mapping.visibility(centre(b))).collect();
            let spectrum: Vec<[f64; 2]> = samples
                .iter()
                .map(|s| {
                    let (mut num, mut den) = (0.0, 0u64);
                    for (h, m) in s.hist.iter().zip(&mv) {
                        num += *h as f64 * m;
                        den += *h as u64;
                    }
                    if opts.boundary == crate::occlusion::BoundaryMode::Zero {
                        den = full;
                    }
                    [s.intensity, if den > 0 { num / den as f64 } else { 0.0 }]
                })
                .collect();
            // Cluster with the interval stretched to [0, 1], like the occlusion axis.
            let wx = opts.intensity_weight;
            let scaled: Vec<[f64; 2]> = spectrum
                .iter()
                .map(|p| [(p[0] - lo_i) / width * wx, p[1]])
                .collect();
            let mut clusters = kmeans(&scaled, opts.k, opts.seed);
            for c in &mut clusters.centres {
                c[0] = lo_i + c[0] / wx.max(1e-300) * width;
            }
            let score = clusters.occlusion_variance();
            (
                order,
                Rated {
                    rank: 0,
                    mapping: c.spec,
                    family: c.family,
                    score,
                    clusters,
                },
                spectrum,
            )
        })
        .collect();
    rated.sort_by(|a, b| b.1.score.total_cmp(&a.1.score).then(a.0.cmp(&b.0)));
    let mut ranking = Vec::with_capacity(rated.len());
    let mut spectra = Vec::with_capacity(rated.len());
    for (rank, (_, mut r, s)) in rated.into_iter().enumerate() {
        r.rank = rank + 1;
        ranking.push(r);
        spectra.push(s);
    }
    Ok(Selection {
        store: path.display().to_string(),
        options: opts.clone(),
        samples: samples.len(),
        bricks_read: cache.stats().misses,
        seconds: start.elapsed().as_secs_f64(),
        winner: ranking[0].mapping.clone(),
        ranking,
        spectra,
    })
}

/// Writes a thumbnail of each ranked candidate's spectrum into `dir` (created):
/// `NN_<mapping>.png`, intensity across the interval to the right, occlusion 0..1 upwards,
/// log density in viridis. Returns the files.
pub fn write_thumbnails(sel: &Selection, dir: &Path) -> Result<Vec<PathBuf>, AdaptiveError> {
    const SIDE: usize = 96;
    std::fs::create_dir_all(dir).map_err(|source| AdaptiveError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let (lo, hi) = sel.options.interval;
    let mut files = Vec::new();
    for (r, spectrum) in sel.ranking.iter().zip(&sel.spectra) {
        let mut counts = vec![0u32; SIDE * SIDE];
        for p in spectrum {
            let x = (((p[0] - lo) / (hi - lo) * SIDE as f64) as usize).min(SIDE - 1);
            let y = ((p[1] * SIDE as f64) as usize).min(SIDE - 1);
            counts[(SIDE - 1 - y) * SIDE + x] += 1;
        }
        let top = (*counts.iter().max().unwrap_or(&1)).max(1) as f64;
        let rgb: Vec<u8> = counts
            .iter()
            .flat_map(|&c| {
                if c == 0 {
                    [0, 0, 0]
                } else {
                    crate::util::colormap::viridis((1.0 + c as f64).ln() / (1.0 + top).ln())
                }
            })
            .collect();
        let name: String = r
            .mapping
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let path = dir.join(format!("{:02}_{name}.png", r.rank));
        crate::util::png::write_rgb(&path, SIDE, SIDE, &rgb).map_err(|e| AdaptiveError::Write {
            path: path.clone(),
            source: e.source,
        })?;
        files.push(path);
    }
    Ok(files)
}
