//! `bench/run bilateral`: bilateral (edge-preserving) occlusion, its speed against its error,
//! and what it changes on the thesis's scenes. Writes a JSON file and a Markdown block.
//!
//! ```text
//! cargo bench --bench bilateral -- --out FILE.json --block FILE.md [--reps N]
//! ```
//!
//! - kernels: seeded uniform random and layered 256³ volumes, box mask r = 4, 8 and 16,
//!   normalized boundary, σr = 0.05, 0.1, 0.2: the box kernel (the fused sweep), the histogram
//!   kernel with B = 8, 16 and its default (and at r = 8 the level kernel with its default),
//!   each one's time over the box's, and its max error against the f64 brute force on a 24³
//!   block at the centre;
//! - spheres (`seisocc synth spheres`, 96³): box against bilateral (σr = 0.1) at r = 4, 8, 16:
//!   the two spheres' separation (|mean_A − mean_B| / pooled σ of the occlusion of their
//!   voxels) and the 10–90% width of the radial occlusion profile across sphere A's surface;
//! - channel (`seisocc synth channel`, 96×96×128): the occlusion profile across the channel at
//!   its centre time, aligned on its centre line and averaged over inlines, and the width
//!   where it is nearer the channel's level than the background's, against the true width.
//!
//! Times are best of `--reps` wall-clock runs; nothing here asserts on a time.

use std::time::Instant;

use ndarray::{s, Array3};
use rayon::prelude::*;
use serde_json::{json, Value};

use seisocc::occlusion::{
    occlusion_into, occlusion_of, Algorithm, BoundaryMode, Mapping, Mask, MaskShape, Normalisation,
    Params, Tile,
};
use seisocc::segy::{Endian, SampleFormat};
use seisocc::synth::{SynthKind, SynthSpec};

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let (mut best, mut last) = (f64::INFINITY, None);
    for _ in 0..reps.max(1) {
        drop(last.take());
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.expect("one run"))
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform(seed: u64, i: u64) -> f64 {
    (splitmix(seed ^ i.wrapping_mul(0xD1B5_4A32_D192_ED03)) >> 11) as f64 / (1u64 << 53) as f64
}

fn volume(n: usize, f: impl Fn(u64, [usize; 3]) -> f32 + Sync) -> Array3<f32> {
    let data: Vec<f32> = (0..n * n * n)
        .into_par_iter()
        .map(|i| f(i as u64, [i / (n * n), (i / n) % n, i % n]))
        .collect();
    Array3::from_shape_vec([n; 3], data).expect("shape")
}

/// Folded layers along the samples plus noise, in about ±1.3.
fn layered(n: usize) -> Array3<f32> {
    volume(n, |i, [x, y, z]| {
        let (x, y, z) = (x as f64, y as f64, z as f64);
        let depth = z + 6.0 * (x / 14.0).sin() + 4.0 * (y / 11.0 + 1.0).sin();
        ((depth / 2.0).sin() + 0.3 * (uniform(9, i) - 0.5)) as f32
    })
}

fn params(mask: Mask, (lo, hi): (f64, f64), algorithm: Algorithm) -> Params {
    Params {
        norm: Normalisation { lo, hi },
        mapping: Mapping::Linear,
        mask,
        boundary: BoundaryMode::Normalized,
        algorithm,
    }
}

fn bilateral(mut p: Params, sigma: f64) -> Params {
    p.mask.range_sigma = Some(sigma);
    p
}

/// Max |a − b| over the 24³ block at the volume's centre, `b` the brute force there.
fn centre_error(v: &Array3<f32>, p: &Params, fast: &Array3<f32>) -> f64 {
    let n = v.shape()[0];
    let (c0, m) = (n / 2 - 12, 24);
    let tile = Tile {
        data: v.view(),
        origin: [0; 3],
        volume: [n; 3],
    };
    let brute = Params {
        algorithm: Algorithm::Brute,
        ..p.clone()
    };
    let mut out = Array3::<f32>::zeros([m; 3]);
    occlusion_into(&tile, &brute, [c0; 3], out.view_mut(), 2).expect("brute");
    let f = fast.slice(s![c0..c0 + m, c0..c0 + m, c0..c0 + m]);
    f.iter()
        .zip(out.iter())
        .map(|(a, b)| (a - b).abs() as f64)
        .fold(0.0, f64::max)
}

