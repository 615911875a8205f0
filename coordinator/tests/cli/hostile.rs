//! Hostile input over HTTP (issue 6): the route table's auth, body limits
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
    // The right token gets past the check on every route (the cancel last).
    let mut with_token: Vec<&RouteInfo> = routes.iter().collect();
    with_token.sort_by_key(|r| r.path.ends_with("/cancel"));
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
    assert_eq!(methods, ["POST /v1/jobs", "POST /v1/leases", "PUT /v1/jobs/{id}/units/{unit}"]);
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

/// Everything under the test's directory: the store and, beside it, a
/// directory with a secret that no request may read or change.
fn outside_and_store(s: &TestServer) -> Vec<(String, Vec<u8>)> {
    snapshot_dir(s.data.parent().expect("test dir"))
}

const SECRET: &str = "the secret outside the data directory";

fn place_secret(s: &TestServer) -> std::path::PathBuf {
    let outside = s.data.parent().expect("test dir").join("outside");
    std::fs::create_dir_all(&outside).expect("outside dir");
    let secret = outside.join("secret.txt");
    std::fs::write(&secret, SECRET).expect("secret");
    secret
}

fn assert_no_leak(a: &Raw, what: &str) {
    let text = String::from_utf8_lossy(&a.body);
    assert!(a.status >= 400 && a.status < 500, "{what}: {} {text}", a.status);
    for leak in [SECRET, "root:", "\"shard_bins\""] {
        assert!(!text.contains(leak), "{what} leaked {leak:?}: {text}");
    }
}

/// Hostile job ids and unit indices, raw and percent-encoded, on every
/// route that takes them: each is a 4xx that reads nothing and writes
/// nothing outside (or inside) the data directory.
#[test]
fn hostile_job_ids_and_unit_indices_reach_nothing() {
    let s = TestServer::start("hostile-ids", config());
    let (job, _) = s.small_job(Some(TOKEN));
    place_secret(&s);
    let long = "a".repeat(5000);
    let ids = [
        "..",
        "../../etc/passwd",
        "..%2F..%2F..%2Fetc%2Fpasswd",
        "%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "%2e%2e",
        "%2Fetc%2Fpasswd",
        "..%5C..%5Coutside%5Csecret.txt",
        "..\\..\\outside",
        "%00",
        &format!("{job}%00"),
        &format!("{job}%2F..%2F{job}"),
        &format!("..%2F{job}"),
        &job.to_uppercase(),
        "..%2F..%2Foutside",
        &long,
    ];
    let before = outside_and_store(&s);
    for route in route_table().iter().filter(|r| r.path.contains("{id}")) {
        for id in ids {
            let path = concrete(route, id);
            let a = raw(&s.base, &request(route.method.as_str(), &path, Some(&bearer()), "", b"x"));
            assert_no_leak(&a, &format!("{} {}", route.method, &path[..path.len().min(120)]));
        }
    }
    for unit in ["-1", "4294967296", "0x1", "%2e%2e", "..%2F0", "0%00", "1e3", " 0", "+0", &long] {
        let path = format!("/v1/jobs/{job}/units/{unit}");
        let a = raw(&s.base, &request("PUT", &path, Some(&bearer()), "", b"garbage"));
        assert_no_leak(&a, &format!("PUT {}", &path[..path.len().min(120)]));
    }
    for lease in ["..%2F..%2Fetc%2Fpasswd", "%00", &long] {
        let path = format!("/v1/leases/{lease}/heartbeat");
        let a = raw(&s.base, &request("POST", &path, Some(&bearer()), "", b""));
        assert_no_leak(&a, &format!("POST {}", &path[..path.len().min(120)]));
    }
    assert_eq!(outside_and_store(&s), before, "a hostile id changed a file");
}

