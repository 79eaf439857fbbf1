//! The in-memory half of `bench/run occlusion`: times the occlusion kernels and writes JSON.
//!
//! ```text
//! cargo bench --bench occlusion -- --out FILE.json [--parts a,b,c,d,e] [--reps N]
//!     [--work DIR] [--brute-max-samples N]
//! ```
//!
//! Parts (each a key of the JSON object written to `--out`):
//! - `a`: the thesis grid (Tables 8.1–8.4, Figure 8.11): constant cubes 50³…250³ × r = 2…10, box
//!   mask, zero boundary; brute force and the cached sweep (Integer) on one thread (the thesis's
//!   CPU versions were sequential), the fast path (`Algorithm::Auto`) on 1 and 2 threads. Brute
//!   force runs only where it takes at most `--brute-max-samples` samples (default 3e9).
//! - `b`: scaling on seeded uniform random 256³ and 512³ volumes, box r = 2…32, fast path on 1 and
//!   2 threads, plus a plain copy of the volume's f32 bytes (the memory-bandwidth ceiling). With
//!   `--work`, writes the volumes (and our 256³ r = 2 result) as raw little-endian f32 for
//!   `occlusion_peers.py` (scipy), which times `uniform_filter` on the same bytes.
//! - `c`: halo overhead of bricking: the 256³ volume whole (`occlusion_of`) vs cut into tiles,
//!   each with the halo that lies inside the volume, computed by `occlusion_into` straight into
//!   the output (tiles in parallel, as the store driver runs them), and, for comparison, each
//!   copied out with a NaN halo and computed by `occlusion_tile`; tiles 64³, 128×128×256 and
//!   256×256×128, r = 2, 8, 16, 32; and whether the bits are identical.
//! - `d`: speed against error for the sphere (exact: `Algorithm::Columns`) on 128³ random and
//!   layered volumes, r = 4, 8: brute-force sphere, box of the same radius, box of the same
//!   volume, Gaussian σ = r/2 truncated at r.
//! - `e`: accumulators on hard cases: Cached(Integer / F64 / F32), the fast path and the f64
//!   brute force (the reference): time and max abs error.
//!
//! Every time is the best of N wall-clock runs (`--reps`, default 3), except that a measurement
//! whose first run took over 1 s runs twice and one over 5 s once (the runs are recorded).
//! Nothing here asserts on a time: the report states the goals and whether the numbers meet them.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use ndarray::{s, Array3, ArrayView3};
use rayon::prelude::*;
use serde_json::{json, Value};

use seisocc::occlusion::{
    occlusion_into, occlusion_of, occlusion_tile, Accumulator, Algorithm, BoundaryMode, Mapping,
    Mask, MaskShape, Normalisation, Params, Tile, TileReport,
};

/// The seed of every generated volume (each adds its own offset).
const SEED: u64 = 20_120_601;
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

struct Config {
    out: PathBuf,
    work: Option<PathBuf>,
    parts: Vec<char>,
    reps: usize,
    brute_max: f64,
}

fn parse_args() -> Config {
    let mut cfg = Config {
        out: PathBuf::new(),
        work: None,
        parts: "abcde".chars().collect(),
        reps: 3,
        brute_max: 3e9,
    };
    let mut args = std::env::args().skip(1);
    let usage = "usage: occlusion --out FILE.json [--parts a,b,c,d,e] [--reps N] [--work DIR] \
                 [--brute-max-samples N]";
    while let Some(a) = args.next() {
        let mut value = || {
            args.next()
                .unwrap_or_else(|| panic!("{a} needs a value\n{usage}"))
        };
        match a.as_str() {
            "--out" => cfg.out = PathBuf::from(value()),
            "--work" => cfg.work = Some(PathBuf::from(value())),
            "--parts" => cfg.parts = value().chars().filter(|c| c.is_alphabetic()).collect(),
            "--reps" => cfg.reps = value().parse().expect("--reps N"),
            "--brute-max-samples" => cfg.brute_max = value().parse().expect("--brute-max-samples"),
            "--bench" => {} // cargo bench appends it
            // `cargo test --benches` runs the target as a smoke test: nothing to measure.
            "--test" | "--nocapture" => {}
            _ => panic!("unknown argument {a}\n{usage}"),
        }
    }
    if cfg.out.as_os_str().is_empty() {
        eprintln!("{usage}\n(no --out: nothing measured)");
        std::process::exit(0);
    }
    cfg.reps = cfg.reps.max(1);
    cfg
}

