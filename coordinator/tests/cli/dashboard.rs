//! The dashboard's login, session cookie and CSRF rules, over raw HTTP, and
//! the live views it draws (a bin's preview, the energy curve, the workers).

use crate::cluster::snapshot_dir;
use crate::http::{TestServer, chunk_for};
use lux_api::wire::{LeaseRequest, LiveEnergy, WorkerView};
use lux_coordinator::service::{PageAccess, ServerConfig, page_table};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

const TOKEN: &str = "dashboard-secret";

fn config() -> ServerConfig {
    ServerConfig { token: Some(TOKEN.into()), ..ServerConfig::default() }
}

/// One answer: status, head (lower-cased names) and body.
struct Raw {
    status: u16,
    head: String,
    body: String,
}

impl Raw {
    fn header(&self, name: &str) -> Option<&str> {
        self.head.lines().find_map(|l| {
            let (n, v) = l.split_once(':')?;
            n.eq_ignore_ascii_case(name).then(|| v.trim())
        })
    }
}

/// Sends one request (`headers` are whole lines) and reads the answer to the end.
fn send(base: &str, method: &str, path: &str, headers: &[String], body: &str) -> Raw {
    let addr = base.trim_start_matches("http://");
    let mut stream = TcpStream::connect(addr).expect("connect");
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    let mut request = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for h in headers {
        request.push_str(h);
        request.push_str("\r\n");
    }
    request.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    stream.write_all(request.as_bytes()).expect("send");
    let mut bytes = Vec::new();
    let _ = stream.read_to_end(&mut bytes);
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    Raw { status, head: head.to_string(), body: body.to_string() }
}

fn form(token: &str) -> (Vec<String>, String) {
    (vec!["Content-Type: application/x-www-form-urlencoded".into()], format!("token={token}"))
}

/// Logs in through the form; returns the cookie header line and the page's CSRF token.
fn log_in(s: &TestServer) -> (String, String) {
    let (headers, body) = form(TOKEN);
    let a = send(&s.base, "POST", "/login", &headers, &body);
    assert_eq!(a.status, 303, "{}", a.head);
    let set = a.header("set-cookie").expect("a session cookie");
    let cookie = format!("Cookie: {}", set.split(';').next().expect("name=value"));
    let page = send(&s.base, "GET", "/", std::slice::from_ref(&cookie), "");
    assert_eq!(page.status, 200, "{}", page.head);
    let csrf = page
        .body
        .split("name=\"csrf-token\" content=\"")
        .nth(1)
        .and_then(|rest| rest.split('"').next())
        .expect("a CSRF meta tag")
        .to_string();
    assert_eq!(csrf.len(), 64, "CSRF token {csrf:?}");
    (cookie, csrf)
}

/// Without a session every `Session` page redirects to the login form,
/// the API answers 401, and only the form and the assets are open. The
/// pages come from the router's own table, so a new page is covered.
#[test]
fn pages_without_a_session_redirect_to_login() {
    let s = TestServer::start("dash-redirect", config());
    let pages = page_table();
    assert!(pages.iter().any(|p| p.path == "/" && p.access == PageAccess::Session), "{pages:?}");
    for p in &pages {
        let path = p.path.replace("{id}", "0123456789abcdef");
        let a = send(&s.base, p.method.as_str(), &path, &[], "");
        match p.access {
            PageAccess::Session if p.method == "GET" => {
                assert_eq!((a.status, a.header("location")), (303, Some("/login")), "{} {path}", p.method)
            }
            // A state-changing page without a session is not performed either.
            PageAccess::Session => assert_eq!(a.status, 303, "{} {path}: {}", p.method, a.head),
            PageAccess::Open => assert!(a.status == 200 || p.method == "POST", "{} {path}: {}", p.method, a.head),
        }
        assert!(a.header("set-cookie").is_none(), "{} {path} set a cookie", p.method);
    }
    assert_eq!(send(&s.base, "GET", "/v1/jobs", &[], "").status, 401);
    assert!(send(&s.base, "GET", "/dashboard/app.js", &[], "").body.contains("X-CSRF-Token"));
}

/// A wrong token gets the form again with the reason, a 401 and no cookie.
#[test]
fn wrong_token_gets_the_form_again_and_no_cookie() {
    let s = TestServer::start("dash-wrong", config());
    for token in ["wrong", "", "dashboard-secre", "dashboard-secret2"] {
        let (headers, body) = form(token);
        let a = send(&s.base, "POST", "/login", &headers, &body);
        assert_eq!(a.status, 401, "{token:?}: {}", a.head);
        assert!(a.body.contains("wrong token") && a.body.contains("<form"), "{token:?}: {}", a.body);
        assert!(a.header("set-cookie").is_none(), "{token:?} set a cookie");
    }
    let a = send(&s.base, "POST", "/login", &["Content-Type: application/x-www-form-urlencoded".into()], "pass=x");
    assert_eq!(a.status, 400, "{}", a.head);
    assert!(a.header("set-cookie").is_none());
}