fn levels_rows(reps: usize) -> Vec<Value> {
    let mut rows = Vec::new();
    let n = 256;
    let cases = [
        (
            "random 256³",
            volume(n, |i, _| uniform(7, i) as f32),
            (0.0, 1.0),
        ),
        ("layered 256³", layered(n), (-1.3, 1.3)),
    ];
    for (name, v, range) in &cases {
        for r in [4usize, 8, 16] {
            let mask = Mask::new(MaskShape::Box, [r; 3]);
            let (box_s, _) = best(reps, || {
                occlusion_of(v.view(), &params(mask, *range, Algorithm::Auto))
            });
            for sigma in [0.05, 0.1, 0.2] {
                let bins = seisocc::occlusion::params::default_bins(sigma);
                let mut kernels: Vec<(Algorithm, bool)> = [8, 16]
                    .into_iter()
                    .filter(|&b| b != bins)
                    .map(|b| (Algorithm::Histogram(b), false))
                    .collect();
                kernels.push((Algorithm::Histogram(bins), true));
                if r == 8 {
                    // The level kernel, the one every mask and the GPU take, as the peer.
                    let levels = seisocc::occlusion::params::default_levels(sigma);
                    kernels.push((Algorithm::Levels(levels), true));
                }
                for (algorithm, default) in kernels {
                    let p = bilateral(params(mask, *range, algorithm), sigma);
                    let (t, (o, _)) = best(reps.min(2), || {
                        occlusion_of(v.view(), &p).expect("bilateral")
                    });
                    let err = centre_error(v, &p, &o);
                    let b = match algorithm {
                        Algorithm::Histogram(b) | Algorithm::Levels(b) => b,
                        _ => unreachable!("a bilateral kernel"),
                    };
                    eprintln!("bilateral {name} r={r} σr={sigma} {} B={b}: {t:.2} s ({:.1}× box), max err {err:.1e}", algorithm.name(), t / box_s);
                    rows.push(
                        json!({"case": name, "r": r, "sigma": sigma, "kernel": algorithm.name(),
                        "levels": b, "default": default, "box_s": box_s, "levels_s": t,
                        "ratio": t / box_s, "max_err": err}),
                    );
                }
            }
        }
    }
    rows
}

fn synth(kind: SynthKind, dims: [usize; 3]) -> Array3<f32> {
    let spec = SynthSpec {
        kind,
        dims,
        seed: 1,
        format: SampleFormat::Ieee32,
        endian: Endian::Big,
    };
    let mut v = Array3::<f32>::zeros(dims);
    for il in 0..dims[0] {
        for xl in 0..dims[1] {
            let mut row = v.slice_mut(s![il, xl, ..]);
            spec.trace(il, xl, row.as_slice_mut().expect("contiguous"));
        }
    }
    v
}

/// The 0.1 and 99.9 percentiles (the CLI's default range).
fn percentiles(v: &Array3<f32>) -> (f64, f64) {
    let mut a: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
    a.sort_by(f32::total_cmp);
    let at = |q: f64| a[((a.len() - 1) as f64 * q).round() as usize] as f64;
    (at(0.001), at(0.999))
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt(),
    )
}

/// The distance from `lo`'s level where a profile first passes `lo + q·(hi − lo)`.
fn crossing(profile: &[f64], q: f64) -> f64 {
    let (a, b) = (profile[0], profile[profile.len() - 1]);
    let level = a + q * (b - a);
    for d in 1..profile.len() {
        let (p, c) = (profile[d - 1], profile[d]);
        if (p - level) * (c - level) <= 0.0 && p != c {
            return (d - 1) as f64 + (level - p) / (c - p);
        }
    }
    f64::NAN
}

