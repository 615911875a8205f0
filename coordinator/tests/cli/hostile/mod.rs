//! Hostile input over HTTP (ARCHITECTURE.md, invariant 5; RELIABILITY.md, "Hostile input"): the route table's auth, body limits
//! and request timeout on every route, path traversal through job ids, unit
//! indices and output names, and property tests of random requests. Each
//! checks that the store (and the directory around it) is unchanged byte
//! for byte. The server runs in-process, as in `http.rs`, with a token.

use crate::cluster::snapshot_dir;
use crate::http::TestServer;
use lux_common::job::JobSpec;
use lux_coordinator::service::{OPENAPI, RouteInfo, ServerConfig, route_table};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

const TOKEN: &str = "hostile-input-token-6";

/// Every wrong way of presenting the token.
const WRONG_AUTH: [Option<&str>; 7] = [
    None,
    Some("Bearer wrong"),
    Some("Bearer hostile-input-token-"),
    Some("Bearer hostile-input-token-66"),
    Some("bearer hostile-input-token-6"),
    Some("hostile-input-token-6"),
    Some("Basic aG9zdGlsZS1pbnB1dC10b2tlbi02"),
];

fn config() -> ServerConfig {
    ServerConfig { token: Some(TOKEN.into()), max_body_bytes: 16 << 10, ..ServerConfig::default() }
}

/// An answer read off the socket: the status line's code, the head, the body.
#[derive(Debug)]
struct Raw {
    status: u16,
    head: String,
    body: Vec<u8>,
}

/// Writes `request` (which should say `Connection: close`) and reads the
/// answer to the end of the connection. Panics unless it is a well-formed
/// HTTP/1.1 response: a status line, a head ending in a blank line, and as
/// many body bytes as the Content-Length says.
fn raw(base: &str, request: &[u8]) -> Raw {
    let addr = base.trim_start_matches("http://");
    let mut stream = TcpStream::connect(addr).expect("connect");
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    // The server may answer (and close) before reading a body it refuses.
    let _ = stream.write_all(request);
    read_answer(&mut stream, !request.starts_with(b"HEAD "))
}

/// Reads one answer to the end of the connection; a HEAD answer
/// (`with_body` false) has a Content-Length but no body.
fn read_answer(stream: &mut TcpStream, with_body: bool) -> Raw {
    let mut bytes = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => bytes.extend_from_slice(&buf[..n]),
            // A reset after the whole answer arrived (the server closed with
            // unread request bytes) ends the answer too.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset && !bytes.is_empty() => break,
            Err(e) => panic!("reading the answer: {e} after {} bytes", bytes.len()),
        }
    }
    let end = bytes.windows(4).position(|w| w == b"\r\n\r\n").unwrap_or_else(|| {
        panic!("no complete response head in {:?}", String::from_utf8_lossy(&bytes[..bytes.len().min(300)]))
    });
    let head = String::from_utf8(bytes[..end].to_vec()).expect("head is text");
    let status_line = head.lines().next().unwrap_or("");
    let status = status_line
        .strip_prefix("HTTP/1.1 ")
        .and_then(|rest| rest.get(..3))
        .and_then(|code| code.parse().ok())
        .unwrap_or_else(|| panic!("malformed status line {status_line:?}"));
    let body = bytes[end + 4..].to_vec();
    let length = head.lines().find_map(|l| {
        let (name, value) = l.split_once(':')?;
        name.eq_ignore_ascii_case("content-length").then(|| value.trim().parse::<usize>().expect("a length"))
    });
    if let Some(length) = length.filter(|_| with_body) {
        assert_eq!(body.len(), length, "body length differs from Content-Length in {head}");
    }
    Raw { status, head, body }
}

/// A request with `Connection: close` and, when given, the Authorization header.
fn request(method: &str, path: &str, auth: Option<&str>, extra: &str, body: &[u8]) -> Vec<u8> {
    let mut out = format!("{method} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n");
    if let Some(auth) = auth {
        out.push_str(&format!("Authorization: {auth}\r\n"));
    }
    out.push_str(extra);
    out.push_str(&format!("Content-Length: {}\r\n\r\n", body.len()));
    let mut out = out.into_bytes();
    out.extend_from_slice(body);
    out
}

