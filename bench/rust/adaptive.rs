//! `bench/run adaptive`: local histograms by the thesis's three versions (§6.1.2) — brute force
//! per voxel, incremental along lines (previous histogram + difference histogram), and our box
//! sums of bin indicators — over every voxel of seeded blocks, checked equal; then a whole
//! selection (`seisocc::adaptive::select`) on a store when one is given.
//!
//! ```text
//! cargo bench --bench adaptive -- --out BLOCK.md [--store SURVEY.zarr] [--reps N]
//! ```
//!
//! Single-threaded histogram rows (the versions' own cost, not the machine's cores); the
//! selection runs on every core. Ratios are the point: the machines are shared. Nothing here
//! asserts on a time.

use std::time::Instant;

use ndarray::Array3;

use seisocc::adaptive::histogram::{box_indicators, brute, incremental_line, INVALID};
use seisocc::adaptive::kmeans::SplitMix;
use seisocc::adaptive::{select, SelectOptions};

fn block(n: usize, bins: usize, seed: u64) -> Array3<u16> {
    let mut rng = SplitMix(seed);
    Array3::from_shape_simple_fn([n, n, n], || {
        let z = rng.next_u64();
        if z % 64 == 0 {
            INVALID
        } else {
            (z % bins as u64) as u16
        }
    })
}

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut t_best = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let v = f();
        t_best = t_best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (t_best, out.expect("one run"))
}

/// A checksum of every voxel's histogram (weighted so that a moved count changes it).
fn fold(sum: u64, h: &[u32], voxel: u64) -> u64 {
    h.iter().enumerate().fold(sum, |s, (b, c)| {
        s.wrapping_add((*c as u64).wrapping_mul(voxel.wrapping_mul(31).wrapping_add(b as u64 + 1)))
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let out = get("--out").unwrap_or_else(|| "adaptive.block.md".into());
    let reps: usize = get("--reps").and_then(|v| v.parse().ok()).unwrap_or(2);
    let mut md = vec![
        "## adaptive: local histograms and mapping selection\n".to_string(),
        format!("- date: `{}`", date()),
        format!(
            "- machine: {} cores (histogram rows: one thread; the selection: every core)\n",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        "Local histograms of every voxel of a seeded n³ block (1/64 of its voxels invalid), box radius r, best of the runs; the three versions' checksums over every histogram must agree.\n".into(),
        "| n³ | r | bins | brute s | incremental s | box indicators s | brute / incremental | brute / box | equal |".into(),
        "|---|---|---|---|---|---|---|---|---|".into(),
    ];
    for (n, r, bins) in [
        (32, 2, 16),
        (32, 4, 16),
        (48, 4, 64),
        (48, 8, 64),
        (64, 8, 32),
    ] {
        let b = block(n, bins, 7 + n as u64);
        let v = b.view();
        let (t_brute, c_brute) = best(reps, || {
            let mut sum = 0u64;
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        let h = brute(&v, bins, r, [i, j, k]);
                        sum = fold(sum, &h, ((i * n + j) * n + k) as u64);
                    }
                }
            }
            sum
        });
        let (t_inc, c_inc) = best(reps, || {
            let mut sum = 0u64;
            for i in 0..n {
                for j in 0..n {
                    for (k, h) in incremental_line(&v, bins, r, [i, j]).iter().enumerate() {
                        sum = fold(sum, h, ((i * n + j) * n + k) as u64);
                    }
                }
            }
            sum
        });
        let (t_box, c_box) = best(reps, || {
            let counts = box_indicators(&v, bins, r);
            let mut sum = 0u64;
            let mut h = vec![0u32; bins];
            for i in 0..n {
                for j in 0..n {
                    for k in 0..n {
                        for (hb, c) in h.iter_mut().zip(&counts) {
                            *hb = c[[i, j, k]];
                        }
                        sum = fold(sum, &h, ((i * n + j) * n + k) as u64);
                    }
                }
            }
            sum
        });
        let equal = c_brute == c_inc && c_inc == c_box;
        eprintln!("{n}³ r {r} bins {bins}: brute {t_brute:.3} incremental {t_inc:.3} box {t_box:.3} equal {equal}");
        md.push(format!(
            "| {n}³ | {r} | {bins} | {t_brute:.3} | {t_inc:.3} | {t_box:.3} | {:.1}× | {:.1}× | {} |",
            t_brute / t_inc,
            t_brute / t_box,
            if equal { "yes" } else { "**NO**" }
        ));
    }
    if let Some(store) = get("--store") {
        md.push(String::new());
        md.push(format!(
            "Whole selections on `{store}` (every candidate rated; keys of every voxel in the interval, then local histograms by brute force at the sampled voxels only):\n"
        ));
        md.push("| radius | interval | bins | k | samples | bricks read | s | winner |".into());
        md.push("|---|---|---|---|---|---|---|---|".into());
        for (radius, interval, sample) in [
            (4, (0.0, 1.0), 20_000),
            (8, (0.5, 0.66), 20_000),
            (8, (0.5, 0.66), 100_000),
        ] {
            let opts = SelectOptions {
                radius,
                interval,
                sample,
                ..SelectOptions::default()
            };
            match select(std::path::Path::new(&store), &opts) {
                Ok(sel) => md.push(format!(
                    "| {radius} | {}:{} | {} | {} | {} | {} | {:.2} | `{}` |",
                    interval.0,
                    interval.1,
                    opts.bins,
                    opts.k,
                    sel.samples,
                    sel.bricks_read,
                    sel.seconds,
                    sel.winner
                )),
                Err(e) => md.push(format!(
                    "| {radius} | — | — | — | — | — | — | failed: {e} |"
                )),
            }
        }
    }
    std::fs::write(&out, md.join("\n") + "\n").expect("write the block");
}

fn date() -> String {
    std::process::Command::new("date")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}