fn spheres_rows() -> Vec<Value> {
    let n = 96;
    let v = synth(SynthKind::Spheres, [n; 3]);
    let range = percentiles(&v);
    let half = 0.2 * n as f64;
    let radius = 0.6 * half;
    let centres = [0.28, 0.72].map(|f| [f * n as f64, 0.5 * n as f64, 0.5 * n as f64]);
    let dist = |p: [usize; 3], c: [f64; 3]| {
        (0..3)
            .map(|a| (p[a] as f64 - c[a]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut rows = Vec::new();
    for r in [4usize, 8, 16] {
        let mask = Mask::new(MaskShape::Box, [r; 3]);
        for (kind, p) in [
            ("box", params(mask, range, Algorithm::Auto)),
            (
                "bilateral σr 0.1",
                bilateral(params(mask, range, Algorithm::Auto), 0.1),
            ),
        ] {
            let (o, _) = occlusion_of(v.view(), &p).expect("occlusion");
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let mut shells = vec![(0.0, 0usize); 19];
            for (idx, &val) in o.indexed_iter() {
                let p = [idx.0, idx.1, idx.2];
                let (da, db) = (dist(p, centres[0]), dist(p, centres[1]));
                if da <= radius - 1.0 {
                    a.push(val as f64);
                } else if db <= radius - 1.0 {
                    b.push(val as f64);
                }
                if (da as usize) < shells.len() {
                    let s = &mut shells[da as usize];
                    s.0 += val as f64;
                    s.1 += 1;
                }
            }
            let ((ma, sa), (mb, sb)) = (mean_sd(&a), mean_sd(&b));
            let separation = (ma - mb).abs() / ((sa * sa + sb * sb) / 2.0).sqrt();
            let profile: Vec<f64> = shells.iter().map(|s| s.0 / s.1.max(1) as f64).collect();
            let width = crossing(&profile, 0.9) - crossing(&profile, 0.1);
            eprintln!("spheres r={r} {kind}: separation {separation:.2} σ, 10–90% width {width:.1} voxels");
            rows.push(
                json!({"r": r, "kind": kind, "separation": separation, "width": width,
                             "sphere_radius": radius, "profile": profile}),
            );
        }
    }
    rows
}

fn channel_rows() -> Vec<Value> {
    let dims = [96, 96, 128];
    let v = synth(SynthKind::Channel, dims);
    let range = percentiles(&v);
    let [ni, nx, ns] = dims.map(|d| d as f64);
    let true_width = 2.0 * (nx / 16.0).max(2.0);
    let mut rows = Vec::new();
    for r in [4usize, 8, 16] {
        let mask = Mask::new(MaskShape::Box, [r; 3]);
        for (kind, p) in [
            ("box", params(mask, range, Algorithm::Auto)),
            (
                "bilateral σr 0.05",
                bilateral(params(mask, range, Algorithm::Auto), 0.05),
            ),
        ] {
            let (o, _) = occlusion_of(v.view(), &p).expect("occlusion");
            // Offsets −30..=30 crosslines from the centre line, averaged over inlines.
            let mut profile = vec![(0.0, 0usize); 61];
            for il in 0..dims[0] {
                let phase = std::f64::consts::TAU * il as f64 / (ni / 1.5).max(1.0);
                let cx = nx / 2.0 + nx / 5.0 * phase.sin();
                let ct = (ns / 2.0 + ns / 12.0 * (phase / 2.0).sin()).round() as usize;
                for (k, slot) in profile.iter_mut().enumerate() {
                    let xl = (cx + k as f64 - 30.0).round();
                    if xl >= 0.0 && xl < nx {
                        let val = o[[il, xl as usize, ct]] as f64;
                        slot.0 += val;
                        slot.1 += 1;
                    }
                }
            }
            let profile: Vec<f64> = profile.iter().map(|s| s.0 / s.1.max(1) as f64).collect();
            let (inside, outside) = (profile[30], (profile[0] + profile[60]) / 2.0);
            let mid = (inside + outside) / 2.0;
            // The run of crosslines around the centre line on the channel's side of the midpoint.
            let on = |k: usize| (profile[k] - mid) * (inside - mid) > 0.0;
            let left = (0..=30).rev().take_while(|&k| on(k)).count();
            let right = (30..61).take_while(|&k| on(k)).count();
            let width = (left + right).saturating_sub(1) as f64;
            eprintln!(
                "channel r={r} {kind}: width {width} voxels (true {true_width}), contrast {:.3}",
                inside - outside
            );
            rows.push(
                json!({"r": r, "kind": kind, "width": width, "true_width": true_width,
                             "contrast": inside - outside}),
            );
        }
    }
    rows
}

fn md_table(head: &[&str], rows: Vec<Vec<String>>) -> String {
    let mut t = format!(
        "| {} |\n|{}|\n",
        head.join(" | "),
        head.iter().map(|_| "---").collect::<Vec<_>>().join("|")
    );
    for r in rows {
        t += &format!("| {} |\n", r.join(" | "));
    }
    t
}

fn block(levels: &[Value], spheres: &[Value], channel: &[Value]) -> String {
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let mut out = String::new();
    out += &format!("Box mask, normalized boundary, linear mapping; {} threads. Kernels: *histogram* (the CPU's for boxes: one sweep of local histograms over B cubic B-splines in intensity, the range weight fitted by least squares) and *levels* (B levels, each summed by the mask's kernel: every mask, and the GPU), at r = 8 as the peer. *s / box s*: the kernel's time over the box sweep's at the same radius (the goal: at most 8×). *max err*: against the f64 brute force on the 24³ block at the volume's centre (the goal: 1e-3). Default B: 1/(0.35·σr) + 1 levels; 1/(0.6·σr) + 3 B-splines, rounded up to a multiple of 8.\n\n", rayon::current_num_threads());
    out += &md_table(
        &[
            "volume",
            "r",
            "σr",
            "B",
            "box s",
            "kernel",
            "kernel s",
            "kernel / box",
            "max err",
        ],
        levels
            .iter()
            .map(|v| {
                vec![
                    v["case"].as_str().unwrap_or("").to_string(),
                    v["r"].to_string(),
                    v["sigma"].to_string(),
                    format!(
                        "{}{}",
                        v["levels"],
                        if v["default"].as_bool() == Some(true) {
                            " (default)"
                        } else {
                            ""
                        }
                    ),
                    format!("{:.3}", f(v, "box_s")),
                    v["kernel"].as_str().unwrap_or("").to_string(),
                    format!("{:.2}", f(v, "levels_s")),
                    format!("{:.1}×", f(v, "ratio")),
                    format!("{:.1e}", f(v, "max_err")),
                ]
            })
            .collect(),
    );
    // The goals hold for `auto`'s kernel on a box: the histogram at its default B.
    let defaults: Vec<&Value> = levels
        .iter()
        .filter(|v| v["default"].as_bool() == Some(true) && v["kernel"] == "histogram")
        .collect();
    let within = defaults.iter().all(|v| f(v, "max_err") <= 1e-3);
    let fast = defaults.iter().filter(|v| f(v, "ratio") <= 8.0).count();
    out += &format!("\nGoals, the histogram kernel with its default B: within 1e-3 on {} of {} rows ({}); at most 8× the box on {} of {} rows.\n\n",
        defaults.iter().filter(|v| f(v, "max_err") <= 1e-3).count(), defaults.len(),
        if within { "**met**" } else { "**not met**" }, fast, defaults.len());
    out += "**Spheres** (`synth spheres`, 96³; two spheres of the same intensity in cubes of −2 and +2; box mask, normalized): separation of the two spheres along occlusion, and the 10–90% width of the radial occlusion profile across sphere A's surface (its radius 11.5 voxels; the data's own edge is one voxel wide).\n\n";
    out += &md_table(
        &["r", "occlusion", "separation (σ)", "10–90% width (voxels)"],
        spheres
            .iter()
            .map(|v| {
                vec![
                    v["r"].to_string(),
                    v["kind"].as_str().unwrap_or("").into(),
                    format!("{:.2}", f(v, "separation")),
                    format!("{:.1}", f(v, "width")),
                ]
            })
            .collect(),
    );
    out += "\n**Channel** (`synth channel`, 96×96×128): the occlusion profile across the channel at its centre time, aligned on its centre line and averaged over the inlines; width = crosslines nearer the channel's level than the background's; contrast = channel − background.\n\n";
    out += &md_table(
        &["r", "occlusion", "width (true)", "contrast"],
        channel
            .iter()
            .map(|v| {
                vec![
                    v["r"].to_string(),
                    v["kind"].as_str().unwrap_or("").into(),
                    format!("{} ({})", f(v, "width"), f(v, "true_width")),
                    format!("{:.3}", f(v, "contrast")),
                ]
            })
            .collect(),
    );
    out
}

fn main() {
    let (mut out, mut md, mut reps) = (None, None, 3);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = args.next(),
            "--block" => md = args.next(),
            "--reps" => reps = args.next().and_then(|v| v.parse().ok()).unwrap_or(3),
            _ => {}
        }
    }
    let (Some(out), Some(md)) = (out, md) else {
        // `cargo test --benches` runs the target as a smoke test: nothing to measure.
        return;
    };
    let spheres = spheres_rows();
    let channel = channel_rows();
    let levels = levels_rows(reps);
    let result = json!({"threads": rayon::current_num_threads(), "levels": levels, "spheres": spheres, "channel": channel});
    std::fs::write(&out, serde_json::to_string_pretty(&result).expect("json")).expect("--out");
    std::fs::write(&md, block(&levels, &spheres, &channel)).expect("--block");
}
