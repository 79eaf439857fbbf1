//! Stores in S3-compatible object storage: a store's URL (a path, `file://…` or
//! `s3://bucket/prefix/x.zarr`), the S3 client behind one (the `object_store` crate, with the
//! usual AWS settings: environment, `AWS_PROFILE`'s keys in `~/.aws/credentials`,
//! `AWS_ENDPOINT_URL` or `--endpoint` for S3-compatible servers), and every request it makes,
//! counted; a remote store is used through its local working copy (`working.rs`).
//!
//! Requests are whole-object GETs and PUTs (a shard is written once, complete), ranged GETs (a
//! SEG-Y file's traces), listings, server-side copies and deletes; nothing is ever written in
//! part.

use std::collections::HashMap;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use futures_util::StreamExt;
use object_store::aws::{AmazonS3, AmazonS3Builder};
use object_store::path::Path as Key;
use object_store::{
    ClientOptions, ObjectStore, ObjectStoreExt, PutMode, PutOptions, PutPayload, RetryConfig,
};
use serde::Serialize;

/// Where a store (or a SEG-Y file) is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    Local(PathBuf),
    S3(S3Url),
}

/// `s3://bucket/prefix`: the bucket and the key prefix (no slash at either end).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct S3Url {
    pub bucket: String,
    pub prefix: String,
}

impl std::fmt::Display for S3Url {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "s3://{}/{}", self.bucket, self.prefix)
    }
}

impl S3Url {
    /// The key of `rel` (a `/`-separated path under the prefix).
    pub fn key(&self, rel: &str) -> String {
        match (self.prefix.is_empty(), rel.is_empty()) {
            (true, _) => rel.to_string(),
            (false, true) => self.prefix.clone(),
            (false, false) => format!("{}/{rel}", self.prefix),
        }
    }
}

/// What went wrong with a remote store or file.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error("{0}")]
    Url(String),
    #[error("{url}: {problem}")]
    Request { url: String, problem: String },
}

impl Location {
    /// A path, `file://PATH`, or `s3://BUCKET/PREFIX`.
    pub fn parse(text: &str) -> Result<Location, RemoteError> {
        if let Some(rest) = text.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            let prefix = prefix.trim_matches('/');
            let valid_bucket = (3..=63).contains(&bucket.len())
                && bucket
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b"-.".contains(&b));
            if !valid_bucket {
                return Err(RemoteError::Url(format!(
                    "{text}: '{bucket}' is not a bucket name (3 to 63 lower-case letters, digits, '-' and '.')"
                )));
            }
            if prefix.is_empty() || prefix.split('/').any(|p| p.is_empty() || p == "..") {
                return Err(RemoteError::Url(format!(
                    "{text}: a store's URL needs a key prefix without empty or '..' parts (s3://bucket/surveys/f3.zarr)"
                )));
            }
            return Ok(Location::S3(S3Url {
                bucket: bucket.into(),
                prefix: prefix.into(),
            }));
        }
        if let Some(path) = text.strip_prefix("file://") {
            return Ok(Location::Local(PathBuf::from(path)));
        }
        if let Some((scheme, _)) = text.split_once("://") {
            return Err(RemoteError::Url(format!(
                "{text}: unknown scheme '{scheme}' (a path, file://PATH or s3://BUCKET/PREFIX)"
            )));
        }
        Ok(Location::Local(PathBuf::from(text)))
    }
}

/// Requests made and bytes moved, by kind.
#[derive(Default, Debug)]
pub struct Counts {
    gets: AtomicU64,
    puts: AtomicU64,
    lists: AtomicU64,
    copies: AtomicU64,
    deletes: AtomicU64,
    bytes_in: AtomicU64,
    bytes_out: AtomicU64,
}

/// [`Counts`] at one moment, as a summary reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Requests {
    pub gets: u64,
    pub puts: u64,
    pub lists: u64,
    pub copies: u64,
    pub deletes: u64,
    pub bytes_in: u64,
    pub bytes_out: u64,
}

impl Counts {
    pub fn snapshot(&self) -> Requests {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Requests {
            gets: l(&self.gets),
            puts: l(&self.puts),
            lists: l(&self.lists),
            copies: l(&self.copies),
            deletes: l(&self.deletes),
            bytes_in: l(&self.bytes_in),
            bytes_out: l(&self.bytes_out),
        }
    }
}