/// A finished one-unit job, to download from.
fn done_job(s: &TestServer) -> String {
    let mut spec = JobSpec { tile: 16, ..Default::default() };
    spec.settings.width = 16;
    spec.settings.height = 16;
    spec.settings.spp = 1;
    spec.settings.bins = 4;
    let job = s.submit(&spec, Some(TOKEN));
    let unit = spec.validate().expect("valid").units()[0];
    let chunk = {
        let valid = spec.validate().expect("valid");
        let hist = lux_common::render::render_unit(&valid.scene, &valid.settings, &unit).expect("render");
        let info =
            lux_common::chunk::ChunkInfo { job_id: job.clone(), unit, frame_width: 16, frame_height: 16, bins: 4 };
        lux_common::chunk::encode_chunk(&hist, &info, 4).expect("encode")
    };
    let a = s.client(Some(TOKEN)).put_bytes(&format!("/v1/jobs/{job}/units/0"), &chunk).expect("upload");
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    for _ in 0..600 {
        let a = s.client(Some(TOKEN)).get(&format!("/v1/jobs/{job}")).expect("status");
        let v: serde_json::Value = serde_json::from_slice(&a.body).expect("json");
        match v["phase"].as_str() {
            Some("done") => return job,
            Some("rendering" | "finalizing") => std::thread::sleep(Duration::from_millis(50)),
            _ => panic!("job {job}: {v}"),
        }
    }
    panic!("job {job} did not finish in 30 s");
}

/// Output names that try to leave the job's output directory, raw,
/// percent-encoded, absolute, with backslashes, NUL or a 5000-byte name,
/// and symbolic links placed in the output directory pointing outside it:
/// none reads a byte from outside, none is listed, nothing changes.
#[test]
fn output_downloads_cannot_leave_the_output_directory() {
    let s = TestServer::start("hostile-outputs", config());
    let job = done_job(&s);
    let secret = place_secret(&s);
    let out = s.data.join("jobs").join(&job).join("out");
    // The test can fail: a plain output downloads.
    let a = raw(&s.base, &request("GET", &format!("/v1/jobs/{job}/outputs/render.json"), Some(&bearer()), "", b""));
    assert_eq!(a.status, 200, "{}", a.head);
    // Links a hostile process (or a careless operator) could leave there.
    std::os::unix::fs::symlink(&secret, out.join("leak.txt")).expect("symlink");
    std::os::unix::fs::symlink("../job.json", out.join("job.json")).expect("symlink");
    std::os::unix::fs::symlink(secret.parent().expect("outside"), out.join("frames").join("outside")).expect("symlink");
    std::os::unix::fs::symlink("/", out.join("root")).expect("symlink");
    let long = "b".repeat(5000);
    let names = [
        "../job.json",
        "..%2Fjob.json",
        "%2e%2e/job.json",
        "%2e%2e%2fjob.json",
        "frames/../../job.json",
        "frames%2F..%2F..%2Fjob.json",
        "frames%5C..%5C..%5Cjob.json",
        "..%5Cjob.json",
        "%2Fetc%2Fpasswd",
        "/etc/passwd",
        "%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "render.json%00.png",
        "%00",
        "./render.json",
        ".%2Frender.json",
        "frames//frame_0000.png",
        "leak.txt",
        "job.json",
        "frames/outside/secret.txt",
        "root/etc/passwd",
        "root",
        "frames",
        &long,
    ];
    let before = outside_and_store(&s);
    for name in names {
        let path = format!("/v1/jobs/{job}/outputs/{name}");
        let a = raw(&s.base, &request("GET", &path, Some(&bearer()), "", b""));
        assert_no_leak(&a, &format!("GET {}", &path[..path.len().min(120)]));
    }
    let a = raw(&s.base, &request("GET", &format!("/v1/jobs/{job}/outputs"), Some(&bearer()), "", b""));
    assert_eq!(a.status, 200);
    let listing: serde_json::Value = serde_json::from_slice(&a.body).expect("json");
    let files: Vec<&str> = listing["files"].as_array().expect("files").iter().filter_map(|f| f.as_str()).collect();
    assert!(files.contains(&"render.json"), "{files:?}");
    for f in &files {
        assert!(
            !["leak.txt", "job.json", "root"].contains(f) && !f.contains("outside") && !f.starts_with("root/"),
            "{f} is listed"
        );
    }
    assert_eq!(outside_and_store(&s), before, "a download changed a file");
}

