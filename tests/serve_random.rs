//! A bounded random-request run against a real `seisocc serve` process: 10⁵ requests in an
//! optimised build, 2 × 10⁴ in a debug one (or `SEISOCC_RANDOM_REQUESTS`) of random methods, paths, queries, headers and bodies: the API's
//! routes with hostile segment values, escapes out of the store (`..`, `%2e%2e`, absolute
//! paths, a symlink planted in the store), random bytes. No answer is a 5xx, the server does
//! not panic, and no file outside the served store is opened: the store lies beside a sentinel
//! file (and its SEG-Y) watched with inotify, and no body carries the sentinel's text.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use common::{serve_process, synth_store, Rng};

const SEGMENTS: &[&str] = &[
    "c",
    "amplitude",
    "occlusion",
    "inline",
    "crossline",
    "time",
    "0",
    "1",
    "2",
    "3",
    "7",
    "150",
    "-1",
    "1e309",
    "NaN",
    "inf",
    "18446744073709551616",
    "99999999999",
    "0.5",
    "",
    ".",
    "..",
    "%2e%2e",
    "%2E%2E%2F",
    "..%2f..%2f",
    "%00",
    "%ff%fe",
    "é",
    "a b",
    "c.zarr",
    "zarr.json",
    "secret.txt",
    "evil",
    "link.json",
    "0/c.0.0.0",
    "amplitude/0",
    "\u{202e}",
];
const ROUTES: &[&str] = &[
    "/api/stores",
    "/api/stores/{}",
    "/api/stores/{}/slice/{}/{}/{}/{}/{}/{}",
    "/api/stores/{}/section/{}/{}/{}/{}",
    "/api/stores/{}/brick/{}/{}/{}/{}/{}",
    "/api/stores/{}/brick_stats/{}/{}",
    "/api/stores/{}/histogram/{}",
    "/api/stores/{}/percentiles/{}",
    "/api/stores/{}/spectrum",
    "/api/stores/{}/voxel",
    "/api/stores/{}/voxels",
    "/api/stores/{}/render",
    "/api/stores/{}/scene",
    "/api/transfer-function",
    "/api/stores/{}/occlusion",
    "/api/stores/{}/jobs",
    "/api/stores/{}/mappings",
    "/api/stores/{}/jobs/{}",
    "/zarr/{}/{}",
    "/zarr/c/{}",
    "/zarr/c/amplitude/{}",
    "/zarr/c/../secret.txt",
    "/zarr/c/%2e%2e/secret.txt",
    "/zarr/c/amplitude/evil",
    "/zarr/c/link.json",
    "/zarr/c//etc/passwd",
    "/zarr/..%2fsecret.txt/x",
    "/../secret.txt",
    "/",
    "/index.html",
    "/{}",
    "/{}.js",
];
const KEYS: &[&str] = &[
    "format",
    "level",
    "v",
    "points",
    "p",
    "region",
    "interval",
    "range",
    "tf",
    "camera",
    "size",
    "mode",
    "shading",
    "clip",
    "cut",
    "frame",
    "device",
    "encoding",
    "i",
    "j",
    "k",
    "inline",
    "crossline",
    "time",
    "occlusion",
    "radius",
    "token",
    "x",
];
const VALUES: &[&str] = &[
    "u16",
    "f32",
    "png",
    "u8",
    "0",
    "1",
    "-1",
    "2",
    "1e309",
    "NaN",
    "0,0,0",
    "1,2,3;4,5,6",
    "100:110,100:120,0:50",
    "0:0",
    "::",
    "9999999999999999999",
    "",
    "%",
    "%zz",
    "[]",
    "{}",
    "{\"points\":[[0,0.5,0.5]]}",
    "0.5,0.5,0.5",
    "a,b",
    "10000x10000",
    "64x64",
    "1;1;1",
    "iso",
    "mip",
    "..",
    "cpu",
    "gpu",
    "x",
];
const BODIES: &[&str] = &[
    "",
    "{}",
    "[]",
    "null",
    "{\"radius\":2}",
    "{\"radius\":-1}",
    "{\"radius\":1e309}",
    "{\"mapping\":\"ramp:0:1\",\"radius\":99999}",
    "{\"name\":\"../../x\",\"radius\":1}",
    "{\"name\":\"/tmp/x\",\"radius\":1}",
    "{\"job\":{\"radius\":1}}",
    "{\"radius\":",
    "\u{0}\u{1}\u{2}",
];