fn bearer() -> String {
    format!("Bearer {TOKEN}")
}

/// The route's path with its parameters filled in.
fn concrete(route: &RouteInfo, job: &str) -> String {
    route
        .path
        .replace("{id}", job)
        .replace("{*path}", "render.json")
        .replace("{unit}", "0")
        .replace("{lease}", "no-such-lease")
}

/// Routes whose OpenAPI operation takes a request body.
fn body_routes() -> Vec<RouteInfo> {
    let doc: serde_json::Value = serde_json::from_str(OPENAPI).expect("openapi.json");
    route_table()
        .into_iter()
        .filter(|r| {
            let op = &doc["paths"][r.path.replace("{*", "{")][r.method.as_str().to_lowercase()];
            assert!(op.is_object(), "{} {} is not in openapi.json", r.method, r.path);
            op.get("requestBody").is_some()
        })
        .collect()
}

/// Without the token, or with any wrong form of it, every route but
/// `/healthz` answers 401 and changes nothing; with it, none answers 401.
/// The routes come from the router's own table, so a new route is covered.
#[test]
fn every_route_but_healthz_needs_the_token() {
    let s = TestServer::start("hostile-auth", config());
    let (job, _) = s.small_job(Some(TOKEN));
    let routes = route_table();
    assert!(routes.len() >= 14, "the route table lost routes: {routes:?}");
    let before = snapshot_dir(&s.data);
    for route in &routes {
        let path = concrete(route, &job);
        for auth in WRONG_AUTH {
            let a = raw(&s.base, &request(route.method.as_str(), &path, auth, "", b"{}"));
            if route.public {
                assert_eq!(a.status, 200, "{} {path} with {auth:?}: {}", route.method, a.head);
            } else {
                assert_eq!(a.status, 401, "{} {path} with {auth:?}: {}", route.method, a.head);
                let text = String::from_utf8_lossy(&a.body);
                assert!(text.contains("bearer token"), "{} {path}: {text}", route.method);
            }
        }
    }
    assert_eq!(snapshot_dir(&s.data), before, "a request without the token changed the store");
    assert_eq!(routes.iter().filter(|r| r.public).map(|r| r.path).collect::<Vec<_>>(), ["/healthz"]);
    // The right token gets past the check on every route (the cancel and the delete last).
    let mut with_token: Vec<&RouteInfo> = routes.iter().collect();
    with_token.sort_by_key(|r| (r.method.as_str() == "DELETE", r.path.ends_with("/cancel")));
    for route in with_token {
        let path = concrete(route, &job);
        let a = raw(&s.base, &request(route.method.as_str(), &path, Some(&bearer()), "", b""));
        assert_ne!(a.status, 401, "{} {path} refused the right token", route.method);
        assert!(a.status < 500, "{} {path}: {}", route.method, a.head);
    }
}