/// Property tests: random requests against the running server.
mod random_requests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};

    /// How a case presents the token.
    #[derive(Debug, Clone)]
    enum Auth {
        Absent,
        Right,
        Wrong(String),
    }

    #[derive(Debug, Clone)]
    struct Case {
        method: String,
        path: String,
        auth: Auth,
        headers: Vec<(String, String)>,
        body: Vec<u8>,
    }

    /// Seed of the case generator (fixed: a failure replays).
    const SEED: [u8; 32] = *b"lux-aurumque-issue-6-hostile-in.";
    const CASES: u32 = 1000;

    /// Percent-encodes every byte but unreserved ones.
    fn encode(bytes: &[u8]) -> String {
        bytes
            .iter()
            .map(|&b| {
                if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                    (b as char).to_string()
                } else {
                    format!("%{b:02X}")
                }
            })
            .collect()
    }

    fn segment(job: String) -> impl Strategy<Value = String> {
        prop_oneof![
            3 => Just(job),
            1 => Just("0".to_string()),
            1 => any::<u32>().prop_map(|n| n.to_string()),
            1 => "[0-9a-f]{16}",
            1 => prop::sample::select(vec!["..", ".", "%2e%2e", "%2e%2e%2f", "..%2F..%2Fetc%2Fpasswd", "%00", "%5C..%5C", "%2F", ""])
                .prop_map(String::from),
            2 => "[A-Za-z0-9._~-]{0,24}",
            2 => prop::collection::vec(any::<u8>(), 0..24).prop_map(|b| encode(&b)),
        ]
    }

    /// A unit index: mostly one of the job's 18 units, so that uploads
    /// reach the chunk decoder.
    fn unit_segment(job: String) -> impl Strategy<Value = String> {
        prop_oneof![3 => (0u32..18).prop_map(|u| u.to_string()), 1 => segment(job)]
    }

    /// A route's path with random parameters, and the route's method. The
    /// real job's cancel is aimed at `victim`, a second job, so that the
    /// job the other routes use stays open to uploads.
    fn routed(job: String, victim: String) -> impl Strategy<Value = (String, String)> {
        (
            prop::sample::select(route_table()),
            prop::collection::vec(segment(job.clone()), 2),
            unit_segment(job.clone()),
            prop::collection::vec(segment(job.clone()), 1..4),
        )
            .prop_map(move |(route, params, unit, rest)| {
                let id = if route.path.ends_with("/cancel") && params[0] == job { &victim } else { &params[0] };
                let path = route
                    .path
                    .replace("{*path}", &rest.join("/"))
                    .replacen("{id}", id, 1)
                    .replace("{unit}", &unit)
                    .replace("{lease}", &params[1]);
                (route.method.to_string(), path)
            })
    }

    /// A path of random plain segments, with an optional query.
    fn random_path() -> impl Strategy<Value = String> {
        let parts = prop::collection::vec(prop_oneof!["[A-Za-z0-9._~-]{0,12}", Just("v1".to_string())], 0..6);
        (parts, prop::option::of("[A-Za-z0-9=&%._-]{0,30}")).prop_map(|(parts, q)| {
            let p = format!("/{}", parts.join("/"));
            match q {
                Some(q) => format!("{p}?{q}"),
                None => p,
            }
        })
    }

    /// JSON built from the job spec's own vocabulary, so some bodies are
    /// (nearly) valid jobs and lease requests.
    fn json() -> impl Strategy<Value = serde_json::Value> {
        let keys = prop::sample::select(vec![
            "scene",
            "settings",
            "tile",
            "batch_spp",
            "camera",
            "objects",
            "width",
            "height",
            "spp",
            "bins",
            "dt_ps",
            "pulse",
            "worker",
            "shape",
            "type",
            "sphere",
            "radius",
            "seed",
            "auto_window",
        ]);
        let leaf = prop_oneof![
            Just(serde_json::Value::Null),
            any::<bool>().prop_map(serde_json::Value::from),
            any::<i64>().prop_map(serde_json::Value::from),
            (0u32..5000).prop_map(serde_json::Value::from),
            any::<f64>().prop_map(serde_json::Value::from),
            "[ -~]{0,16}".prop_map(serde_json::Value::from),
        ];
        leaf.prop_recursive(3, 24, 6, move |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(serde_json::Value::from),
                prop::collection::btree_map(keys.clone(), inner, 0..6)
                    .prop_map(|m| serde_json::Value::Object(m.into_iter().map(|(k, v)| (k.to_string(), v)).collect())),
            ]
        })
    }

    fn case(job: String, victim: String) -> impl Strategy<Value = Case> {
        let method = prop_oneof![
            3 => prop::sample::select(vec!["GET", "POST", "PUT"]).prop_map(String::from),
            1 => prop::sample::select(vec!["DELETE", "PATCH", "HEAD", "OPTIONS", "TRACE"]).prop_map(String::from),
            1 => "[A-Z]{1,10}",
        ];
        // Mostly a route with its own method (to reach the handlers), often
        // an upload to the real job (to reach the chunk decoder), else any
        // method on a route's path or on a random path.
        let upload_job = job.clone();
        let upload = unit_segment(job.clone())
            .prop_map(move |u| ("PUT".to_string(), format!("/v1/jobs/{upload_job}/units/{u}")));
        let target = prop_oneof![
            6 => routed(job.clone(), victim.clone()),
            2 => upload,
            2 => (method.clone(), routed(job, victim).prop_map(|(_, p)| p)),
            1 => (method, random_path()),
        ];
        let auth = prop_oneof![
            1 => Just(Auth::Absent),
            4 => Just(Auth::Right),
            1 => "[ -~]{0,40}".prop_map(Auth::Wrong),
        ];
        let header = ("[A-Za-z][A-Za-z0-9-]{0,15}", "[!-~][ -~]{0,40}").prop_filter("framing headers", |(n, _)| {
            !["content-length", "transfer-encoding", "connection", "host", "expect", "authorization", "upgrade"]
                .contains(&n.to_ascii_lowercase().as_str())
        });
        let content_type = prop::option::weighted(
            0.8,
            prop_oneof![
                4 => Just("application/json".to_string()),
                1 => Just("application/octet-stream".to_string()),
                1 => "[ -~]{1,30}",
            ],
        );
        let body = prop_oneof![
            1 => Just(Vec::new()),
            2 => prop::collection::vec(any::<u8>(), 0..2048),
            3 => json().prop_map(|v| serde_json::to_vec(&v).expect("json")),
            1 => Just(b"{}".to_vec()),
        ];
        (target, auth, prop::collection::vec(header, 0..4), content_type, body).prop_map(
            |((method, path), auth, mut headers, content_type, body)| {
                if let Some(ct) = content_type {
                    headers.push(("Content-Type".into(), ct));
                }
                Case { method, path, auth, headers, body }
            },
        )
    }

    fn send(s: &TestServer, c: &Case) -> Raw {
        let auth = match &c.auth {
            Auth::Absent => None,
            Auth::Right => Some(bearer()),
            Auth::Wrong(w) => Some(format!("Bearer {w}")),
        };
        let extra: String = c.headers.iter().map(|(n, v)| format!("{n}: {v}\r\n")).collect();
        raw(&s.base, &request(&c.method, &c.path, auth.as_deref(), &extra, &c.body))
    }

    /// Files added, changed or removed between two snapshots.
    fn changes(before: &[(String, Vec<u8>)], after: &[(String, Vec<u8>)]) -> Vec<String> {
        let a: std::collections::BTreeMap<_, _> = before.iter().cloned().collect();
        let b: std::collections::BTreeMap<_, _> = after.iter().cloned().collect();
        let mut out: Vec<String> = a.keys().chain(b.keys()).filter(|k| a.get(*k) != b.get(*k)).cloned().collect();
        out.sort();
        out.dedup();
        out
    }

    /// The changes a request may make: an authenticated create (201) adds
    /// its job's record; an authenticated cancel (200) adds its marker.
    fn allowed(c: &Case, a: &Raw, victim: &str) -> Vec<String> {
        let route = c.path.split('?').next().unwrap_or("");
        if !matches!(c.auth, Auth::Right) || c.method != "POST" {
            return Vec::new();
        }
        if route == "/v1/jobs" && a.status == 201 {
            let v: serde_json::Value = serde_json::from_slice(&a.body).unwrap_or_default();
            return vec![format!("data/jobs/{}/job.json", v["id"].as_str().unwrap_or("?"))];
        }
        if route == format!("/v1/jobs/{victim}/cancel") && a.status == 200 {
            return vec![format!("data/jobs/{victim}/cancelled")];
        }
        Vec::new()
    }

    /// 1000 random requests (fixed seed): every one gets a well-formed
    /// response, none a 5xx, /healthz answers after each, and the files
    /// change only as an authenticated create or cancel says they may.
    #[test]
    fn random_requests_never_crash_the_server_or_change_the_store() {
        let s = TestServer::start("hostile-proptest", config());
        let (job, _) = s.small_job(Some(TOKEN));
        place_secret(&s);
        let config = Config { cases: CASES, failure_persistence: None, max_shrink_iters: 200, ..Config::default() };
        let mut runner = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &SEED));
        let counts = std::cell::RefCell::new(std::collections::BTreeMap::<u16, u32>::new());
        let victim = {
            let mut spec = JobSpec { tile: 16, batch_spp: Some(2), ..Default::default() };
            (spec.settings.width, spec.settings.height, spec.settings.spp, spec.settings.bins) = (48, 36, 4, 20);
            spec.settings.seed = 2;
            let a = s.client(Some(TOKEN)).post_json("/v1/jobs", &spec).expect("submit");
            assert_eq!(a.status, 201);
            serde_json::from_slice::<serde_json::Value>(&a.body).expect("json")["id"].as_str().expect("id").to_string()
        };
        let decoded = std::cell::Cell::new(0u32);
        let result = runner.run(&case(job.clone(), victim.clone()), |c| {
            let before = outside_and_store(&s);
            let a = send(&s, &c);
            prop_assert!(
                a.status < 500,
                "{} {} answered {}: {}",
                c.method,
                c.path,
                a.status,
                String::from_utf8_lossy(&a.body)
            );
            let changed = changes(&before, &outside_and_store(&s));
            let may = allowed(&c, &a, &victim);
            prop_assert!(
                changed.iter().all(|f| may.contains(f)),
                "{} {} ({}) changed {changed:?}",
                c.method,
                c.path,
                a.status
            );
            let health = raw(&s.base, &request("GET", "/healthz", None, "", b""));
            if health.status != 200 {
                return Err(TestCaseError::fail(format!("/healthz answered {} after {c:?}", health.status)));
            }
            *counts.borrow_mut().entry(a.status).or_default() += 1;
            if c.method == "PUT" && c.path.starts_with(&format!("/v1/jobs/{job}/units/")) && a.status == 422 {
                decoded.set(decoded.get() + 1); // a body the chunk decoder refused
            }
            Ok(())
        });
        let counts = counts.into_inner();
        eprintln!("random requests: statuses {counts:?}, {} uploads refused by the chunk decoder", decoded.get());
        if let Err(e) = result {
            panic!("{e}");
        }
        // The generator reaches past the token check and into the handlers.
        let reached: u32 = counts.iter().filter(|(s, _)| ![401u16, 404, 405].contains(s)).map(|(_, n)| n).sum();
        assert!(reached >= CASES / 10, "only {reached} of {CASES} requests got past routing and auth: {counts:?}");
        assert!(decoded.get() >= 50, "only {} uploads reached the chunk decoder", decoded.get());
    }
}