/// One request's bytes.
fn request(rng: &mut Rng, addr: SocketAddr) -> Vec<u8> {
    let method = match rng.below(20) {
        0..=13 => "GET",
        14 => "HEAD",
        15..=17 => "POST",
        18 => "DELETE",
        _ => rng.pick(&["PUT", "PATCH", "OPTIONS", "TRACE", "CONNECT", "BREW"]),
    };
    let mut target = if rng.below(6) == 0 {
        // Printable bytes and escapes of random bytes.
        let mut t = String::from("/");
        for _ in 0..rng.below(60) {
            match rng.below(4) {
                0 => t.push_str(&format!("%{:02x}", rng.below(256))),
                _ => t.push((b'!' + rng.below(94) as u8) as char),
            }
        }
        t.replace(['#', '?'], "_")
    } else {
        let route = rng.pick(ROUTES);
        let mut t = String::new();
        for (i, part) in route.split("{}").enumerate() {
            // Mostly the store's id and an array's name where they go, so handlers run.
            let usual = [None, Some("c"), Some("amplitude"), None][i.min(3)];
            match usual {
                Some(u) if rng.below(4) > 0 => t.push_str(u),
                _ if i > 0 => t.push_str(rng.pick(SEGMENTS)),
                _ => {}
            }
            t.push_str(part);
        }
        t
    };
    if rng.below(3) > 0 {
        for i in 0..1 + rng.below(4) {
            target.push(if i == 0 { '?' } else { '&' });
            target.push_str(rng.pick(KEYS));
            if rng.below(8) > 0 {
                target.push('=');
                target.push_str(rng.pick(VALUES));
            }
        }
    }
    if target.contains("/render") {
        // A render at its default size takes seconds: the run's renders are small, so that it
        // stays bounded.
        target.push_str(if target.contains('?') {
            "&size=32x32"
        } else {
            "?size=32x32"
        });
    }
    let target = target.replace([' ', '\u{202e}', 'é'], "%20");
    let mut head = format!("{method} {target} HTTP/1.1\r\nHost: {addr}\r\n");
    if rng.below(4) == 0 {
        head.push_str(&format!(
            "Range: bytes={}-{}\r\n",
            rng.below(5000) as i64 - 100,
            rng.below(9_000_000)
        ));
    }
    if rng.below(3) == 0 {
        head.push_str("Content-Type: application/json\r\n");
    }
    if rng.below(5) == 0 {
        head.push_str(rng.pick(&[
            "Origin: http://evil.example\r\n",
            "If-None-Match: \"x\"\r\n",
            "Authorization: Bearer x\r\n",
            "Cookie: seisocc_token=x\r\n",
            "Transfer-Encoding: chunked\r\n",
        ]));
    }
    let body = if method == "POST" || rng.below(10) == 0 {
        rng.pick(BODIES)
    } else {
        ""
    };
    if head.contains("Transfer-Encoding") {
        head.push_str(&format!("\r\n{:x}\r\n{body}\r\n0\r\n\r\n", body.len()));
        return head.into_bytes();
    }
    head.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    head.into_bytes()
}

/// A kept-alive connection: sends a request, reads its response (status, body).
struct Client {
    addr: SocketAddr,
    conn: Option<BufReader<TcpStream>>,
    /// Whether the last request got no answer within the read timeout (a server stuck on it).
    timed_out: bool,
}

