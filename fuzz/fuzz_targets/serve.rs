//! Fuzzes the server's paths, queries and headers: an input is a request head (`METHOD TARGET`,
//! then `Name: value` lines), run in process through the router `seisocc serve` serves, over the
//! template store. GET, HEAD and OPTIONS only: a POST could start a job that writes into the
//! template (bodies are `tests/serve_random.rs`'s). Errors are fine; a panic, a 5xx on the intact
//! store, or a peak of live heap beyond 64 × the input + 192 MiB (a render's image, the caches'
//! 32 MiB) are bugs. Renders are kept to 64 × 64 (a larger one takes longer than an input may).

#![no_main]

#[path = "common/mod.rs"]
mod common;

use std::net::SocketAddr;
use std::sync::OnceLock;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Method, Request};
use libfuzzer_sys::fuzz_target;
use tower::ServiceExt;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

struct Fixture {
    routes: seisocc::serve::Routes,
    runtime: tokio::runtime::Runtime,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let mut options = seisocc::serve::ServeOptions::new(vec![common::template().to_path_buf()]);
        options.memory = 32 << 20;
        Fixture {
            routes: seisocc::serve::Routes::build(&options, 8080).expect("the template serves"),
            runtime: tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("a runtime"),
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut lines = text.lines();
    let Some((method, target)) = lines.next().and_then(|l| l.split_once(' ')) else {
        return;
    };
    // A render at its default size (or any large one) takes seconds, under ASan more than the
    // run's per-input timeout: renders here are at most 64 × 64, and get 32 × 32 by default.
    // What the URI keeps: no fragment.
    let target = target.split('#').next().unwrap_or_default();
    let query = target.split_once('?').map_or("", |(_, q)| q);
    let sizes: Vec<String> = query
        .split('&')
        .filter_map(|kv| kv.split_once('=').or(Some((kv, ""))))
        .filter(|(k, _)| seisocc::serve::guard::percent_decode(k) == "size")
        .map(|(_, v)| seisocc::serve::guard::percent_decode(v))
        .collect();
    let large = |v: &String| {
        v.split('x')
            .any(|n| n.trim().parse::<u64>().map_or(true, |n| n > 64))
    };
    if sizes.iter().any(large) {
        return;
    }
    let target = if target.contains("render") && sizes.is_empty() {
        format!("{target}{}size=32x32", if target.contains('?') { '&' } else { '?' })
    } else {
        target.to_string()
    };
    let method = match method {
        "HEAD" => Method::HEAD,
        "OPTIONS" => Method::OPTIONS,
        _ => Method::GET,
    };
    let mut builder = Request::builder().method(method).uri(target.as_str());
    let mut host = false;
    for line in lines {
        if let Some((k, v)) = line.split_once(':') {
            host |= k.trim().eq_ignore_ascii_case("host");
            builder = builder.header(k.trim(), v.trim());
        }
    }
    if !host {
        builder = builder.header("host", "127.0.0.1:8080");
    }
    let Ok(mut request) = builder.body(Body::empty()) else {
        return;
    };
    request
        .extensions_mut()
        .insert(ConnectInfo(SocketAddr::from(([127, 0, 0, 1], 40000))));
    let f = fixture();
    common::bounded(data.len(), 64, 192 << 20, || {
        let (status, body) = f.runtime.block_on(async {
            let response = f.routes.router.clone().oneshot(request).await.expect("infallible");
            let status = response.status();
            (status, axum::body::to_bytes(response.into_body(), 256 << 20).await)
        });
        assert!(
            !status.is_server_error(),
            "{text:?}: {status} {:?}",
            body.map(|b| String::from_utf8_lossy(&b).into_owned())
        );
    });
});
