//! Load: 8 clients pan and zoom over a ≥ 1 GB store for a bounded time against a real
//! `seisocc serve` process with `--memory 256MiB`: no errors, no panics, its peak RSS within the
//! memory bound plus a stated overhead, and clients that drop requests half-way do not hurt.

mod common;
#[path = "common/http.rs"]
mod http;

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::{os, peak_rss, seisocc_ok, serve_process, Rng};

/// What the server may hold beyond `--memory`: runtime and blocking threads' stacks, the jobs'
/// bricks being decoded, responses in flight, the allocator's slack.
const OVERHEAD: u64 = 192 << 20;
const MEMORY: u64 = 256 << 20;
const SECONDS: u64 = 20;

#[test]
fn eight_clients_over_a_gigabyte_store() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("big.sgy");
    let store = dir.path().join("big.zarr");
    seisocc_ok(&[
        os("synth"),
        os("layers"),
        os("--dims"),
        os("400,400,1600"),
        os("--format"),
        os("ieee"),
        os("-o"),
        sgy.as_os_str(),
    ]);
    assert!(
        std::fs::metadata(&sgy).unwrap().len() >= 1_000_000_000,
        "the survey is at least 1 GB"
    );
    seisocc_ok(&[os("ingest"), sgy.as_os_str(), os("-o"), store.as_os_str()]);
    std::fs::remove_file(&sgy).unwrap();
    let (mut child, addr) = serve_process(&store, &["--memory", "256MiB"]);
    let info = http::get(addr, "/api/stores/big").json();
    let amplitude = info["volumes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "amplitude")
        .unwrap()
        .clone();
    let levels: Vec<[usize; 3]> = amplitude["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| serde_json::from_value(l["shape"].clone()).unwrap())
        .collect();
    let axes = info["axes"].clone();
    let deadline = Instant::now() + Duration::from_secs(SECONDS);
    let clients: Vec<_> = (0..8u64)
        .map(|c| {
            let (levels, axes) = (levels.clone(), axes.clone());
            std::thread::spawn(move || {
                let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ (c + 1));
                let (mut ok, mut errors, mut dropped) = (0usize, Vec::new(), 0usize);
                let mut latencies = Vec::new();
                while Instant::now() < deadline {
                    // A client pans: a slice, a level, then a run of neighbouring tiles.
                    let a = rng.below(3);
                    let level = rng.below(levels.len());
                    let shape = levels[level];
                    let index0 = rng.below(levels[0][a]);
                    let position = axes[a]["first"].as_f64().unwrap() + axes[a]["step"].as_f64().unwrap() * index0 as f64;
                    let (c0, r0) = [(1, 2), (0, 2), (0, 1)][a];
                    let tiles = [shape[c0].div_ceil(256), shape[r0].div_ceil(256)];
                    let (mut tx, ty) = (rng.below(tiles[0]), rng.below(tiles[1]));
                    for _ in 0..4 {
                        let axis = ["inline", "crossline", "time"][a];
                        let target = format!("/api/stores/big/slice/amplitude/{axis}/{position}/{level}/{tx}/{ty}?format=u16");
                        if c == 7 && rng.below(3) == 0 {
                            // Asks and hangs up: the server must drop the work, not stall.
                            let mut s = TcpStream::connect(addr).unwrap();
                            let _ = write!(s, "GET {target} HTTP/1.1\r\nHost: {addr}\r\n\r\n");
                            dropped += 1;
                        } else {
                            let t = Instant::now();
                            let r = http::get(addr, &target);
                            latencies.push(t.elapsed().as_secs_f64());
                            let n: usize = r.header("x-seisocc-width").unwrap_or("0").parse::<usize>().unwrap_or(0)
                                * r.header("x-seisocc-height").unwrap_or("0").parse::<usize>().unwrap_or(0);
                            if r.status == 200 && r.body.len() == 2 * n && n > 0 {
                                ok += 1;
                            } else {
                                errors.push(format!("{target}: {} {}", r.status, String::from_utf8_lossy(&r.body)));
                            }
                        }
                        tx = (tx + 1) % tiles[0];
                    }
                }
                (ok, errors, dropped, latencies)
            })
        })
        .collect();
    let mut latencies = Vec::new();
    let (mut ok, mut dropped) = (0, 0);
    for c in clients {
        let (o, errors, d, l) = c.join().unwrap();
        assert!(
            errors.is_empty(),
            "{} errors, e.g. {}",
            errors.len(),
            errors[0]
        );
        ok += o;
        dropped += d;
        latencies.extend(l);
    }
    latencies.sort_by(f64::total_cmp);
    let p = |q: f64| latencies[((latencies.len() - 1) as f64 * q) as usize] * 1e3;
    let rss = peak_rss(child.id());
    // Still answering after the load.
    assert_eq!(http::get(addr, "/api/stores").status, 200);
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    eprintln!(
        "load: {ok} tiles in {SECONDS} s by 8 clients ({:.0}/s), {dropped} dropped by their client, p50 {:.1} ms, p95 {:.1} ms; peak RSS {} MiB",
        ok as f64 / SECONDS as f64, p(0.5), p(0.95), rss >> 20
    );
    assert!(ok > 100, "only {ok} tiles answered");
    assert!(
        rss <= MEMORY + OVERHEAD,
        "peak RSS {} MiB over --memory 256 MiB + {} MiB",
        rss >> 20,
        OVERHEAD >> 20
    );
}
