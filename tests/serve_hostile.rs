//! The server under hostile clients, on 127.0.0.1, against a real `seisocc serve` process with
//! `--memory 64MiB --client-timeout 2`: while clients hold idle connections, send their
//! headers a byte at a time, send malformed HTTP, hang up mid-response and pipeline requests
//! they never read, an honest client keeps panning tiles and every one of its requests is
//! answered. The attackers are cut off within the timeout, the server does not panic, its
//! peak RSS stays within `--memory` plus a stated overhead, and a connection past
//! `--max-connections` is answered 503 at once (on a second server, with a long timeout). The
//! figures are printed for `tests/RELIABILITY.md`.

mod common;
#[path = "common/http.rs"]
mod http;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::Child;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{peak_rss, serve_process, synth_store};

const MEMORY: u64 = 64 << 20;
/// What the server may hold beyond `--memory`: runtime and blocking threads' stacks, the
/// connections' buffers (64 KiB each at most), responses in flight, the allocator's slack.
const OVERHEAD: u64 = 192 << 20;
const TIMEOUT: u64 = 2;
const CONNECTIONS: usize = 600;
const ATTACK: Duration = Duration::from_secs(14);
const SHARD: &str = "/zarr/c/amplitude/0/c.0.0.0";

fn start(store: &std::path::Path) -> (Child, SocketAddr) {
    let (timeout, connections) = (TIMEOUT.to_string(), CONNECTIONS.to_string());
    serve_process(
        store,
        &[
            "--memory",
            "64MiB",
            "--client-timeout",
            &timeout,
            "--max-connections",
            &connections,
        ],
    )
}

/// How long until the server closes a connection (reads to EOF or an error), at most `limit`.
fn until_closed(s: &mut TcpStream, limit: Duration) -> Duration {
    let t = Instant::now();
    s.set_read_timeout(Some(limit)).unwrap();
    let mut sink = [0u8; 65536];
    loop {
        match s.read(&mut sink) {
            Ok(0) | Err(_) => return t.elapsed(),
            Ok(_) => {}
        }
        if t.elapsed() >= limit {
            return t.elapsed();
        }
    }
}

/// The honest client: tiles of the inline slices (inlines 100..259), one connection each; latencies in seconds.
fn pan(addr: SocketAddr, until: Instant, failures: &Mutex<Vec<String>>) -> Vec<f64> {
    let mut latencies = Vec::new();
    let mut i = 0usize;
    while Instant::now() < until {
        let target = format!(
            "/api/stores/c/slice/amplitude/inline/{}/0/0/0?format=u16",
            100 + i % 160
        );
        let t = Instant::now();
        let r = http::get(addr, &target);
        latencies.push(t.elapsed().as_secs_f64());
        if r.status != 200 || r.body.is_empty() {
            failures.lock().unwrap().push(format!(
                "{target}: {} {}",
                r.status,
                String::from_utf8_lossy(&r.body)
            ));
        }
        i += 7;
    }
    latencies
}

fn p95(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(v.len() * 95 / 100).min(v.len() - 1)]
}

