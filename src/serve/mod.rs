//! `seisocc serve`: an HTTP server for inspecting stores in a browser, out of core.
//!
//! The stages of a request: [`conn`] (connection limits and timeouts), [`guard`] (Host, token,
//! request size, a client's requests in flight) → [`api`] (routes: parse, then run the work through [`jobs`] off the async threads,
//! cancelled when the client drops the request) → [`tiles`] (slice and section tiles cut from
//! the bricks they cross), [`stats`] (histogram, percentiles, spectrum, voxel picks) or
//! [`zarr`] (the store as a static Zarr v3 tree with OME-Zarr metadata, unshuffled where its
//! bricks are shuffled). Every store and client share one decoded-brick cache, bounded by
//! `--memory` ([`catalog`]). [`page`] embeds the inspection page (plain ES modules under
//! `src/serve/web/`), so the binary needs no files beside it.

pub mod api;
pub mod catalog;
pub mod conn;
pub mod error;
pub mod guard;
pub mod jobs;
pub mod page;
pub mod stats;
pub mod tasks;
pub mod tiles;
pub mod zarr;

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::Arc;

use axum::http::{header, HeaderMap, HeaderName, HeaderValue, Method};
use axum::Router;
use tower_http::compression::predicate::{DefaultPredicate, Predicate};
use tower_http::compression::CompressionLayer;
use tower_http::cors::CorsLayer;

pub use error::{ApiError, ServeError};

/// How to serve.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    pub stores: Vec<PathBuf>,
    pub bind: IpAddr,
    /// 0 picks a free port.
    pub port: u16,
    /// Required by every request when set; generated when `bind` is not loopback and none is
    /// given.
    pub token: Option<String>,
    /// Bytes of decoded bricks and transcoded shards kept in memory.
    pub memory: u64,
    /// An origin allowed to call the API from its pages (no CORS without one).
    pub cors: Option<String>,
    /// More names the server may be reached under (the Host header).
    pub allow_hosts: Vec<String>,
    /// Default tile size.
    pub tile: usize,
    /// Requests one client may have in flight.
    pub per_client: usize,
    /// Connections open at once, and how long a client may keep one waiting.
    pub limits: conn::Limits,
}

impl ServeOptions {
    pub fn new(stores: Vec<PathBuf>) -> ServeOptions {
        ServeOptions {
            stores,
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8080,
            token: None,
            memory: 1 << 30,
            cors: None,
            allow_hosts: Vec::new(),
            tile: 256,
            per_client: 64,
            limits: conn::Limits::default(),
        }
    }
}

/// A running server.
pub struct Server {
    pub address: SocketAddr,
    /// The page's URL (with the token when there is one).
    pub url: String,
    pub token: Option<String>,
    pub ids: Vec<String>,
    runtime: Option<tokio::runtime::Runtime>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    app: Arc<api::App>,
}

