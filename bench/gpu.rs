//! The GPU half of `bench/run gpu`: the GPU box occlusion against our CPU path, same machine,
//! same volumes, and whether the bits agree.
//!
//! ```text
//! cargo bench --bench gpu -- --out FILE.json [--reps N]
//! ```
//!
//! Rows: the thesis grid (constant cubes 50³…250³, r = 2…10, box mask, zero boundary) and seeded
//! random 256³ and 512³ volumes at r = 2, 8, 16, 32. Per row: the CPU fast path on every thread
//! (`occlusion_of`), the GPU path (`occlusion_into_gpu`: quantise on the CPU, upload, three
//! dispatches, download, divide on the CPU) with its stage times, and whether the results are
//! bit-identical. On a software adapter (lavapipe) only the correctness means anything; the
//! report says so. Nothing here asserts on a time.

use std::time::Instant;

use ndarray::Array3;
use serde_json::{json, Value};

use seisocc::occlusion::gpu::{occlusion_into_gpu, Gpu};
use seisocc::occlusion::{
    occlusion_of, Algorithm, BoundaryMode, Mapping, Mask, MaskShape, Normalisation, Params, Tile,
};

fn params(r: usize) -> Params {
    Params {
        norm: Normalisation { lo: 0.0, hi: 1.0 },
        mapping: Mapping::Linear,
        mask: Mask::new(MaskShape::Box, [r; 3]),
        boundary: BoundaryMode::Zero,
        algorithm: Algorithm::Auto,
    }
}

/// Seeded uniform values in [0, 1) (splitmix64).
fn random(n: usize, seed: u64) -> Array3<f32> {
    let mut s = seed;
    Array3::from_shape_simple_fn([n, n, n], || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    })
}

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.expect("one run"))
}

fn row(gpu: &Gpu, name: &str, v: &Array3<f32>, r: usize, reps: usize) -> Value {
    let p = params(r);
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    let (cpu_s, (cpu, _)) = best(reps, || occlusion_of(v.view(), &p).expect("parameters"));
    gpu.take_timings();
    let (gpu_s, out) = best(reps, || {
        let mut out = Array3::<f32>::zeros(n);
        let tile = Tile {
            data: v.view(),
            origin: [0; 3],
            volume: n,
        };
        occlusion_into_gpu(gpu, &tile, &p, [0; 3], out.view_mut()).expect("GPU");
        out
    });
    let stages = gpu.take_timings();
    let identical = out
        .iter()
        .zip(cpu.iter())
        .all(|(a, b)| a.to_bits() == b.to_bits());
    let max_abs = out
        .iter()
        .zip(cpu.iter())
        .map(|(a, b)| (a - b).abs() as f64)
        .fold(0.0, f64::max);
    let runs = reps.max(1) as f64;
    eprintln!("gpu {name} r={r}: cpu {cpu_s:.4} s, gpu {gpu_s:.4} s, identical {identical}");
    json!({
        "case": name, "n": n, "r": r, "cpu_s": cpu_s, "gpu_s": gpu_s,
        "upload_s": stages.upload / runs, "compute_s": stages.compute / runs, "download_s": stages.download / runs,
        "dispatches": stages.dispatches as f64 / runs,
        "bytes_uploaded": (n.iter().map(|&d| d + 2 * r).product::<usize>() * 8),
        "identical": identical, "max_abs_diff": max_abs,
    })
}

fn main() {
    let mut out_path = None;
    let mut reps = 3;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out_path = args.next(),
            "--reps" => reps = args.next().and_then(|v| v.parse().ok()).unwrap_or(3),
            "--bench" => {}
            _ => {}
        }
    }
    let Some(out_path) = out_path else {
        // `cargo test --benches` runs the target as a smoke test: nothing to measure.
        return;
    };
    let result = match Gpu::new(true, None) {
        Err(e) => json!({ "error": e.to_string() }),
        Ok(gpu) => {
            let mut rows = Vec::new();
            for n in [50, 100, 150, 200, 250] {
                let v = Array3::from_elem([n, n, n], 0.5f32);
                for r in [2, 4, 6, 8, 10] {
                    rows.push(row(&gpu, &format!("constant {n}^3"), &v, r, reps));
                }
            }
            let software = gpu.adapter.device_type == "Cpu";
            for n in [256, 512] {
                let v = random(n, 7 + n as u64);
                for r in [2, 8, 16, 32] {
                    // On a software adapter the 512³ rows take minutes and say nothing more.
                    if software && n == 512 && r > 2 {
                        continue;
                    }
                    rows.push(row(&gpu, &format!("random {n}^3"), &v, r, reps.min(2)));
                }
            }
            json!({ "adapter": gpu.adapter, "threads": rayon::current_num_threads(), "rows": rows })
        }
    };
    std::fs::write(
        &out_path,
        serde_json::to_string_pretty(&result).expect("json"),
    )
    .expect("write --out");
}
