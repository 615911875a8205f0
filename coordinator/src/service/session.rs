//! Dashboard sessions: the login that turns the bearer token into a cookie, the CSRF token of each session, and the same-origin check.
//!
//! A browser never holds the token in a URL or in script: `POST /login`
//! checks it once and sets a random session id in an HttpOnly,
//! SameSite=Strict cookie. A cookie-authenticated request that changes
//! state must also carry the session's CSRF token in [`CSRF_HEADER`]
//! (pages hold it in a `<meta>` tag) and must not come from another origin.
//! Bearer-token requests (the CLI, workers) are not affected.

use axum::http::{HeaderMap, Method, header};
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The session cookie's name.
pub const SESSION_COOKIE: &str = "lux_session";
/// The header a cookie-authenticated state-changing request carries its CSRF token in.
pub const CSRF_HEADER: &str = "x-csrf-token";
/// How long a session lives after login.
pub const SESSION_TTL: Duration = Duration::from_secs(12 * 3600);
/// Sessions kept at most; the oldest goes when a login would pass this.
pub const MAX_SESSIONS: usize = 1024;

#[derive(Debug, Clone)]
struct Session {
    csrf: String,
    created: Instant,
}

/// The live sessions, by the SHA-256 of their id (a memory dump holds no usable cookie).
#[derive(Debug, Default)]
pub struct Sessions {
    by_id_hash: Mutex<HashMap<[u8; 32], Session>>,
}

/// A new session: the cookie's value and its CSRF token.
#[derive(Debug, Clone)]
pub struct NewSession {
    pub id: String,
    pub csrf: String,
}

/// 32 random bytes as hex, from the kernel's generator.
fn random_hex() -> std::io::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

fn hash(id: &str) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    Sha256::digest(id.as_bytes()).into()
}

impl Sessions {
    /// Starts a session.
    pub fn create(&self, now: Instant) -> std::io::Result<NewSession> {
        let session = NewSession { id: random_hex()?, csrf: random_hex()? };
        let mut map = self.by_id_hash.lock().expect("lock");
        map.retain(|_, s| now.saturating_duration_since(s.created) < SESSION_TTL);
        if map.len() >= MAX_SESSIONS {
            if let Some(oldest) = map.iter().min_by_key(|(_, s)| s.created).map(|(k, _)| *k) {
                map.remove(&oldest);
            }
        }
        map.insert(hash(&session.id), Session { csrf: session.csrf.clone(), created: now });
        Ok(session)
    }

    /// The CSRF token of the live session `id`, if it is one.
    pub fn csrf_of(&self, id: &str, now: Instant) -> Option<String> {
        let map = self.by_id_hash.lock().expect("lock");
        map.get(&hash(id)).filter(|s| now.saturating_duration_since(s.created) < SESSION_TTL).map(|s| s.csrf.clone())
    }

    /// Ends session `id` (nothing happens for an unknown one).
    pub fn remove(&self, id: &str) {
        self.by_id_hash.lock().expect("lock").remove(&hash(id));
    }
}

/// The session id in the request's `Cookie` headers, if any.
pub fn session_cookie(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(name, _)| *name == SESSION_COOKIE)
        .map(|(_, value)| value.to_string())
}

/// The `Set-Cookie` value of a new session. No `Secure`: the service speaks
/// plain HTTP (put a TLS proxy in front off a trusted network).
pub fn set_cookie(id: &str) -> String {
    format!("{SESSION_COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/; Max-Age={}", SESSION_TTL.as_secs())
}

/// The `Set-Cookie` value that ends the session in the browser.
pub fn clear_cookie() -> String {
    format!("{SESSION_COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0")
}

/// Whether the method changes state (anything but GET, HEAD, OPTIONS).
pub fn is_unsafe(method: &Method) -> bool {
    !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// Whether a browser says the request came from another origin: an
/// `Origin` header (sent on every cross-site POST) whose host differs from
/// `Host`. No `Origin` (curl, the CLI, workers) passes.
pub fn cross_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else { return false };
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
    let origin_host = origin.split_once("://").map_or("", |(_, rest)| rest);
    origin == "null" || !origin_host.eq_ignore_ascii_case(host)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn sessions_expire_and_end() {
        let s = Sessions::default();
        let t0 = Instant::now();
        let a = s.create(t0).expect("urandom");
        assert_eq!(a.id.len(), 64);
        assert_eq!(s.csrf_of(&a.id, t0).as_deref(), Some(a.csrf.as_str()));
        assert!(s.csrf_of("not-a-session", t0).is_none());
        assert!(s.csrf_of(&a.id, t0 + SESSION_TTL).is_none());
        s.remove(&a.id);
        assert!(s.csrf_of(&a.id, t0).is_none());
    }

    #[test]
    fn cookie_and_origin_parsing() {
        let mut h = HeaderMap::new();
        h.insert(header::COOKIE, HeaderValue::from_static("a=1; lux_session=abc; b=2"));
        assert_eq!(session_cookie(&h).as_deref(), Some("abc"));
        h.insert(header::HOST, HeaderValue::from_static("farm:7070"));
        assert!(!cross_origin(&h));
        h.insert(header::ORIGIN, HeaderValue::from_static("http://farm:7070"));
        assert!(!cross_origin(&h));
        h.insert(header::ORIGIN, HeaderValue::from_static("http://evil.example"));
        assert!(cross_origin(&h));
        h.insert(header::ORIGIN, HeaderValue::from_static("null"));
        assert!(cross_origin(&h));
    }
}