/// The right token sets a random session cookie that scripts cannot read
/// (HttpOnly), that no other site's request carries (SameSite=Strict), for
/// the whole service (Path=/); with it the pages and the API answer.
#[test]
fn login_sets_an_httponly_strict_session_cookie() {
    let s = TestServer::start("dash-login", config());
    let (headers, body) = form(TOKEN);
    let a = send(&s.base, "POST", "/login", &headers, &body);
    assert_eq!((a.status, a.header("location")), (303, Some("/")), "{}", a.head);
    let cookie = a.header("set-cookie").expect("cookie");
    for flag in ["HttpOnly", "SameSite=Strict", "Path=/"] {
        assert!(cookie.split("; ").any(|f| f == flag), "{flag} missing from {cookie}");
    }
    assert!(!cookie.contains(TOKEN), "the cookie holds the token: {cookie}");
    let (cookie, _) = log_in(&s);
    assert_eq!(send(&s.base, "GET", "/v1/jobs", std::slice::from_ref(&cookie), "").status, 200);
    assert_eq!(send(&s.base, "GET", "/jobs/0123456789abcdef", std::slice::from_ref(&cookie), "").status, 200);
    // A made-up session is no session.
    let forged = "Cookie: lux_session=00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff".to_string();
    assert_eq!(send(&s.base, "GET", "/v1/jobs", &[forged], "").status, 401);
}

/// A cookie-authenticated cancel without the CSRF token, with a wrong one,
/// or from another origin is 403 and the job is untouched; with the token
/// it is cancelled. Bearer requests need neither.
#[test]
fn cookie_requests_that_change_state_need_the_csrf_token() {
    let s = TestServer::start("dash-csrf", config());
    let (job, _) = s.small_job(Some(TOKEN));
    let (cookie, csrf) = log_in(&s);
    let before = snapshot_dir(&s.data);
    let cancel = format!("/v1/jobs/{job}/cancel");
    let attempts: [Vec<String>; 4] = [
        vec![cookie.clone()],
        vec![cookie.clone(), "X-CSRF-Token: 0000".into()],
        vec![cookie.clone(), format!("X-CSRF-Token: {}", "a".repeat(64))],
        vec![cookie.clone(), format!("X-CSRF-Token: {csrf}"), "Origin: http://evil.example".into()],
    ];
    for headers in &attempts {
        let a = send(&s.base, "POST", &cancel, headers, "");
        assert_eq!(a.status, 403, "{headers:?}: {}", a.head);
        let a = send(&s.base, "DELETE", &format!("/v1/jobs/{job}"), headers, "");
        assert_eq!(a.status, 403, "{headers:?}: {}", a.head);
    }
    assert_eq!(snapshot_dir(&s.data), before, "a refused request changed the store");
    assert_eq!(s.client(Some(TOKEN)).job(&job).expect("status").phase, lux_api::wire::Phase::Rendering);
    let a = send(&s.base, "POST", &cancel, &[cookie, format!("X-CSRF-Token: {csrf}")], "");
    assert_eq!(a.status, 200, "{}", a.body);
    assert_eq!(s.client(Some(TOKEN)).job(&job).expect("status").phase, lux_api::wire::Phase::Cancelled);
}

/// The token is never taken from a URL: not by the API, the pages or the login.
#[test]
fn a_token_in_the_query_string_is_not_accepted() {
    let s = TestServer::start("dash-query", config());
    assert_eq!(send(&s.base, "GET", &format!("/v1/jobs?token={TOKEN}"), &[], "").status, 401);
    assert_eq!(send(&s.base, "GET", &format!("/v1/jobs?access_token={TOKEN}"), &[], "").status, 401);
    assert_eq!(send(&s.base, "GET", &format!("/?token={TOKEN}"), &[], "").status, 303);
    let a = send(&s.base, "POST", &format!("/login?token={TOKEN}"), &[], "");
    assert_ne!(a.status, 303, "{}", a.head);
    assert!(a.header("set-cookie").is_none(), "a query-string token logged in");
}

/// Logout needs the CSRF token, ends the session and clears the cookie.
#[test]
fn logout_ends_the_session() {
    let s = TestServer::start("dash-logout", config());
    let (cookie, csrf) = log_in(&s);
    assert_eq!(send(&s.base, "POST", "/logout", std::slice::from_ref(&cookie), "").status, 403);
    assert_eq!(send(&s.base, "GET", "/v1/jobs", std::slice::from_ref(&cookie), "").status, 200);
    let a = send(&s.base, "POST", "/logout", &[cookie.clone(), format!("X-CSRF-Token: {csrf}")], "");
    assert_eq!((a.status, a.header("location")), (303, Some("/login")), "{}", a.head);
    assert!(a.header("set-cookie").is_some_and(|c| c.contains("Max-Age=0")), "{}", a.head);
    assert_eq!(send(&s.base, "GET", "/v1/jobs", &[cookie], "").status, 401);
}