/// A token of 128 random bits, hex.
fn new_token() -> String {
    let mut bytes = [0u8; 16];
    if let Ok(mut f) = std::fs::File::open("/dev/urandom") {
        let _ = std::io::Read::read_exact(&mut f, &mut bytes);
    }
    if bytes == [0; 16] {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        bytes = (t ^ (std::process::id() as u128) << 64).to_le_bytes();
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn machine_name() -> Option<String> {
    std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|s| s.trim().to_ascii_lowercase())
        .filter(|s| !s.is_empty())
}

/// The stores opened and the router over them, before any socket: what [`Server::start`]
/// serves, and what the fuzz target drives request by request.
pub struct Routes {
    pub router: Router,
    /// The page's URL (with the token when there is one).
    pub url: String,
    pub token: Option<String>,
    pub ids: Vec<String>,
    app: Arc<api::App>,
}

impl Routes {
    /// Opens the stores and builds the router for a server listening on `port`.
    pub fn build(options: &ServeOptions, port: u16) -> Result<Routes, ServeError> {
        let memory = options.memory as usize;
        // Of the memory: 5/8 decoded bricks, 1/4 transcoded shards, 1/8 a render's bricks.
        let catalog = Arc::new(catalog::Catalog::open(&options.stores, memory / 8 * 5)?);
        let loopback = options.bind.is_loopback();
        let token = match (&options.token, loopback) {
            (Some(t), _) => Some(t.clone()),
            (None, false) => Some(new_token()),
            (None, true) => None,
        };
        let mut names: Vec<String> = options
            .allow_hosts
            .iter()
            .map(|h| h.to_ascii_lowercase())
            .collect();
        let hosts = if loopback {
            names.extend(["localhost", "127.0.0.1", "::1"].map(String::from));
            guard::Hosts::Names(names)
        } else if options.bind.is_unspecified() {
            names.extend(machine_name());
            names.push("localhost".into());
            guard::Hosts::IpsOr(names)
        } else {
            names.push(options.bind.to_string());
            names.extend(machine_name());
            guard::Hosts::Names(names)
        };
        let host = if options.bind.is_unspecified() {
            machine_name().unwrap_or_else(|| "localhost".into())
        } else if let IpAddr::V6(v6) = options.bind {
            format!("[{v6}]")
        } else {
            options.bind.to_string()
        };
        let url = match &token {
            Some(t) => format!("http://{host}:{}/?token={t}", port),
            None => format!("http://{host}:{}/", port),
        };
        let cors = match &options.cors {
            None => None,
            Some(origin) => {
                let ok = (origin.starts_with("http://") || origin.starts_with("https://"))
                    && !origin.trim_end_matches('/').contains(['?', '#', ' ']);
                let value = HeaderValue::from_str(origin.trim_end_matches('/'))
                    .ok()
                    .filter(|_| ok)
                    .ok_or_else(|| ServeError::Cors(origin.clone()))?;
                let exposed = [
                    "x-seisocc-width",
                    "x-seisocc-height",
                    "x-seisocc-format",
                    "x-seisocc-lo",
                    "x-seisocc-step",
                    "x-seisocc-image",
                    "x-seisocc-index",
                    "x-seisocc-level-index",
                    "x-seisocc-position",
                    "x-seisocc-brick",
                    "x-seisocc-extent",
                    "x-seisocc-shuffle",
                    "x-seisocc-apron",
                    "x-seisocc-encoding",
                    "x-seisocc-bricks",
                    "x-seisocc-stats",
                    "content-range",
                    "etag",
                ]
                .map(HeaderName::from_static);
                Some(
                    CorsLayer::new()
                        .allow_origin(value)
                        .allow_methods([Method::GET, Method::HEAD])
                        .allow_headers([
                            header::RANGE,
                            header::AUTHORIZATION,
                            header::IF_NONE_MATCH,
                        ])
                        .expose_headers(exposed),
                )
            }
        };
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let app = Arc::new(api::App {
            catalog: catalog.clone(),
            jobs: jobs::Jobs::new(2 * cores),
            shards: zarr::ShardCache::new(memory / 4),
            tile: options.tile,
            renders: tokio::sync::Semaphore::new(1),
            render_cache: memory / 8,
            gpu: std::sync::OnceLock::new(),
            tasks: tasks::Tasks::default(),
            job_memory: options.memory / 4,
        });
        let guard = Arc::new(guard::Guard::new(
            token.clone(),
            hosts,
            port,
            options.per_client,
        ));
        let mut router: Router = api::routes(app.clone())
            .merge(page::routes())
            .fallback(api::not_found)
            .layer(axum::middleware::from_fn_with_state(guard, guard::check))
            .layer(tower_http::timeout::RequestBodyTimeoutLayer::new(
                options.limits.client_timeout,
            ))
            .layer(
                CompressionLayer::new().compress_when(
                    // A resource served by byte range (the `/zarr/` files) goes as stored: its
                    // ranges and its length are then the file's, which range readers rely on
                    // (neuroglancer sizes a shard with HEAD before reading its index), and its
                    // shards are compressed already.
                    DefaultPredicate::new()
                        .and(|_, _, h: &HeaderMap, _: &_| !h.contains_key(header::ACCEPT_RANGES)),
                ),
            );
        if let Some(c) = cors {
            router = router.layer(c);
        }
        Ok(Routes {
            router,
            url,
            token,
            ids: catalog.ids(),
            app,
        })
    }
}

impl Server {
    /// Opens the stores, binds and starts serving in the background.
    pub fn start(options: ServeOptions) -> Result<Server, ServeError> {
        let listener = std::net::TcpListener::bind((options.bind, options.port)).map_err(|e| {
            ServeError::Listen {
                address: SocketAddr::new(options.bind, options.port).to_string(),
                source: e,
            }
        })?;
        let address = listener.local_addr().map_err(ServeError::Runtime)?;
        listener
            .set_nonblocking(true)
            .map_err(ServeError::Runtime)?;
        let routes = Routes::build(&options, address.port())?;
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(cores.clamp(2, 4))
            .max_blocking_threads(4 * cores + 8)
            .enable_all()
            .build()
            .map_err(ServeError::Runtime)?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let listener = {
            let _enter = runtime.enter();
            tokio::net::TcpListener::from_std(listener).map_err(ServeError::Runtime)?
        };
        let mut limits = options.limits;
        limits.connections = conn::descriptor_room(limits.connections);
        let router = routes.router;
        runtime.spawn(conn::serve(listener, router, limits, async {
            let _ = stopped.await;
        }));
        Ok(Server {
            address,
            url: routes.url,
            token: routes.token,
            ids: routes.ids,
            runtime: Some(runtime),
            stop: Some(stop),
            app: routes.app,
        })
    }

    /// Serves until Ctrl-C (or SIGTERM).
    pub fn wait_for_interrupt(&self) {
        if let Some(rt) = &self.runtime {
            rt.block_on(async {
                #[cfg(unix)]
                {
                    use tokio::signal::unix::{signal, SignalKind};
                    match signal(SignalKind::terminate()) {
                        Ok(mut term) => {
                            tokio::select! {
                                _ = tokio::signal::ctrl_c() => {}
                                _ = term.recv() => {}
                            }
                        }
                        Err(_) => {
                            let _ = tokio::signal::ctrl_c().await;
                        }
                    }
                }
                #[cfg(not(unix))]
                let _ = tokio::signal::ctrl_c().await;
            });
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        // Running jobs stop at their next slab and delete their staging volumes.
        self.app
            .tasks
            .cancel_all_and_wait(std::time::Duration::from_secs(10));
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(2));
        }
    }
}