impl Client {
    fn send(&mut self, req: &[u8], head_only: bool) -> Option<(u16, Vec<u8>)> {
        if self.conn.is_none() {
            let s = TcpStream::connect(self.addr).ok()?;
            s.set_read_timeout(Some(Duration::from_secs(30))).ok()?;
            self.conn = Some(BufReader::new(s));
        }
        let reply = self.exchange(req, head_only);
        if reply.as_ref().is_none_or(|r| r.2) {
            self.conn = None;
        }
        reply.map(|(s, b, _)| (s, b))
    }

    fn exchange(&mut self, req: &[u8], head_only: bool) -> Option<(u16, Vec<u8>, bool)> {
        let c = self.conn.as_mut()?;
        c.get_mut().write_all(req).ok()?;
        let mut line = String::new();
        if let Err(e) = c.read_line(&mut line) {
            use std::io::ErrorKind::{TimedOut, WouldBlock};
            self.timed_out = matches!(e.kind(), TimedOut | WouldBlock);
            return None;
        }
        let status: u16 = line.split(' ').nth(1)?.parse().ok()?;
        let (mut length, mut chunked, mut close) = (0usize, false, false);
        loop {
            line.clear();
            c.read_line(&mut line).ok()?;
            let l = line.trim_end().to_ascii_lowercase();
            if l.is_empty() {
                break;
            }
            if let Some(v) = l.strip_prefix("content-length:") {
                length = v.trim().parse().ok()?;
            }
            chunked |= l.starts_with("transfer-encoding:") && l.contains("chunked");
            close |= l.starts_with("connection:") && l.contains("close");
        }
        let mut body = Vec::new();
        if head_only || status == 304 || status == 204 {
        } else if chunked {
            loop {
                line.clear();
                c.read_line(&mut line).ok()?;
                let n = usize::from_str_radix(line.trim().split(';').next()?, 16).ok()?;
                let mut chunk = vec![0u8; n + 2];
                c.read_exact(&mut chunk).ok()?;
                body.extend_from_slice(&chunk[..n]);
                if n == 0 {
                    break;
                }
            }
        } else {
            body.resize(length, 0);
            c.read_exact(&mut body).ok()?;
        }
        Some((status, body, close))
    }
}

/// Watches `dir` for any file in it being opened or read; returns the events' names.
struct Watch(i32);

impl Watch {
    fn new(dir: &std::path::Path) -> Watch {
        let path = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: plain system calls on a descriptor this test owns.
        unsafe {
            let fd = libc::inotify_init1(libc::IN_NONBLOCK);
            assert!(fd >= 0, "inotify_init1");
            let wd = libc::inotify_add_watch(fd, path.as_ptr(), libc::IN_OPEN | libc::IN_ACCESS);
            assert!(wd >= 0, "inotify_add_watch");
            Watch(fd)
        }
    }

    /// Files (not directories) opened or read since the watch began.
    fn files_touched(&self) -> Vec<String> {
        let mut names = Vec::new();
        let mut buf = vec![0u8; 1 << 16];
        loop {
            // SAFETY: reads into a buffer of the length given.
            let n = unsafe { libc::read(self.0, buf.as_mut_ptr().cast(), buf.len()) };
            if n <= 0 {
                return names;
            }
            let mut at = 0usize;
            while at + 16 <= n as usize {
                let mask = u32::from_ne_bytes(buf[at + 4..at + 8].try_into().unwrap());
                let len = u32::from_ne_bytes(buf[at + 12..at + 16].try_into().unwrap()) as usize;
                let name = String::from_utf8_lossy(&buf[at + 16..at + 16 + len]);
                if mask & libc::IN_ISDIR == 0 {
                    names.push(name.trim_end_matches('\0').to_string());
                }
                at += 16 + len;
            }
        }
    }
}