#[test]
fn hostile_clients_neither_starve_others_nor_crash_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let store = synth_store(
        "channel",
        "160,160,320",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "64",
    );
    let (mut child, addr) = start(&store);
    let failures = Arc::new(Mutex::new(Vec::new()));

    let base = pan(addr, Instant::now() + Duration::from_secs(4), &failures);
    let until = Instant::now() + ATTACK;
    let stop = Arc::new(AtomicBool::new(false));
    let mut attackers = Vec::new();
    let closes: Arc<Mutex<Vec<(&str, f64)>>> = Arc::default();
    let counts: Arc<[AtomicUsize; 4]> = Arc::default(); // malformed, 4xx to them, hung up, unread
                                                        // 300 clients that connect and send nothing, reconnecting whenever they are cut off.
    for _ in 0..300 {
        let (closes, stop) = (closes.clone(), stop.clone());
        attackers.push(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) && Instant::now() < until {
                let Ok(mut s) = TcpStream::connect(addr) else {
                    continue;
                };
                let d = until_closed(&mut s, Duration::from_secs(TIMEOUT + 8));
                closes.lock().unwrap().push(("idle", d.as_secs_f64()));
            }
        }));
    }
    // 50 that send a request head one byte every 200 ms.
    for _ in 0..50 {
        let (closes, stop) = (closes.clone(), stop.clone());
        attackers.push(std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) && Instant::now() < until {
                let Ok(mut s) = TcpStream::connect(addr) else {
                    continue;
                };
                let head = format!(
                    "GET /api/stores HTTP/1.1\r\nHost: {addr}\r\nX-Slow: {}",
                    "a".repeat(200)
                );
                let t = Instant::now();
                for b in head.as_bytes() {
                    if s.write_all(&[*b]).is_err() || t.elapsed() > Duration::from_secs(TIMEOUT + 8)
                    {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
                let d = t.elapsed() + until_closed(&mut s, Duration::from_secs(1));
                closes.lock().unwrap().push(("slow", d.as_secs_f64()));
            }
        }));
    }
    // 4 that send malformed HTTP: garbage, bad request lines, oversized heads, bad lengths.
    for k in 0..4u64 {
        let (counts, failures) = (counts.clone(), failures.clone());
        attackers.push(std::thread::spawn(move || {
            let mut x = 0x2545_f491_4f6c_dd1d_u64 ^ k;
            let mut n = 0u64;
            while Instant::now() < until {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let junk: Vec<u8> = match n % 5 {
                    0 => (0..(x % 3000)).map(|i| (x >> (i % 56)) as u8).collect(),
                    1 => b"GET /api/stores HTTP/9.9\r\n\r\n".to_vec(),
                    2 => format!("GET /{} HTTP/1.1\r\nHost: {addr}\r\n\r\n", "x".repeat(100_000)).into_bytes(),
                    3 => format!("GET / HTTP/1.1\r\nHost: {addr}\r\nX: {}\r\n\r\n", "y".repeat(200_000)).into_bytes(),
                    _ => format!("POST /api/stores/c/occlusion HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 99999999999999999999\r\n\r\n{{").into_bytes(),
                };
                n += 1;
                let Ok(mut s) = TcpStream::connect(addr) else { continue };
                let _ = s.write_all(&junk);
                let _ = s.shutdown(std::net::Shutdown::Write);
                s.set_read_timeout(Some(Duration::from_secs(TIMEOUT + 8))).unwrap();
                let mut reply = Vec::new();
                let _ = s.read_to_end(&mut reply);
                counts[0].fetch_add(1, Ordering::Relaxed);
                let status = String::from_utf8_lossy(&reply).split(' ').nth(1).map(str::to_string);
                match status.as_deref().and_then(|s| s.parse::<u16>().ok()) {
                    Some(c) if c >= 500 => failures.lock().unwrap().push(format!("malformed request {}: {c}", n % 5)),
                    Some(c) if c >= 400 => {
                        counts[1].fetch_add(1, Ordering::Relaxed);
                    }
                    _ => {}
                }
            }
        }));
    }
    // 4 that ask for a 4 MB shard and hang up after its first bytes.
    for _ in 0..4 {
        let counts = counts.clone();
        attackers.push(std::thread::spawn(move || {
            while Instant::now() < until {
                let Ok(mut s) = TcpStream::connect(addr) else {
                    continue;
                };
                let _ = write!(s, "GET {SHARD} HTTP/1.1\r\nHost: {addr}\r\n\r\n");
                let mut some = [0u8; 1000];
                let _ = s.read(&mut some);
                counts[2].fetch_add(1, Ordering::Relaxed);
            }
        }));
    }
    // 20 that pipeline 30 requests for the shard (120 MB) and never read them.
    let unread: Vec<_> = (0..20)
        .map(|_| {
            let counts = counts.clone();
            std::thread::spawn(move || {
                let mut s = TcpStream::connect(addr).unwrap();
                let one = format!("GET {SHARD} HTTP/1.1\r\nHost: {addr}\r\n\r\n");
                let _ = s.write_all(one.repeat(30).as_bytes());
                std::thread::sleep(ATTACK / 2);
                // Whatever sat in the socket buffers, then the server's close.
                s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
                let mut got = Vec::new();
                let closed = s.read_to_end(&mut got).is_ok();
                counts[3].fetch_add(1, Ordering::Relaxed);
                (closed, got.len())
            })
        })
        .collect();
    let during = pan(addr, until, &failures);
    stop.store(true, Ordering::Relaxed);
    for a in attackers {
        a.join().unwrap();
    }
    let unread: Vec<(bool, usize)> = unread.into_iter().map(|u| u.join().unwrap()).collect();

    // Past the connection limit, on a second server whose timeout outlasts this phase (so that
    // none of the held connections is cut before the probe): answered 503 at once, served
    // again once they close.
    let (mut small, small_addr) = serve_process(
        &store,
        &["--client-timeout", "60", "--max-connections", "50"],
    );
    let held: Vec<TcpStream> = (0..50)
        .map(|_| TcpStream::connect(small_addr).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let t = Instant::now();
    let over = http::get(small_addr, "/api/stores");
    let refused_in = t.elapsed();
    drop(held);
    std::thread::sleep(Duration::from_millis(500));
    let after = http::get(small_addr, "/api/stores");
    let _ = small.kill();
    let _ = small.wait();

    let rss = peak_rss(child.id());
    let alive = child.try_wait().unwrap().is_none();
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);

    let closes = closes.lock().unwrap();
    let worst = |kind: &str| {
        closes
            .iter()
            .filter(|(k, _)| *k == kind)
            .map(|(_, d)| *d)
            .fold(0.0f64, f64::max)
    };
    let cut = |kind: &str| closes.iter().filter(|(k, _)| *k == kind).count();
    println!(
        "honest client: {} requests before, p95 {:.1} ms; {} during the attack, p95 {:.1} ms",
        base.len(),
        p95(base.clone()) * 1e3,
        during.len(),
        p95(during.clone()) * 1e3
    );
    println!(
        "idle connections cut: {} (latest after {:.2} s); slow heads cut: {} (latest after {:.2} s)",
        cut("idle"),
        worst("idle"),
        cut("slow"),
        worst("slow")
    );
    println!(
        "malformed requests: {} ({} answered 4xx, the rest closed); hung up mid-response: {}; \
         unread pipelines: {} (bytes taken: at most {} of 120 MB)",
        counts[0].load(Ordering::Relaxed),
        counts[1].load(Ordering::Relaxed),
        counts[2].load(Ordering::Relaxed),
        counts[3].load(Ordering::Relaxed),
        unread.iter().map(|u| u.1).max().unwrap_or(0)
    );
    println!(
        "past 50 connections (a second server): {} in {:.0} ms; peak RSS {} MiB (--memory 64 MiB)",
        over.status,
        refused_in.as_secs_f64() * 1e3,
        rss >> 20
    );

    assert!(alive, "the server exited under attack: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let failures = failures.lock().unwrap();
    assert!(
        failures.is_empty(),
        "{} failures: {:?}",
        failures.len(),
        &failures[..failures.len().min(5)]
    );
    assert!(
        during.len() >= 10,
        "the honest client was served {} times",
        during.len()
    );
    assert!(
        cut("idle") >= 300 && cut("slow") >= 50,
        "every attacker was cut off"
    );
    let bound = (TIMEOUT + 2) as f64;
    assert!(
        worst("idle") <= bound,
        "an idle connection lasted {} s",
        worst("idle")
    );
    assert!(
        worst("slow") <= bound,
        "a slow head lasted {} s",
        worst("slow")
    );
    for (closed, got) in &unread {
        assert!(*closed, "an unread pipeline's connection was not closed");
        assert!(
            *got < 30 * 4_000_000,
            "an unread pipeline was answered in full ({got} bytes)"
        );
    }
    assert!(
        counts[1].load(Ordering::Relaxed) > 0,
        "malformed requests are answered 4xx"
    );
    assert_eq!(over.status, 503, "{}", String::from_utf8_lossy(&over.body));
    assert_eq!(over.header("retry-after"), Some("1"));
    assert_eq!(after.status, 200);
    assert!(rss <= MEMORY + OVERHEAD, "peak RSS {} MiB", rss >> 20);
}