/// A body over the limit is refused with 413 on every route: from its
/// Content-Length before it is read (every route), and, sent chunked with
/// no length, when buffering passes the limit (the routes that read one).
#[test]
fn oversized_bodies_are_413_on_every_route() {
    let s = TestServer::start("hostile-413", config());
    let (job, _) = s.small_job(Some(TOKEN));
    let before = snapshot_dir(&s.data);
    let limit = config().max_body_bytes;
    for route in route_table() {
        let path = concrete(&route, &job);
        let head = format!(
            "{} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\nAuthorization: {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            route.method,
            bearer(),
            limit + 1
        );
        let a = raw(&s.base, head.as_bytes());
        assert_eq!(a.status, 413, "{} {path} with a declared {}-byte body: {}", route.method, limit + 1, a.head);
    }
    let body_routes = body_routes();
    let mut methods: Vec<String> = body_routes.iter().map(|r| format!("{} {}", r.method, r.path)).collect();
    methods.sort();
    assert_eq!(
        methods,
        [
            "POST /v1/jobs",
            "POST /v1/jobs/{id}/priority",
            "POST /v1/leases",
            "POST /v1/leases/{lease}/fail",
            "PUT /v1/assets/{sha256}",
            "PUT /v1/jobs/{id}/units/{unit}"
        ]
    );
    for route in body_routes {
        let path = concrete(&route, &job);
        // A JSON-looking body, so that the JSON routes buffer it whole.
        let mut body = vec![b' '; limit + 100];
        body[0] = b'{';
        let mut req = format!(
            "{} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\nAuthorization: {}\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n",
            route.method,
            bearer()
        )
        .into_bytes();
        for piece in body.chunks(4096) {
            req.extend_from_slice(format!("{:x}\r\n", piece.len()).as_bytes());
            req.extend_from_slice(piece);
            req.extend_from_slice(b"\r\n");
        }
        req.extend_from_slice(b"0\r\n\r\n");
        let a = raw(&s.base, &req);
        assert_eq!(a.status, 413, "{} {path} with a chunked {}-byte body: {}", route.method, body.len(), a.head);
    }
    assert_eq!(snapshot_dir(&s.data), before, "an oversized request changed the store");
}

/// A client that sends its head and part of its body, then stalls, is
/// answered 408 once the request timeout (here 300 ms) passes, on every
/// route that reads a body. (The bound checked is loose, 15 s, so a loaded
/// machine cannot fail it; without the timeout the read would hang for good
/// and fail at the socket's 20 s read timeout.)
#[test]
fn a_stalled_body_is_cut_off_by_the_request_timeout() {
    let s = TestServer::start("hostile-slow", ServerConfig { request_timeout: Duration::from_millis(300), ..config() });
    let (job, _) = s.small_job(Some(TOKEN));
    let before = snapshot_dir(&s.data);
    for route in body_routes() {
        let path = concrete(&route, &job);
        let addr = s.base.trim_start_matches("http://");
        let mut stream = TcpStream::connect(addr).expect("connect");
        stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
        write!(
            stream,
            "{} {path} HTTP/1.1\r\nHost: localhost\r\nAuthorization: {}\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{{\"settings\":",
            route.method,
            bearer()
        )
        .expect("write");
        let started = std::time::Instant::now();
        let a = read_answer(&mut stream, true);
        assert_eq!(a.status, 408, "{} {path}: {}", route.method, a.head);
        assert!(started.elapsed() < Duration::from_secs(15), "{} {path} took {:?}", route.method, started.elapsed());
    }
    assert_eq!(snapshot_dir(&s.data), before, "a stalled request changed the store");
}

/// A client that never finishes its request head (or never sends one) is
/// disconnected once the header timeout (here 300 ms) passes, before any
/// route sees it. Same loose 15 s bound; without the timeout the socket's
/// 20 s read timeout fails the test.
#[test]
fn a_stalled_request_head_is_disconnected() {
    let s =
        TestServer::start("hostile-slow-head", ServerConfig { header_timeout: Duration::from_millis(300), ..config() });
    let addr = s.base.trim_start_matches("http://");
    for partial in [&b""[..], b"GET /v1/jobs HTTP/1.1\r\nHost: localhost\r\nAuthoriz"] {
        let mut stream = TcpStream::connect(addr).expect("connect");
        stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
        stream.write_all(partial).expect("write");
        let started = std::time::Instant::now();
        let mut buf = [0u8; 256];
        match stream.read(&mut buf) {
            Ok(n) => {
                assert!(n == 0 || buf[..n].starts_with(b"HTTP/1.1 408"), "{:?}", String::from_utf8_lossy(&buf[..n]))
            }
            Err(e) => assert_eq!(e.kind(), std::io::ErrorKind::ConnectionReset, "{e} after {:?}", started.elapsed()),
        }
        assert!(started.elapsed() < Duration::from_secs(15), "the connection stayed open {:?}", started.elapsed());
    }
    // The server still answers.
    assert_eq!(raw(&s.base, &request("GET", "/healthz", None, "", b"")).status, 200);
}

mod random_requests;
mod traversal;