/// An S3 bucket's prefix, with a runtime for its requests (called from any thread).
pub struct Remote {
    url: S3Url,
    store: AmazonS3,
    runtime: tokio::runtime::Runtime,
    counts: Counts,
}

impl std::fmt::Debug for Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Remote({})", self.url)
    }
}

/// How long a request may take, and how often a failed one is tried again.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
const REQUEST_TIMEOUT: Duration = Duration::from_secs(120);
const RETRIES: usize = 3;

impl Remote {
    /// A client for `url`'s bucket: credentials from the environment (`AWS_ACCESS_KEY_ID`,
    /// `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`) or `AWS_PROFILE`'s section of
    /// `~/.aws/credentials` (`AWS_SHARED_CREDENTIALS_FILE`), the region from `AWS_REGION`
    /// (default `us-east-1`), the endpoint `endpoint` or `AWS_ENDPOINT_URL`. The bucket is
    /// checked with one listing, so that a wrong endpoint, credentials or bucket is named
    /// before anything is written.
    pub fn connect(url: &S3Url, endpoint: Option<&str>) -> Result<Arc<Remote>, RemoteError> {
        let fail = |problem: String| RemoteError::Request {
            url: url.to_string(),
            problem,
        };
        let mut builder = AmazonS3Builder::from_env().with_bucket_name(&url.bucket);
        if std::env::var_os("AWS_ACCESS_KEY_ID").is_none() {
            let (id, secret, token) = profile_keys().map_err(fail)?;
            builder = builder
                .with_access_key_id(id)
                .with_secret_access_key(secret);
            if let Some(token) = token {
                builder = builder.with_token(token);
            }
        }
        if std::env::var_os("AWS_REGION").is_none()
            && std::env::var_os("AWS_DEFAULT_REGION").is_none()
        {
            builder = builder.with_region("us-east-1");
        }
        let endpoint = endpoint
            .map(str::to_string)
            .or_else(|| std::env::var("AWS_ENDPOINT_URL").ok());
        // Client options first: they carry `allow_http`, which an endpoint sets.
        builder = builder.with_client_options(
            ClientOptions::new()
                .with_connect_timeout(CONNECT_TIMEOUT)
                .with_timeout(REQUEST_TIMEOUT),
        );
        if let Some(e) = &endpoint {
            builder = builder
                .with_endpoint(e)
                .with_allow_http(e.starts_with("http://"));
        }
        let store = builder
            .with_retry(RetryConfig {
                max_retries: RETRIES,
                retry_timeout: Duration::from_secs(30),
                ..RetryConfig::default()
            })
            .build()
            .map_err(|e| fail(format!("cannot make an S3 client: {e}")))?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("seisocc-s3")
            .enable_all()
            .build()
            .map_err(|e| fail(format!("cannot start the S3 client's runtime: {e}")))?;
        let remote = Remote {
            url: url.clone(),
            store,
            runtime,
            counts: Counts::default(),
        };
        remote.check_bucket(endpoint.as_deref())?;
        Ok(Arc::new(remote))
    }

    /// One listing of the prefix: the server answers, the keys are accepted, the bucket exists.
    fn check_bucket(&self, endpoint: Option<&str>) -> Result<(), RemoteError> {
        let key = Key::from(self.url.key(""));
        self.counts.lists.fetch_add(1, Ordering::Relaxed);
        let listed = self
            .runtime
            .block_on(self.store.list_with_delimiter(Some(&key)));
        listed.map(|_| ()).map_err(|e| {
            let text = error_text(&e);
            let hint = if text.contains("NoSuchBucket") || text.contains("does not exist") {
                format!("bucket '{}' does not exist", self.url.bucket)
            } else if matches!(
                e,
                object_store::Error::PermissionDenied { .. }
                    | object_store::Error::Unauthenticated { .. }
            ) || text.contains("403")
                || text.contains("SignatureDoesNotMatch")
                || text.contains("InvalidAccessKeyId")
            {
                "access denied: check AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE)"
                    .to_string()
            } else if text.contains("connect") || text.contains("dns") || text.contains("timed out")
            {
                format!(
                    "cannot reach the S3 server at {} (check --endpoint or AWS_ENDPOINT_URL)",
                    endpoint.unwrap_or("its AWS address")
                )
            } else {
                "the S3 server refused to list the prefix".to_string()
            };
            RemoteError::Request {
                url: self.url.to_string(),
                problem: format!("{hint}: {text}"),
            }
        })
    }

