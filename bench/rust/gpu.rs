//! The GPU half of `bench/run gpu`: the GPU box occlusion against our CPU path, same machine,
//! same volumes, and whether the bits agree.
//!
//! ```text
//! cargo bench --bench gpu -- --out FILE.json [--reps N]
//! ```
//!
//! Rows: the thesis grid (constant cubes 50³…250³, r = 2…10, box mask, zero boundary), by the
//! box kernel and by the thesis's cached kernel (on a software adapter only up to 100³: it is
//! O(r²) per voxel), and seeded random 256³ and 512³ volumes (1024³ on a GPU with the memory)
//! at r = 2, 8, 16, 32; then the other masks on the 256³ volume at r = 2, 4, 8 (16 on a GPU):
//! the sphere by the column kernel (exact) and the Gaussian (σ = r/3) by the convolutions
//! (f32: `identical` is false and `max_abs_diff` its error). Per row: the CPU fast path on every thread (`occlusion_of`), the GPU
//! path (`occlusion_into_gpu`: quantise on the CPU, upload, dispatches, download, divide on the
//! CPU) with its stage times, and whether the results are bit-identical. On a software adapter
//! (lavapipe) only the correctness means anything; the report says so. Nothing here asserts on
//! a time.

use std::time::Instant;

use ndarray::Array3;
use serde_json::{json, Value};

use seisocc::gpu::{AdapterChoice, GpuContext};
use seisocc::occlusion::gpu::{occlusion_into_gpu, GpuOcclusion, Kernel};
use seisocc::occlusion::{
    occlusion_of, Accumulator, Algorithm, BoundaryMode, Mapping, Mask, MaskShape, Normalisation,
    Params, Tile,
};

/// The mask each kernel computes (box, sphere, Gaussian of σ = r/3), by `kernel` on the GPU.
fn params(r: usize, kernel: Kernel) -> Params {
    let shape = match kernel {
        Kernel::Box | Kernel::Cached => MaskShape::Box,
        Kernel::Columns => MaskShape::Ellipsoid,
        Kernel::Conv => MaskShape::Gauss {
            sigma: (r as f64 / 3.0).max(0.5),
        },
        Kernel::Levels => unreachable!("no bilateral rows here: bench/rust/bilateral.rs"),
    };
    Params {
        norm: Normalisation { lo: 0.0, hi: 1.0 },
        mapping: Mapping::Linear,
        mask: Mask::new(shape, [r; 3]),
        boundary: BoundaryMode::Zero,
        algorithm: match kernel {
            Kernel::Cached => Algorithm::Cached(Accumulator::Integer),
            _ => Algorithm::Auto,
        },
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

fn row(
    gpu: &GpuOcclusion,
    name: &str,
    v: &Array3<f32>,
    r: usize,
    kernel: Kernel,
    reps: usize,
) -> Value {
    let p = params(r, kernel);
    let n = [v.shape()[0], v.shape()[1], v.shape()[2]];
    // The CPU side is always the CPU's fast path for the mask (the same bits for boxes
    // whatever the kernel).
    let fast = params(
        r,
        match kernel {
            Kernel::Cached => Kernel::Box,
            k => k,
        },
    );
    let (cpu_s, (cpu, _)) = best(reps, || occlusion_of(v.view(), &fast).expect("parameters"));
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
    eprintln!(
        "gpu {name} r={r} {kernel:?}: cpu {cpu_s:.4} s, gpu {gpu_s:.4} s, identical {identical}"
    );
    let voxels: usize = n.iter().map(|&d| d + 2 * r).product();
    // Bytes the device's passes read and write: box, three running sums (8 B in, 8 B out per
    // voxel); cached, the faces from workgroup memory, so 8 B in and 8 B out once per voxel;
    // columns, the prefix sums (16 B) and two 8 B reads per column per output voxel;
    // convolutions, three passes of 2r + 1 reads and one write of 4 B.
    let columns = p.mask.columns().len();
    let device_bytes = match kernel {
        Kernel::Box => 3 * 16 * voxels,
        Kernel::Cached => 16 * voxels,
        Kernel::Columns => 16 * voxels + 16 * columns * n.iter().product::<usize>(),
        Kernel::Conv => 3 * 4 * (2 * r + 2) * voxels,
        Kernel::Levels => unreachable!("no bilateral rows here"),
    };
    json!({
        "case": name, "kernel": format!("{kernel:?}").to_lowercase(), "n": n, "r": r,
        "cpu_s": cpu_s, "gpu_s": gpu_s, "wait_s": stages.wait / runs,
        "device_bytes": device_bytes,
        "upload_s": stages.upload / runs, "compute_s": stages.compute / runs, "download_s": stages.download / runs,
        "dispatches": stages.dispatches as f64 / runs,
        "bytes_uploaded": voxels * 8,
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
    let gpu =
        GpuContext::open(AdapterChoice::AnyIncludingSoftware).map(|c| GpuOcclusion::new(c, None));
    let result = match gpu {
        Err(e) => json!({ "error": e.to_string() }),
        Ok(gpu) => {
            let mut rows = Vec::new();
            let software = gpu.adapter.device_type == "Cpu";
            for kernel in [Kernel::Box, Kernel::Cached] {
                for n in [50, 100, 150, 200, 250] {
                    // The cached kernel on a CPU's software Vulkan: minutes per row.
                    if software && kernel == Kernel::Cached && n > 100 {
                        continue;
                    }
                    let v = Array3::from_elem([n, n, n], 0.5f32);
                    for r in [2, 4, 6, 8, 10] {
                        let name = format!("constant {n}^3");
                        rows.push(row(&gpu, &name, &v, r, kernel, reps));
                    }
                }
            }
            // 1024³ needs 4 GiB of f32 and 8 GiB of fixed point on the host: a GPU machine's.
            let host_gib = std::fs::read_to_string("/proc/meminfo")
                .ok()
                .and_then(|m| {
                    let kb = m.lines().find(|l| l.starts_with("MemTotal:"))?;
                    kb.split_whitespace().nth(1)?.parse::<f64>().ok()
                })
                .map_or(0.0, |kb| kb / (1 << 20) as f64);
            let big = !software && host_gib >= 64.0;
            for n in [256, 512, 1024] {
                if n == 1024 && !big {
                    continue;
                }
                let v = random(n, 7 + n as u64);
                for r in [2, 8, 16, 32] {
                    // On a software adapter the 512³ rows take minutes and say nothing more.
                    if software && n == 512 && r > 2 {
                        continue;
                    }
                    let name = format!("random {n}^3");
                    rows.push(row(&gpu, &name, &v, r, Kernel::Box, reps.min(2)));
                }
                if n == 256 {
                    for kernel in [Kernel::Columns, Kernel::Conv] {
                        for r in [2, 4, 8, 16] {
                            // The sphere at r = 16 sums 800 columns a voxel: minutes on lavapipe.
                            if software && r > 8 {
                                continue;
                            }
                            let name = format!("random {n}^3");
                            rows.push(row(&gpu, &name, &v, r, kernel, reps.min(2)));
                        }
                    }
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
