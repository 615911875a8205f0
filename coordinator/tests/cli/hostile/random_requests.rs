//! Random requests (proptest, fixed seed) against a server with a real job: every answer well formed, no 5xx, nothing changed.

use super::traversal::{outside_and_store, place_secret};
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

/// Whether a route changes a job's state (cancel, restart, priority, delete).
fn changes_a_job(route: &RouteInfo) -> bool {
    ["/cancel", "/restart", "/priority"].iter().any(|end| route.path.ends_with(end))
        || route.method.as_str() == "DELETE"
}

/// A route's path with random parameters, and the route's method. The
/// real job's cancel, restart, priority and delete are aimed at `victim`,
/// a second job, so that the job the other routes use stays open to uploads.
fn routed(job: String, victim: String) -> impl Strategy<Value = (String, String)> {
    (
        prop::sample::select(route_table()),
        prop::collection::vec(segment(job.clone()), 2),
        unit_segment(job.clone()),
        prop::collection::vec(segment(job.clone()), 1..4),
    )
        .prop_map(move |(route, params, unit, rest)| {
            let id = if changes_a_job(&route) && params[0] == job { &victim } else { &params[0] };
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
    let upload =
        unit_segment(job.clone()).prop_map(move |u| ("PUT".to_string(), format!("/v1/jobs/{upload_job}/units/{u}")));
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
/// its job's record; an authenticated cancel (200) adds its marker, a
/// restart removes it, a priority rewrites the record, and a delete removes
/// every file of the job (a path ending in `/` allows everything under it).
fn allowed(c: &Case, a: &Raw, victim: &str) -> Vec<String> {
    let route = c.path.split('?').next().unwrap_or("");
    if !matches!(c.auth, Auth::Right) || a.status != 200 && a.status != 201 {
        return Vec::new();
    }
    if c.method == "DELETE" && route == format!("/v1/jobs/{victim}") {
        return vec![format!("data/jobs/{victim}/")];
    }
    if c.method != "POST" {
        return Vec::new();
    }
    if route == format!("/v1/jobs/{victim}/restart") {
        return vec![format!("data/jobs/{victim}/cancelled")];
    }
    if route == format!("/v1/jobs/{victim}/priority") {
        return vec![format!("data/jobs/{victim}/job.json")];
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
            changed.iter().all(|f| may.iter().any(|m| f == m || m.ends_with('/') && f.starts_with(m.as_str()))),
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