    pub fn url(&self) -> &S3Url {
        &self.url
    }

    pub fn requests(&self) -> Requests {
        self.counts.snapshot()
    }

    fn fail(&self, rel: &str, what: &str, e: object_store::Error) -> RemoteError {
        RemoteError::Request {
            url: format!("s3://{}/{}", self.url.bucket, self.url.key(rel)),
            problem: format!("{what}: {}", error_text(&e)),
        }
    }

    /// The whole object at `rel`, or `None` when there is none.
    pub fn get(&self, rel: &str) -> Result<Option<Vec<u8>>, RemoteError> {
        let key = Key::from(self.url.key(rel));
        self.counts.gets.fetch_add(1, Ordering::Relaxed);
        let got = self.runtime.block_on(async {
            match self.store.get(&key).await {
                Ok(r) => r.bytes().await.map(Some),
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        });
        let bytes = got.map_err(|e| self.fail(rel, "cannot read", e))?;
        if let Some(b) = &bytes {
            self.counts
                .bytes_in
                .fetch_add(b.len() as u64, Ordering::Relaxed);
        }
        Ok(bytes.map(|b| b.to_vec()))
    }

    /// Bytes `range` of the object at `rel`.
    pub fn get_range(&self, rel: &str, range: Range<u64>) -> Result<Vec<u8>, RemoteError> {
        let key = Key::from(self.url.key(rel));
        self.counts.gets.fetch_add(1, Ordering::Relaxed);
        let bytes = self
            .runtime
            .block_on(self.store.get_range(&key, range.clone()))
            .map_err(|e| self.fail(rel, &format!("cannot read bytes {range:?}"), e))?;
        self.counts
            .bytes_in
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        Ok(bytes.to_vec())
    }

    /// The size of the object at `rel`.
    pub fn size(&self, rel: &str) -> Result<Option<u64>, RemoteError> {
        let key = Key::from(self.url.key(rel));
        self.counts.gets.fetch_add(1, Ordering::Relaxed);
        match self.runtime.block_on(self.store.head(&key)) {
            Ok(m) => Ok(Some(m.size)),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.fail(rel, "cannot look at", e)),
        }
    }

    /// Writes `bytes` as the whole object at `rel`.
    pub fn put(&self, rel: &str, bytes: Vec<u8>) -> Result<(), RemoteError> {
        let key = Key::from(self.url.key(rel));
        let len = bytes.len() as u64;
        self.counts.puts.fetch_add(1, Ordering::Relaxed);
        self.runtime
            .block_on(self.store.put(&key, PutPayload::from(bytes)))
            .map_err(|e| self.fail(rel, "cannot write", e))?;
        self.counts.bytes_out.fetch_add(len, Ordering::Relaxed);
        Ok(())
    }

    /// Writes `bytes` at `rel` only if no object is there (`If-None-Match: *`); returns whether
    /// it was written.
    pub fn put_new(&self, rel: &str, bytes: Vec<u8>) -> Result<bool, RemoteError> {
        let key = Key::from(self.url.key(rel));
        let len = bytes.len() as u64;
        self.counts.puts.fetch_add(1, Ordering::Relaxed);
        let options = PutOptions::from(PutMode::Create);
        match self
            .runtime
            .block_on(self.store.put_opts(&key, PutPayload::from(bytes), options))
        {
            Ok(_) => {
                self.counts.bytes_out.fetch_add(len, Ordering::Relaxed);
                Ok(true)
            }
            Err(object_store::Error::AlreadyExists { .. }) => Ok(false),
            Err(e) => Err(self.fail(rel, "cannot create", e)),
        }
    }

    /// Every object under `rel/` (keys relative to the store's prefix) with its size.
    pub fn list(&self, rel: &str) -> Result<HashMap<String, u64>, RemoteError> {
        let base = self.url.key("");
        let key = Key::from(self.url.key(rel));
        let listed = self.runtime.block_on(async {
            let mut stream = self.store.list(Some(&key));
            let mut out = HashMap::new();
            let mut n = 0u64;
            while let Some(item) = stream.next().await {
                let meta = item?;
                n += 1;
                let full = meta.location.to_string();
                if let Some(r) = full.strip_prefix(&base).and_then(|r| r.strip_prefix('/')) {
                    out.insert(r.to_string(), meta.size);
                }
            }
            Ok::<_, object_store::Error>((out, n))
        });
        let (out, n) = listed.map_err(|e| self.fail(rel, "cannot list", e))?;
        // A listing is one request per thousand keys.
        self.counts
            .lists
            .fetch_add(n.div_ceil(1000).max(1), Ordering::Relaxed);
        Ok(out)
    }

