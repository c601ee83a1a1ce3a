//! The guards in front of the API: the host a request names (no DNS rebinding) and the
//! origin of a `POST` (no page elsewhere drives the robot).

use std::net::SocketAddr;

use anyhow::Result;
use axum::extract::{FromRequest, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::app::*;

/// The hosts a request to a pendant bound at `addr` may name: the address itself, and
/// `localhost`, `127.0.0.1` and `[::1]` on its port, plus `names` (with that port, unless a
/// name gives its own).
pub fn allowed_hosts(addr: SocketAddr, names: &[String]) -> Vec<String> {
    let port = addr.port();
    let mut h =
        vec![addr.to_string(), format!("localhost:{port}"), format!("127.0.0.1:{port}"), format!("[::1]:{port}")];
    for n in names {
        let n = n.trim().to_ascii_lowercase();
        if n.is_empty() {
            continue;
        }
        // `name:port` (or `[v6]:port`) as given; a bare name takes the pendant's port.
        let has_port = match n.rsplit_once(':') {
            Some((host, p)) => p.parse::<u16>().is_ok() && (!host.contains(':') || host.ends_with(']')),
            None => false,
        };
        h.push(if has_port { n } else { format!("{n}:{port}") });
    }
    h
}

/// Every request must name an allowed host ([`allowed_hosts`]): a page of another name —
/// even one whose name a DNS server points at 127.0.0.1 (DNS rebinding) — reaches nothing.
pub(super) async fn host_check(State(app): State<App>, req: Request, next: axum::middleware::Next) -> Response {
    let host = req.headers().get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    if !app.0.hosts.contains(&host) {
        return Reply {
            status: StatusCode::FORBIDDEN,
            message: format!("requests for host `{host}` are refused (allowed: {})", app.0.hosts.join(", ")),
        }
        .into_response();
    }
    next.run(req).await
}

/// A `POST` must be JSON (a cross-site form cannot send that without the browser asking
/// first) and, when the browser names its origin, come from an allowed host's page.
pub(super) fn same_origin(h: &HeaderMap, hosts: &[String]) -> Result<(), Reply> {
    let json = h
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(';').next().is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json")));
    if !json {
        return Err(Reply::bad("the request body must be JSON (Content-Type: application/json)"));
    }
    let host = h.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    if !hosts.contains(&host) {
        return Err(Reply {
            status: StatusCode::FORBIDDEN,
            message: format!("requests for host `{host}` are refused"),
        });
    }
    if let Some(origin) = h.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("").to_ascii_lowercase();
        let from = origin.strip_prefix("http://").unwrap_or("");
        if !hosts.iter().any(|a| a == from) {
            return Err(Reply {
                status: StatusCode::FORBIDDEN,
                message: format!("requests from {origin} are refused"),
            });
        }
    }
    Ok(())
}

/// The body as `T`, with serde's words for what is wrong.
pub(super) fn body<T: serde::de::DeserializeOwned>(b: &[u8]) -> Result<T, Reply> {
    let b = if b.iter().all(u8::is_ascii_whitespace) { b"{}".as_slice() } else { b };
    serde_json::from_slice(b).map_err(|e| Reply::bad(format!("malformed request: {e}")))
}

/// The largest request body the pendant reads (its requests are a few dozen bytes).
pub(super) const BODY_LIMIT: usize = 64 * 1024;

/// The largest body of `POST /api/program`: a pasted program of the wire's largest size,
/// twice for its JSON escaping.
pub(super) const PROGRAM_BODY_LIMIT: usize = 2 * zenarm_wire::limits::MAX_PROGRAM_BYTES + 4096;

/// A pendant `POST`, taken apart and checked before any handler runs: JSON from the
/// pendant's own origin ([`same_origin`]), the robot of `?robot=`, the body as `T`. What
/// fails is the [`Reply`] the page shows.
pub(super) struct Post<T, const LIMIT: usize = BODY_LIMIT> {
    pub(super) robot: String,
    pub(super) body: T,
}

impl<T: serde::de::DeserializeOwned, const LIMIT: usize> FromRequest<App> for Post<T, LIMIT> {
    type Rejection = Reply;

    async fn from_request(req: Request, app: &App) -> Result<Self, Reply> {
        let (parts, b) = req.into_parts();
        same_origin(&parts.headers, &app.0.hosts)?;
        let Query(w) = Query::<Which>::try_from_uri(&parts.uri).map_err(|e| Reply::bad(format!("query: {e}")))?;
        let robot = app.robot(&w)?;
        let bytes = axum::body::to_bytes(b, LIMIT)
            .await
            .map_err(|e| Reply::bad(format!("the request body (at most {LIMIT} bytes): {e}")))?;
        Ok(Post { robot, body: body(&bytes)? })
    }
}
