//! What every request passes before it reaches a handler: the Host header checked against the
//! names the server was bound under (so that a page on another site cannot reach a local server
//! by DNS rebinding), the token (required whenever the server listens beyond loopback), the
//! request line's size, and a bound on each client's requests in flight.
//!
//! The token is accepted as `?token=`, `Authorization: Bearer`, or the `seisocc_token` cookie
//! that a page loaded with `?token=` receives, so that the page's own requests carry it.
//! Requests that change a store come only from the server's own page (its origin, a JSON body).

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tokio::sync::Semaphore;

use super::error::ApiError;

/// Longest path and query accepted (bytes).
pub const MAX_PATH: usize = 2048;
pub const MAX_QUERY: usize = 16 * 1024;

const COOKIE: &str = "seisocc_token";

/// Which Host headers are accepted.
#[derive(Clone, Debug)]
pub enum Hosts {
    /// Only these names (lower case, without the port).
    Names(Vec<String>),
    /// Any IP literal (no DNS name can rebind to one), or these names: a wildcard bind.
    IpsOr(Vec<String>),
}

/// The checks' settings and the per-client counters.
pub struct Guard {
    pub token: Option<String>,
    pub hosts: Hosts,
    pub port: u16,
    pub per_client: usize,
    clients: Mutex<HashMap<IpAddr, Arc<Semaphore>>>,
}

impl Guard {
    pub fn new(token: Option<String>, hosts: Hosts, port: u16, per_client: usize) -> Guard {
        Guard {
            token,
            hosts,
            port,
            per_client,
            clients: Mutex::new(HashMap::new()),
        }
    }

    /// Whether a Host header value names this server.
    pub fn host_allowed(&self, host: &str) -> bool {
        let host = host.to_ascii_lowercase();
        let (name, port) = match host.rsplit_once(':') {
            Some((n, _)) if !n.ends_with(']') && n.contains(':') => (host.as_str(), None), // bare IPv6
            Some((n, p)) => (n, Some(p)),
            None => (host.as_str(), None),
        };
        if port.is_some_and(|p| p.parse::<u16>().ok() != Some(self.port)) {
            return false;
        }
        let bare = name.trim_start_matches('[').trim_end_matches(']');
        match &self.hosts {
            Hosts::Names(names) => names.iter().any(|n| n == bare),
            Hosts::IpsOr(names) => {
                bare.parse::<IpAddr>().is_ok() || names.iter().any(|n| n == bare)
            }
        }
    }

    /// The token a request presents, if any.
    fn presented<'a>(req: &'a Request) -> (Option<String>, bool) {
        let from_query = req.uri().query().and_then(|q| {
            q.split('&')
                .filter_map(|kv| kv.split_once('='))
                .find(|(k, _)| *k == "token")
                .map(|(_, v)| percent_decode(v))
        });
        if let Some(t) = from_query {
            return (Some(t), true);
        }
        let headers = req.headers();
        if let Some(t) = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
        {
            return (Some(t.trim().to_string()), false);
        }
        let cookie = headers
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .filter_map(|kv| kv.trim().split_once('='))
            .find(|(k, _)| *k == COOKIE)
            .map(|(_, v)| v.to_string());
        (cookie, false)
    }

    fn client(&self, ip: IpAddr) -> Arc<Semaphore> {
        let mut clients = self.clients.lock().unwrap_or_else(|p| p.into_inner());
        if clients.len() > 4096 {
            clients.retain(|_, s| s.available_permits() < self.per_client);
        }
        clients
            .entry(ip)
            .or_insert_with(|| Arc::new(Semaphore::new(self.per_client)))
            .clone()
    }
}