// ---- timing -------------------------------------------------------------------------------

#[derive(Clone)]
struct Timing {
    best: f64,
    runs: Vec<f64>,
}

impl Timing {
    fn json(&self) -> Value {
        json!({ "best": self.best, "runs": self.runs })
    }
}

/// Best of `reps` wall-clock runs of `f` (two when the first took over 1 s, one over 5 s); the
/// last run's value. The previous value is dropped before each run.
fn best_of<T>(reps: usize, mut f: impl FnMut() -> T) -> (Timing, T) {
    let mut runs = Vec::new();
    let mut last: Option<T> = None;
    loop {
        drop(last.take());
        let t = Instant::now();
        let v = std::hint::black_box(f());
        runs.push(t.elapsed().as_secs_f64());
        last = Some(v);
        let want = match runs[0] {
            t if t > 5.0 => 1,
            t if t > 1.0 => reps.min(2),
            _ => reps,
        };
        if runs.len() >= want {
            break;
        }
    }
    let best = runs.iter().copied().fold(f64::INFINITY, f64::min);
    (Timing { best, runs }, last.expect("one run"))
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

/// Times `occlusion_of` on `threads` threads.
fn time_of(
    threads: &rayon::ThreadPool,
    reps: usize,
    v: ArrayView3<f32>,
    p: &Params,
) -> (Timing, Array3<f32>, TileReport) {
    threads.install(|| {
        let (t, (o, rep)) = best_of(reps, || occlusion_of(v, p).expect("parameters accepted"));
        (t, o, rep)
    })
}

// ---- volumes ------------------------------------------------------------------------------

fn splitmix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform [0, 1) number i of the splitmix64 stream seeded with `seed` (counter based, so the
/// volume is the same whatever the thread count; numpy can redo it).
fn uniform_at(seed: u64, i: u64) -> f64 {
    (splitmix(seed.wrapping_add(i.wrapping_add(1).wrapping_mul(GOLDEN))) >> 11) as f64
        / (1u64 << 53) as f64
}

/// N(0, 1) number i (Box–Muller on uniforms 2i and 2i+1).
fn normal_at(seed: u64, i: u64) -> f64 {
    let u1 = 1.0 - uniform_at(seed, 2 * i);
    let u2 = uniform_at(seed, 2 * i + 1);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn volume(shape: [usize; 3], f: impl Fn(u64, [usize; 3]) -> f32 + Sync) -> Array3<f32> {
    let [_, ny, nz] = shape;
    let data: Vec<f32> = (0..shape.iter().product::<usize>())
        .into_par_iter()
        .map(|i| f(i as u64, [i / (ny * nz), (i / nz) % ny, i % nz]))
        .collect();
    Array3::from_shape_vec(shape, data).expect("shape")
}

/// Uniform [0, 1): already the mapped volume for a linear mapping of the range 0..1.
fn random_volume(n: usize, seed: u64) -> Array3<f32> {
    volume([n; 3], |i, _| uniform_at(seed, i) as f32)
}

/// Dipping, folded layers along the samples plus noise (amplitudes in about ±1.8).
fn layered_volume(n: usize, seed: u64) -> Array3<f32> {
    volume([n; 3], |i, [x, y, z]| {
        let (x, y, z) = (x as f64, y as f64, z as f64);
        let depth = z
            + 6.0 * (std::f64::consts::TAU * x / 90.0).sin()
            + 4.0 * (std::f64::consts::TAU * y / 70.0 + 1.0).sin()
            + 0.05 * x;
        ((std::f64::consts::TAU * depth / 12.0).sin() + 0.25 * normal_at(seed, i)) as f32
    })
}

fn params(mask: Mask, lo: f64, hi: f64, algorithm: Algorithm) -> Params {
    Params {
        norm: Normalisation { lo, hi },
        mapping: Mapping::Linear,
        mask,
        boundary: BoundaryMode::Zero,
        algorithm,
    }
}

fn boxm(r: usize) -> Mask {
    Mask::new(MaskShape::Box, [r; 3])
}

fn write_raw(path: &Path, v: &Array3<f32>) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create raw file"));
    for chunk in v.as_slice().expect("standard layout").chunks(1 << 16) {
        let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
        f.write_all(&bytes).expect("write raw file");
    }
    f.flush().expect("flush raw file");
}

// ---- comparisons --------------------------------------------------------------------------

/// Over voxels finite in both: (max abs, rms) of a − b; and voxels finite in only one.
fn diff(a: &Array3<f32>, b: &Array3<f32>) -> (f64, f64, u64) {
    assert_eq!(a.shape(), b.shape(), "outputs of one volume");
    let (mut max, mut sq, mut n, mut mismatch) = (0f64, 0f64, 0u64, 0u64);
    for (&x, &y) in a.iter().zip(b.iter()) {
        match (x.is_finite(), y.is_finite()) {
            (true, true) => {
                let d = (x as f64 - y as f64).abs();
                max = max.max(d);
                sq += d * d;
                n += 1;
            }
            (false, false) => {}
            _ => mismatch += 1,
        }
    }
    (max, (sq / n.max(1) as f64).sqrt(), mismatch)
}

fn diff_json(a: &Array3<f32>, b: &Array3<f32>) -> Value {
    let (max, rms, mismatch) = diff(a, b);
    json!({ "max_abs": max, "rms": rms, "nan_mismatch": mismatch })
}

fn identical_bits(a: &Array3<f32>, b: &Array3<f32>) -> bool {
    a.shape() == b.shape()
        && a.iter()
            .zip(b.iter())
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

/// Samples the brute force takes for an n³ volume (only in-volume samples are taken).
fn brute_samples(n: usize, r: usize) -> f64 {
    let axis: usize = (0..n)
        .map(|c| (c + r).min(n - 1) - c.saturating_sub(r) + 1)
        .sum();
    (axis as f64).powi(3)
}

// ---- a: the thesis grid -------------------------------------------------------------------

fn part_a(cfg: &Config) -> Value {
    let (one, two) = (pool(1), pool(2));
    let mut rows = Vec::new();
    for n in [50, 100, 150, 200, 250] {
        let v = Array3::from_elem([n; 3], 0.5f32);
        for r in [2, 4, 6, 8, 10] {
            let p = |a| params(boxm(r), 0.0, 1.0, a);
            let est = brute_samples(n, r);
            let brute = (est <= cfg.brute_max)
                .then(|| time_of(&one, cfg.reps, v.view(), &p(Algorithm::Brute)));
            let cached = time_of(
                &one,
                cfg.reps,
                v.view(),
                &p(Algorithm::Cached(Accumulator::Integer)),
            );
            let fast1 = time_of(&one, cfg.reps, v.view(), &p(Algorithm::Auto));
            let fast2 = time_of(&two, cfg.reps, v.view(), &p(Algorithm::Auto));
            let reference = brute.as_ref().map(|b| &b.1).unwrap_or(&cached.1);
            eprintln!(
                "occlusion a: {n}^3 r={r}: brute {} cached {:.3} s, fast {:.4} / {:.4} s",
                brute
                    .as_ref()
                    .map(|b| format!("{:.3} s", b.0.best))
                    .unwrap_or("skipped".into()),
                cached.0.best,
                fast1.0.best,
                fast2.0.best
            );
            rows.push(json!({
                "n": n, "r": r,
                "brute": brute.as_ref().map(|b| json!({
                    "time": b.0.json(), "samples": b.2.samples,
                })),
                "brute_samples_formula": est,
                "cached": { "time": cached.0.json(), "samples": cached.2.samples,
                            "phases": cached.2.phases },
                "fast_algorithm": p(Algorithm::Auto).resolved_algorithm().map(|a| a.name()).ok(),
                "fast1": fast1.0.json(),
                "fast2": fast2.0.json(),
                "reference": if brute.is_some() { "brute" } else { "cached" },
                "cached_vs_reference": diff_json(&cached.1, reference),
                "fast_vs_reference": diff_json(&fast2.1, reference),
                "fast1_identical_fast2": identical_bits(&fast1.1, &fast2.1),
            }));
        }
    }
    json!({ "brute_max_samples": cfg.brute_max, "rows": rows })
}

// ---- b: scaling against scipy and a plain copy -------------------------------------------

fn part_b(cfg: &Config) -> Value {
    let (one, two) = (pool(1), pool(2));
    let mut sizes = Vec::new();
    for n in [256usize, 512] {
        let v = random_volume(n, SEED + n as u64);
        let volume_file = cfg.work.as_ref().map(|w| {
            let path = w.join(format!("occ_random_{n}.f32"));
            write_raw(&path, &v);
            path
        });
        // The ceiling: copying the volume's f32 bytes once, into memory already touched.
        let src = v.as_slice().expect("standard layout");
        let mut dst = vec![1.0f32; src.len()];
        let copy1 = one
            .install(|| {
                best_of(cfg.reps.max(5), || {
                    dst.copy_from_slice(src);
                    std::hint::black_box(dst[dst.len() / 2])
                })
            })
            .0;
        let copy2 = two
            .install(|| {
                best_of(cfg.reps.max(5), || {
                    dst.par_chunks_mut(1 << 20)
                        .zip(src.par_chunks(1 << 20))
                        .for_each(|(d, s)| d.copy_from_slice(s));
                    std::hint::black_box(dst[dst.len() / 2])
                })
            })
            .0;
        drop(dst);
        let mut rows = Vec::new();
        let mut ours_file = None;
        for r in [2, 4, 8, 16, 32] {
            let p = params(boxm(r), 0.0, 1.0, Algorithm::Auto);
            let (t1, o1, _) = time_of(&one, cfg.reps, v.view(), &p);
            drop(o1);
            let (t2, o2, _) = time_of(&two, cfg.reps, v.view(), &p);
            if n == 256 && r == 2 {
                if let Some(w) = &cfg.work {
                    let path = w.join("occ_random_256_r2_ours.f32");
                    write_raw(&path, &o2);
                    ours_file = Some(path);
                }
            }
            eprintln!(
                "occlusion b: {n}^3 r={r}: fast {:.3} s (1 thread), {:.3} s (2 threads); copy {:.3} s",
                t1.best, t2.best, copy1.best
            );
            rows.push(json!({
                "r": r, "fast1": t1.json(), "fast2": t2.json(),
                "fast_algorithm": p.resolved_algorithm().map(|a| a.name()).ok(),
            }));
        }
        sizes.push(json!({
            "n": n, "voxels": v.len(), "bytes_f32": 4 * v.len(),
            "copy1": copy1.json(), "copy2": copy2.json(),
            "volume_file": volume_file, "ours_r2_file": ours_file,
            "rows": rows,
        }));
    }
    json!({ "seed_base": SEED, "sizes": sizes })
}

// ---- c: bricking ----------------------------------------------------------------------------

/// The box of `shape` voxels at `origin` of `v`, NaN where it lies outside.
fn haloed(v: ArrayView3<f32>, origin: [isize; 3], shape: [usize; 3]) -> Array3<f32> {
    // As `bricks::window` does: zeroed memory, NaN only where the tile leaves the volume.
    let mut t = Array3::zeros(shape);
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let lo = [0, 1, 2].map(|a| origin[a].max(0) as usize);
    let hi = [0, 1, 2].map(|a| (origin[a] + shape[a] as isize).clamp(0, n[a] as isize) as usize);
    for a in 0..3 {
        let (inside0, inside1) = (
            (lo[a] as isize - origin[a]) as usize,
            (hi[a] as isize - origin[a]) as usize,
        );
        t.slice_axis_mut(ndarray::Axis(a), (0..inside0).into())
            .fill(f32::NAN);
        t.slice_axis_mut(ndarray::Axis(a), (inside1.max(inside0)..shape[a]).into())
            .fill(f32::NAN);
    }
    if (0..3).all(|a| lo[a] < hi[a]) {
        let o = [0, 1, 2].map(|a| (lo[a] as isize - origin[a]) as usize);
        t.slice_mut(s![
            o[0]..o[0] + hi[0] - lo[0],
            o[1]..o[1] + hi[1] - lo[1],
            o[2]..o[2] + hi[2] - lo[2]
        ])
        .assign(&v.slice(s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]]));
    }
    t
}

/// The volume cut into tiles of `tile` voxels, each read with a halo of the radii and computed
/// by `occlusion_tile`, tiles in parallel; the interiors assembled into one volume.
fn bricked(v: &Array3<f32>, p: &Params, tile: [usize; 3]) -> (Array3<f32>, u64) {
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let r = p.mask.radii;
    let mut starts = Vec::new();
    for x in (0..n[0]).step_by(tile[0]) {
        for y in (0..n[1]).step_by(tile[1]) {
            for z in (0..n[2]).step_by(tile[2]) {
                starts.push([x, y, z]);
            }
        }
    }
    // Each tile's interior goes into the output as soon as it is done (the copies overlap
    // other tiles' work, as the store driver's writes do).
    let out = std::sync::Mutex::new(seisocc::occlusion::scratch::output_zeros(n)); // every voxel is written
    let read: u64 = starts
        .par_iter()
        .map(|&lo| {
            let size = [0, 1, 2].map(|a| tile[a].min(n[a] - lo[a]));
            let origin = [0, 1, 2].map(|a| lo[a] as isize - r[a] as isize);
            let shape = [0, 1, 2].map(|a| size[a] + 2 * r[a]);
            let data = haloed(v.view(), origin, shape);
            let (o, _) = occlusion_tile(
                &Tile {
                    data: data.view(),
                    origin,
                    volume: n,
                },
                p,
            )
            .expect("parameters accepted");
            let d = o.shape().to_vec();
            out.lock()
                .expect("not poisoned")
                .slice_mut(s![
                    lo[0]..lo[0] + d[0],
                    lo[1]..lo[1] + d[1],
                    lo[2]..lo[2] + d[2]
                ])
                .assign(&o);
            shape.iter().product::<usize>() as u64
        })
        .sum();
    let out = out.into_inner().expect("not poisoned");
    (out, read)
}

/// The volume cut into tiles of `tile` voxels, each a view of the volume with the part of its
/// halo inside the volume (the rest virtual), computed by `occlusion_into` straight into its
/// part of the output, tiles in parallel: what bricking costs without copies.
fn bricked_views(v: &Array3<f32>, p: &Params, tile: [usize; 3]) -> (Array3<f32>, u64) {
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let r = p.mask.radii;
    // Allocated as occlusion_of allocates its output (transparent huge pages), so that the
    // ratio measures bricking, not page faults.
    let mut out = seisocc::occlusion::scratch::output_zeros(n);
    let mut parts = Vec::new();
    split_tiles(out.view_mut(), [0; 3], tile, &mut parts);
    let read: u64 = parts
        .into_par_iter()
        .map(|(lo, part)| {
            let size = [part.shape()[0], part.shape()[1], part.shape()[2]];
            let a = [0, 1, 2].map(|d| lo[d].saturating_sub(r[d]));
            let b = [0, 1, 2].map(|d| (lo[d] + size[d] + r[d]).min(n[d]));
            let data = v.slice(s![a[0]..b[0], a[1]..b[1], a[2]..b[2]]);
            let t = Tile {
                data,
                origin: a.map(|x| x as isize),
                volume: n,
            };
            occlusion_into(&t, p, lo, part, 1).expect("parameters accepted");
            (0..3).map(|d| (b[d] - a[d]) as u64).product::<u64>()
        })
        .sum();
    (out, read)
}

/// `view` cut into disjoint tiles of at most `tile` voxels, with their origins.
fn split_tiles<'a>(
    view: ndarray::ArrayViewMut3<'a, f32>,
    origin: [usize; 3],
    tile: [usize; 3],
    out: &mut Vec<([usize; 3], ndarray::ArrayViewMut3<'a, f32>)>,
) {
    for a in 0..3 {
        if view.shape()[a] > tile[a] {
            let (first, rest) = view.split_at(ndarray::Axis(a), tile[a]);
            let mut next = origin;
            next[a] += tile[a];
            split_tiles(first, origin, tile, out);
            split_tiles(rest, next, tile, out);
            return;
        }
    }
    out.push((origin, view));
}

fn part_c(cfg: &Config) -> Value {
    let two = pool(2);
    let n = 256;
    let v = random_volume(n, SEED + n as u64); // part b's 256³ volume
                                               // Storage bricks, 2×2 columns, and the store driver's own choice for a survey this wide at
                                               // the default 1 GiB: 4×4 columns of 64² bricks, in slabs of two bricks down the samples.
    let tilings: [(&str, [usize; 3]); 3] = [
        ("64^3", [64, 64, 64]),
        ("128x128x256", [128, 128, 256]),
        ("256x256x128", [256, 256, 128]),
    ];
    let mut rows = Vec::new();
    for r in [2, 8, 16, 32] {
        let p = params(boxm(r), 0.0, 1.0, Algorithm::Auto);
        let (whole_t, whole, _) = time_of(&two, cfg.reps, v.view(), &p);
        let mut tiled = Vec::new();
        for (name, tile) in tilings {
            let (t, (out, read)) =
                two.install(|| best_of(cfg.reps, || bricked_views(&v, &p, tile)));
            let (tc, (outc, _)) = two.install(|| best_of(cfg.reps, || bricked(&v, &p, tile)));
            eprintln!(
                "occlusion c: 256^3 r={r}: whole {:.3} s, tiles {name} {:.3} s ({:.2}x; copied with a NaN halo {:.3} s, {:.2}x)",
                whole_t.best,
                t.best,
                t.best / whole_t.best,
                tc.best,
                tc.best / whole_t.best
            );
            tiled.push(json!({
                "tiling": name, "tile": tile, "time": t.json(), "copied": tc.json(),
                "read_per_output": read as f64 / v.len() as f64,
                "identical": identical_bits(&out, &whole) && identical_bits(&outc, &whole),
            }));
        }
        rows.push(json!({ "r": r, "whole": whole_t.json(), "tiled": tiled }));
    }
    json!({ "n": n, "threads": 2, "rows": rows })
}

// ---- d: the sphere and its approximations ------------------------------------------------

fn part_d(cfg: &Config) -> Value {
    let two = pool(2);
    let n = 128;
    let volumes = [
        ("random", random_volume(n, SEED + 7), 0.0, 1.0),
        ("layered", layered_volume(n, SEED + 8), -1.5, 1.5),
    ];
    let mut rows = Vec::new();
    for (vname, v, lo, hi) in &volumes {
        for r in [4usize, 8] {
            let sphere = Mask::new(MaskShape::Ellipsoid, [r; 3]);
            let (ref_t, reference, _) = time_of(
                &two,
                cfg.reps,
                v.view(),
                &params(sphere, *lo, *hi, Algorithm::Columns),
            );
            let r_eq = (r as f64 * (std::f64::consts::PI / 6.0).cbrt()).round() as usize;
            let sigma = r as f64 / 2.0;
            let variants: Vec<(String, Mask, Algorithm)> = vec![
                (
                    format!("sphere r={r}, brute force (f64)"),
                    sphere,
                    Algorithm::Brute,
                ),
                (format!("box r={r} (same radius)"), boxm(r), Algorithm::Auto),
                (
                    format!("box r={r_eq} (same volume)"),
                    boxm(r_eq),
                    Algorithm::Auto,
                ),
                (
                    format!("gauss σ={sigma} truncated at r={r}"),
                    Mask::new(MaskShape::Gauss { sigma }, [r; 3]),
                    Algorithm::Auto,
                ),
            ];
            let mut approx = vec![json!({
                "label": format!("sphere r={r}, columns (reference)"),
                "algorithm": "columns", "mask_voxels": sphere.voxels(),
                "time": ref_t.json(), "error": diff_json(&reference, &reference),
            })];
            for (label, mask, alg) in variants {
                let p = params(mask, *lo, *hi, alg);
                let algorithm = p.resolved_algorithm().expect("supported").name();
                let (t, o, _) = time_of(&two, cfg.reps, v.view(), &p);
                eprintln!("occlusion d: {vname} r={r}: {label}: {:.3} s", t.best);
                approx.push(json!({
                    "label": label, "algorithm": algorithm, "mask_voxels": mask.voxels(),
                    "time": t.json(), "error": diff_json(&o, &reference),
                }));
            }
            rows.push(json!({ "volume": vname, "r": r, "variants": approx }));
        }
    }
    json!({ "n": n, "threads": 2, "rows": rows })
}

// ---- e: accumulators on hard cases -------------------------------------------------------

/// A hard case: name, volume, normalisation range, radii.
type Case = (&'static str, Array3<f32>, f64, f64, [usize; 3]);

fn part_e(cfg: &Config) -> Value {
    let two = pool(2);
    let m = 64;
    let noise = volume([m; 3], |i, _| (1e6 + normal_at(SEED + 21, i)) as f32);
    let (nlo, nhi) = noise
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &a| {
            (l.min(a as f64), h.max(a as f64))
        });
    let mut spikes = Array3::<f32>::zeros([m; 3]);
    for x in [
        [0, 0, 0],
        [63, 10, 63],
        [32, 63, 5],
        [31, 31, 31],
        [31, 31, 32],
        [8, 50, 20],
    ] {
        spikes[x] = 1e30;
    }
    let long = |shape: [usize; 3], seed: u64| {
        volume(shape, move |i, [x, y, z]| {
            (1e3 + normal_at(seed, i) + 50.0 * ((x + y + z) as f64 / 700.0).sin()) as f32
        })
    };
    // Radii: 4 on the cubes; 50 along the long axis of the columns, 1 across (a radius beyond a
    // 2-voxel axis adds nothing to the sums, and the brute force and the fast path's halo pay
    // for every offset of the mask, so [50, 50, 50] would cost minutes for the same numbers).
    let cases: Vec<Case> = vec![
        (
            "constant 1e6, range −10..2e6",
            Array3::from_elem([m; 3], 1e6),
            -10.0,
            2e6,
            [4; 3],
        ),
        ("1e6 + N(0,1), range min..max", noise, nlo, nhi, [4; 3]),
        (
            "alternating ±3e38, range ±3e38",
            volume(
                [m; 3],
                |_, [x, y, z]| if (x + y + z) % 2 == 0 { 3e38 } else { -3e38 },
            ),
            -3e38,
            3e38,
            [4; 3],
        ),
        (
            "spikes 1e30 in zeros, range 0..1e30",
            spikes,
            0.0,
            1e30,
            [4; 3],
        ),
        (
            "2×2×6000 column, 1e3 + N(0,1) + trend",
            long([2, 2, 6000], SEED + 22),
            900.0,
            1100.0,
            [1, 1, 50],
        ),
        (
            "6000×2×2 (the sweep axis long), the same",
            long([6000, 2, 2], SEED + 23),
            900.0,
            1100.0,
            [50, 1, 1],
        ),
    ];
    let mut rows = Vec::new();
    for (name, v, lo, hi, r) in &cases {
        let shape = v.shape().to_vec();
        let p = |a| params(Mask::new(MaskShape::Box, *r), *lo, *hi, a);
        let (bt, reference, _) = time_of(&two, cfg.reps, v.view(), &p(Algorithm::Brute));
        let mut kernels = vec![json!({
            "kernel": "brute (f64, reference)", "time": bt.json(),
            "error": diff_json(&reference, &reference),
        })];
        for (label, alg) in [
            ("cached, Integer", Algorithm::Cached(Accumulator::Integer)),
            ("cached, F64", Algorithm::Cached(Accumulator::F64)),
            (
                "cached, F32 (the thesis's)",
                Algorithm::Cached(Accumulator::F32),
            ),
            ("fast (auto: separable)", Algorithm::Auto),
        ] {
            let (t, o, _) = time_of(&two, cfg.reps, v.view(), &p(alg));
            kernels.push(
                json!({ "kernel": label, "time": t.json(), "error": diff_json(&o, &reference) }),
            );
        }
        eprintln!("occlusion e: {name} done");
        rows.push(
            json!({ "case": name, "shape": shape, "r": r, "range": [lo, hi], "kernels": kernels }),
        );
    }
    json!({ "threads": 2, "rows": rows })
}

fn main() {
    let cfg = parse_args();
    if let Some(w) = &cfg.work {
        std::fs::create_dir_all(w).expect("work directory");
    }
    let started = Instant::now();
    let mut out = serde_json::Map::new();
    out.insert("reps".into(), json!(cfg.reps));
    out.insert(
        "threads_available".into(),
        json!(std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)),
    );
    type Part = fn(&Config) -> Value;
    let parts: [(char, Part); 5] = [
        ('a', part_a),
        ('b', part_b),
        ('c', part_c),
        ('d', part_d),
        ('e', part_e),
    ];
    for (key, f) in parts {
        if cfg.parts.contains(&key) {
            let t = Instant::now();
            let mut v = f(&cfg);
            v["seconds"] = json!(t.elapsed().as_secs_f64());
            out.insert(key.to_string(), v);
            // Written after every part, so a part that fails later loses nothing.
            std::fs::write(&cfg.out, serde_json::to_string_pretty(&out).expect("json"))
                .expect("write --out");
        }
    }
    out.insert("seconds".into(), json!(started.elapsed().as_secs_f64()));
    std::fs::write(&cfg.out, serde_json::to_string_pretty(&out).expect("json"))
        .expect("write --out");
    eprintln!(
        "occlusion: wrote {} in {:.0} s",
        cfg.out.display(),
        started.elapsed().as_secs_f64()
    );
}
