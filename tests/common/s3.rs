//! A real S3-compatible server for the object-storage tests: `s3s-fs` (installed by
//! `scripts/test`, named by `$SEISOCC_S3S_FS`), started on a free port of 127.0.0.1 with a
//! temporary root and stopped by its PID when the guard drops. s3s-fs keeps each object as a
//! plain file at ROOT/BUCKET/KEY, which is how the tests compare a store on it with one on disk.

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{files_below, required};

pub const ACCESS_KEY: &str = "seisocc-test";
pub const SECRET_KEY: &str = "seisocc-test-secret";
pub const BUCKET: &str = "surveys";

pub struct S3Server {
    child: Child,
    root: tempfile::TempDir,
    pub addr: SocketAddr,
}

impl S3Server {
    /// The server with bucket [`BUCKET`], or `None` (the test skipped) when s3s-fs is not
    /// installed; a panic instead under SEISOCC_REQUIRE_ORACLES.
    pub fn start(test: &str) -> Option<S3Server> {
        let binary = std::env::var_os("SEISOCC_S3S_FS")
            .map(PathBuf::from)
            .filter(|p| p.exists())
            .or_else(|| {
                std::env::var_os("HOME")
                    .map(|h| PathBuf::from(h).join(".cargo/bin/s3s-fs"))
                    .filter(|p| p.exists())
            });
        let Some(binary) = binary else {
            if required("SEISOCC_REQUIRE_ORACLES") {
                panic!("{test}: the S3 server s3s-fs is missing (SEISOCC_REQUIRE_ORACLES is set; run scripts/test, which installs it)");
            }
            eprintln!("SKIPPED {test}: s3s-fs is not installed (run scripts/test)");
            return None;
        };
        let root = tempfile::tempdir().unwrap();
        std::fs::create_dir(root.path().join(BUCKET)).unwrap();
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let child = Command::new(&binary)
            .args(["--host", "127.0.0.1", "--port", &port.to_string()])
            .args(["--access-key", ACCESS_KEY, "--secret-key", SECRET_KEY])
            .arg(root.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{test}: cannot start {}: {e}", binary.display()));
        let server = S3Server { child, root, addr };
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(addr).is_err() {
            assert!(
                Instant::now() < deadline,
                "{test}: s3s-fs never listened on {addr}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Some(server)
    }

    pub fn endpoint(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// The folder that holds the bucket's objects (ROOT/BUCKET).
    pub fn bucket_dir(&self) -> PathBuf {
        self.root.path().join(BUCKET)
    }

    /// The environment a client of this server needs.
    pub fn env(&self) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ACCESS_KEY_ID", ACCESS_KEY.into()),
            ("AWS_SECRET_ACCESS_KEY", SECRET_KEY.into()),
            ("AWS_ENDPOINT_URL", self.endpoint()),
            ("AWS_REGION", "us-east-1".into()),
        ]
    }

    /// Every object's file under ROOT/BUCKET with its bytes (the server's own metadata is
    /// outside the bucket's folder).
    pub fn objects(&self) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out: Vec<_> = files_below(&self.bucket_dir())
            .into_iter()
            .map(|p| {
                let bytes = std::fs::read(&p).unwrap();
                (p, bytes)
            })
            .collect();
        out.sort();
        out
    }
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