/// Compares in time independent of where the strings differ.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// `%XX` and `+` decoded (invalid escapes kept as they are).
pub fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'%' if i + 2 < bytes.len() && s.is_char_boundary(i + 3) => {
                match u8::from_str_radix(&s[i + 1..i + 3], 16) {
                    Ok(b) => {
                        out.push(b);
                        i += 3;
                        continue;
                    }
                    Err(_) => out.push(b'%'),
                }
            }
            b'+' => out.push(b' '),
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// A request that changes something (any method but GET, HEAD and OPTIONS) must come from
/// this server's own page: its `Origin`, where the browser sends one, is this host, and its
/// body is JSON (which no cross-site form can send without a CORS preflight, which is
/// refused). So a page on another site cannot start jobs on a local server.
fn same_origin_write(req: &Request, host: &str) -> Result<(), ApiError> {
    use axum::http::Method;
    if matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS) {
        return Ok(());
    }
    let refuse = |field, why: String| {
        Err(ApiError::with_status(
            StatusCode::FORBIDDEN,
            Some(field),
            why,
        ))
    };
    if let Some(origin) = req.headers().get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or_default();
        let own = origin
            .strip_prefix("http://")
            .or_else(|| origin.strip_prefix("https://"))
            .is_some_and(|o| o.eq_ignore_ascii_case(host));
        if !own {
            return refuse(
                "origin",
                format!(
                    "{} from origin '{origin}': only this server's page may change a store",
                    req.method()
                ),
            );
        }
    }
    let json = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(';').next().unwrap_or_default().trim() == "application/json");
    if *req.method() == Method::POST && !json {
        return refuse(
            "content-type",
            "a POST's body is JSON (Content-Type: application/json)".into(),
        );
    }
    Ok(())
}

/// The middleware.
pub async fn check(
    State(guard): State<Arc<Guard>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    req: Request,
    next: Next,
) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .map(str::to_string)
        .or_else(|| req.uri().authority().map(|a| a.to_string()));
    if !host.as_deref().is_some_and(|h| guard.host_allowed(h)) {
        return ApiError::with_status(
            StatusCode::FORBIDDEN,
            Some("host"),
            format!(
                "Host '{}' is not a name this server was bound under (see --allow-host)",
                host.unwrap_or_default()
            ),
        )
        .into_response();
    }
    if let Err(e) = same_origin_write(&req, host.as_deref().unwrap_or_default()) {
        return e.into_response();
    }
    if req.uri().path().len() > MAX_PATH {
        return ApiError::with_status(
            StatusCode::URI_TOO_LONG,
            Some("path"),
            "the path is too long",
        )
        .into_response();
    }
    if req.uri().query().is_some_and(|q| q.len() > MAX_QUERY) {
        return ApiError::with_status(
            StatusCode::URI_TOO_LONG,
            Some("query"),
            format!("the query is longer than {MAX_QUERY} bytes"),
        )
        .into_response();
    }
    let mut set_cookie = None;
    if let Some(token) = &guard.token {
        let (presented, in_query) = Guard::presented(&req);
        if !presented.as_deref().is_some_and(|p| same(p, token)) {
            let what = if presented.is_some() { "a wrong" } else { "no" };
            return ApiError::with_status(
                StatusCode::UNAUTHORIZED,
                Some("token"),
                format!("{what} token: open the URL the server printed (it holds ?token=…)"),
            )
            .into_response();
        }
        if in_query {
            set_cookie = HeaderValue::from_str(&format!(
                "{COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
            ))
            .ok();
        }
    }
    let Ok(_permit) = guard.client(peer.ip()).try_acquire_owned() else {
        return ApiError::with_status(
            StatusCode::TOO_MANY_REQUESTS,
            None,
            format!(
                "more than {} requests in flight from {}",
                guard.per_client,
                peer.ip()
            ),
        )
        .into_response();
    };
    let mut response = next.run(req).await;
    if let Some(c) = set_cookie {
        response.headers_mut().append(header::SET_COOKIE, c);
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_are_checked_by_name_and_port() {
        let names = Hosts::Names(vec!["127.0.0.1".into(), "localhost".into(), "::1".into()]);
        let g = Guard::new(None, names, 8080, 4);
        assert!(g.host_allowed("127.0.0.1:8080"));
        assert!(g.host_allowed("LOCALHOST:8080"));
        assert!(g.host_allowed("[::1]:8080"));
        assert!(g.host_allowed("localhost"));
        assert!(!g.host_allowed("evil.example:8080"));
        assert!(!g.host_allowed("localhost:9999"));
        let wild = Guard::new(None, Hosts::IpsOr(vec!["box".into()]), 80, 4);
        assert!(wild.host_allowed("10.1.2.3:80"));
        assert!(wild.host_allowed("box:80"));
        assert!(!wild.host_allowed("rebind.example:80"));
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%2Fb+c"), "a/b c");
        assert_eq!(percent_decode("%zz%4"), "%zz%4");
    }
}