    /// Copies the object at `from` to `to`, on the server.
    pub fn copy(&self, from: &str, to: &str) -> Result<(), RemoteError> {
        let (f, t) = (Key::from(self.url.key(from)), Key::from(self.url.key(to)));
        self.counts.copies.fetch_add(1, Ordering::Relaxed);
        self.runtime
            .block_on(self.store.copy(&f, &t))
            .map_err(|e| self.fail(from, &format!("cannot copy to {to}"), e))
    }

    /// Deletes the object at `rel` (nothing when there is none).
    pub fn delete(&self, rel: &str) -> Result<(), RemoteError> {
        let key = Key::from(self.url.key(rel));
        self.counts.deletes.fetch_add(1, Ordering::Relaxed);
        match self.runtime.block_on(self.store.delete(&key)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.fail(rel, "cannot delete", e)),
        }
    }
}

/// An error with its sources, on one line.
fn error_text(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let more = s.to_string();
        if !text.contains(&more) {
            text.push_str(": ");
            text.push_str(&more);
        }
        source = s.source();
    }
    text
}

/// The keys of `AWS_PROFILE` (default `default`) in the shared credentials file.
fn profile_keys() -> Result<(String, String, Option<String>), String> {
    let profile = std::env::var("AWS_PROFILE").unwrap_or_else(|_| "default".into());
    let file = std::env::var_os("AWS_SHARED_CREDENTIALS_FILE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".aws/credentials")));
    let none = || {
        format!(
            "no credentials: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, or AWS_PROFILE with its keys in ~/.aws/credentials (profile '{profile}' not found)"
        )
    };
    let Some(file) = file else {
        return Err(none());
    };
    let Ok(text) = bricks::durable::read_small_text(&file) else {
        return Err(none());
    };
    let keys = profile_section(&text, &profile);
    match (
        keys.get("aws_access_key_id"),
        keys.get("aws_secret_access_key"),
    ) {
        (Some(id), Some(secret)) => Ok((
            id.clone(),
            secret.clone(),
            keys.get("aws_session_token").cloned(),
        )),
        _ => Err(none()),
    }
}

/// The `key = value` lines of section `[profile]` of an INI text.
fn profile_section(text: &str, profile: &str) -> HashMap<String, String> {
    let mut inside = false;
    let mut keys = HashMap::new();
    for line in text.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let name = name.trim();
            inside =
                name == profile || name.strip_prefix("profile ").map(str::trim) == Some(profile);
        } else if inside {
            if let Some((k, v)) = line.split_once('=') {
                keys.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
            }
        }
    }
    keys
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_urls() {
        assert_eq!(
            Location::parse("s3://my-bucket/surveys/f3.zarr/").unwrap(),
            Location::S3(S3Url {
                bucket: "my-bucket".into(),
                prefix: "surveys/f3.zarr".into()
            })
        );
        assert_eq!(
            Location::parse("file:///data/f3.zarr").unwrap(),
            Location::Local("/data/f3.zarr".into())
        );
        assert_eq!(
            Location::parse("f3.zarr").unwrap(),
            Location::Local("f3.zarr".into())
        );
        for bad in [
            "s3://B/x",
            "s3://bucket",
            "s3://bucket/a//b",
            "s3://bucket/../x",
            "gs://b/x",
        ] {
            assert!(Location::parse(bad).is_err(), "{bad}");
        }
        let url = S3Url {
            bucket: "b".into(),
            prefix: "p/x.zarr".into(),
        };
        assert_eq!(url.key("zarr.json"), "p/x.zarr/zarr.json");
        assert_eq!(url.to_string(), "s3://b/p/x.zarr");
    }

    #[test]
    fn reads_a_profile() {
        let text = "[default]\naws_access_key_id = A\n[profile other]\naws_access_key_id=B\naws_secret_access_key = S\n";
        let keys = profile_section(text, "other");
        assert_eq!(keys["aws_access_key_id"], "B");
        assert_eq!(keys["aws_secret_access_key"], "S");
        assert_eq!(profile_section(text, "default")["aws_access_key_id"], "A");
        assert!(profile_section(text, "none").is_empty());
    }
}