#[test]
fn random_requests_get_no_5xx_and_read_nothing_outside_the_store() {
    let total: usize = std::env::var("SEISOCC_RANDOM_REQUESTS")
        .ok()
        .and_then(|v| v.parse().ok())
        // 10⁵ where the binaries are optimised, 2 × 10⁴ in a debug build, to keep the test
        // command's run short (`SEISOCC_RANDOM_REQUESTS` sets any count).
        .unwrap_or(if cfg!(debug_assertions) {
            20_000
        } else {
            100_000
        });
    let dir = tempfile::tempdir().unwrap();
    let store = synth_store(
        "channel",
        "48,40,64",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "16",
    );
    let secret = format!(
        "SENTINEL-{:016x}",
        (std::process::id() as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
    );
    std::fs::write(dir.path().join("secret.txt"), &secret).unwrap();
    std::os::unix::fs::symlink("../../secret.txt", store.join("amplitude/evil")).unwrap();
    std::os::unix::fs::symlink("../secret.txt", store.join("link.json")).unwrap();
    let (mut child, addr) = serve_process(&store, &[]);
    let watch = Watch::new(dir.path());

    let t = Instant::now();
    let threads: Vec<_> = (0..4u64)
        .map(|k| {
            let secret = secret.clone();
            std::thread::spawn(move || {
                let mut rng = Rng(0x243f_6a88_85a3_08d3 ^ (k + 1).wrapping_mul(0x9e37_79b9));
                let mut client = Client {
                    addr,
                    conn: None,
                    timed_out: false,
                };
                let (mut statuses, mut failures) = (std::collections::BTreeMap::new(), Vec::new());
                for _ in 0..total / 4 {
                    let req = request(&mut rng, addr);
                    let head_only = req.starts_with(b"HEAD ");
                    let sent = Instant::now();
                    let reply = client.send(&req, head_only);
                    if sent.elapsed() > Duration::from_secs(1) {
                        eprintln!(
                            "slow ({:.1} s): {}",
                            sent.elapsed().as_secs_f64(),
                            String::from_utf8_lossy(&req[..req.len().min(200)])
                        );
                    }
                    if std::mem::take(&mut client.timed_out) {
                        // Every request is answered or refused in bounded time.
                        failures.push(format!(
                            "no answer within 30 s: {}",
                            String::from_utf8_lossy(&req[..req.len().min(200)])
                        ));
                    }
                    let Some((status, body)) = reply else {
                        *statuses.entry(0u16).or_insert(0usize) += 1; // closed by the server
                        continue;
                    };
                    *statuses.entry(status).or_insert(0usize) += 1;
                    let line = String::from_utf8_lossy(
                        &req[..req.iter().position(|&b| b == b'\r').unwrap_or(req.len())],
                    )
                    .into_owned();
                    if status >= 500 {
                        failures.push(format!(
                            "{line}: {status} {}",
                            String::from_utf8_lossy(&body)
                        ));
                    }
                    if body.windows(secret.len()).any(|w| w == secret.as_bytes()) {
                        failures.push(format!("{line}: the sentinel's text was served"));
                    }
                }
                (statuses, failures)
            })
        })
        .collect();
    let mut statuses = std::collections::BTreeMap::new();
    let mut failures = Vec::new();
    for th in threads {
        let (s, f) = th.join().unwrap();
        for (k, v) in s {
            *statuses.entry(k).or_insert(0usize) += v;
        }
        failures.extend(f);
    }
    let seconds = t.elapsed().as_secs_f64();
    let touched = watch.files_touched();
    let alive = child.try_wait().unwrap().is_none();
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!(
        "{total} random requests in {seconds:.0} s; answers by status (0: connection closed): {statuses:?}"
    );
    assert!(alive, "the server exited: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        failures.is_empty(),
        "{} failures, e.g. {:?}",
        failures.len(),
        &failures[..failures.len().min(5)]
    );
    assert!(
        touched.is_empty(),
        "files beside the store were opened: {touched:?}"
    );
    // The watch sees an open: the test's own read of the sentinel.
    assert_eq!(
        std::fs::read_to_string(dir.path().join("secret.txt")).unwrap(),
        secret
    );
    assert!(
        watch.files_touched().contains(&"secret.txt".to_string()),
        "the watch works"
    );
    assert!(
        statuses.get(&200).copied().unwrap_or(0) > total / 50,
        "some requests hit real routes"
    );
    assert!(statuses.len() >= 5, "the answers vary: {statuses:?}");
}