/// With no token (loopback) the pages open without a login, and a browser's
/// state-changing request from another origin is still refused.
#[test]
fn tokenless_service_opens_pages_and_refuses_cross_origin_changes() {
    let s = TestServer::start("dash-open", ServerConfig::default());
    let (job, _) = s.small_job(None);
    assert_eq!(send(&s.base, "GET", "/", &[], "").status, 200);
    assert_eq!(send(&s.base, "GET", "/login", &[], "").status, 303);
    let a = send(&s.base, "POST", &format!("/v1/jobs/{job}/cancel"), &["Origin: http://evil.example".into()], "");
    assert_eq!(a.status, 403, "{}", a.head);
    let origin = format!("Origin: {}", s.base);
    assert_eq!(send(&s.base, "POST", &format!("/v1/jobs/{job}/cancel"), &[origin], "").status, 200);
}

/// The live energy curve of a complete job is the finalised one (same
/// luminance per voxel, summed in another order: 1e-9 relative), the bin
/// preview of its brightest bin is lit and one of an empty bin black, and
/// a bin outside the job is 404.
#[test]
fn live_energy_matches_the_final_curve_and_bin_previews_show_it() {
    let s = TestServer::start("dash-live", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    let client = s.client(None);
    let valid = spec.validate().expect("valid");
    let empty: LiveEnergy = client.get(&format!("/v1/jobs/{job}/energy")).expect("send").json().expect("json");
    assert_eq!((empty.brightest_bin, empty.energy.len()), (None, 20));
    assert_eq!(client.get(&format!("/v1/jobs/{job}/preview.png?bin=3")).expect("send").status, 409);
    for unit in valid.units() {
        let chunk = chunk_for(&spec, &job, unit, 20);
        let a = client.put_bytes(&format!("/v1/jobs/{job}/units/{}", unit.index), &chunk).expect("send");
        assert_eq!(a.status, 200);
    }
    crate::support::wait_http_done(&client, &job, Duration::from_secs(60));
    let live: LiveEnergy = client.get(&format!("/v1/jobs/{job}/energy")).expect("send").json().expect("json");
    let record: serde_json::Value =
        serde_json::from_slice(&client.download(&job, "render.json").expect("render.json")).expect("json");
    let fin: Vec<f64> = serde_json::from_value(record["energy_curve"].clone()).expect("energy_curve");
    assert_eq!(live.energy.len(), fin.len());
    for (b, (l, f)) in live.energy.iter().zip(&fin).enumerate() {
        assert!((l - f).abs() <= 1e-9 * f.abs().max(1e-300), "bin {b}: live {l} vs final {f}");
    }
    assert_eq!((live.dt_ps, live.units_done, live.units_total), (200.0, valid.units().len(), valid.units().len()));
    let lit = live.brightest_bin.expect("a brightest bin");
    let png = |bin: u32| {
        let a = client.get(&format!("/v1/jobs/{job}/preview.png?bin={bin}")).expect("send");
        assert_eq!(a.status, 200, "bin {bin}");
        image::load_from_memory(&a.body).expect("a PNG").to_rgb8()
    };
    let image = png(lit);
    assert_eq!(image.dimensions(), (48, 36));
    assert!(image.pixels().any(|p| p.0.iter().any(|&c| c > 0)), "the brightest bin {lit} is black");
    if let Some(dark) = fin.iter().position(|&e| e == 0.0) {
        assert!(png(dark as u32).pixels().all(|p| p.0 == [0, 0, 0]), "the empty bin {dark} is lit");
    }
    let small = client.get(&format!("/v1/jobs/{job}/preview.png?bin={lit}&max_width=24")).expect("send");
    assert_eq!(image::load_from_memory(&small.body).expect("PNG").to_rgb8().dimensions(), (24, 18));
    assert_eq!(client.get(&format!("/v1/jobs/{job}/preview.png?bin=20")).expect("send").status, 404);
}

/// A lease shows in the workers view under its worker's name with a
/// heartbeat age within the lease's ttl.
#[test]
fn workers_view_lists_leases_by_worker() {
    let s = TestServer::start("dash-workers", ServerConfig::default());
    let (job, _) = s.small_job(None);
    let client = s.client(None);
    let none: Vec<WorkerView> = client.get("/v1/workers").expect("send").json().expect("json");
    assert!(none.is_empty(), "{none:?}");
    let request = LeaseRequest { worker: "render-07".into(), memory_bytes: None, threads: None };
    let grant = client.lease(&request).expect("lease").expect("a unit");
    let workers: Vec<WorkerView> = client.get("/v1/workers").expect("send").json().expect("json");
    assert_eq!(workers.len(), 1, "{workers:?}");
    assert_eq!(workers[0].worker, "render-07");
    let lease = &workers[0].leases[0];
    assert_eq!((lease.job.as_str(), lease.lease.as_str()), (job.as_str(), grant.lease_id.as_str()));
    let ttl = ServerConfig::default().lease_ttl.as_secs_f64();
    assert!(lease.heartbeat_age_s >= 0.0 && lease.heartbeat_age_s <= ttl, "{lease:?}");
    assert!((lease.heartbeat_age_s + lease.expires_in_s - ttl).abs() < 1e-3, "{lease:?}");
}
