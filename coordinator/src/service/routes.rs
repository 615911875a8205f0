//! The route tables (auth by construction: every API route but `/healthz` sits behind the token, every dashboard page but the login and its assets behind a session), body limits and the OpenAPI document.

use super::session::{CSRF_HEADER, cross_origin, is_unsafe, session_cookie};
use super::{AppState, ServerConfig, assets, dashboard, jobs, leases, metrics, outputs, uploads, workers};
use crate::service::error::ApiError;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::handler::Handler;
use axum::http::{Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodFilter, MethodRouter, on};

/// The OpenAPI document of this API (kept in the repository, served as is).
pub const OPENAPI: &str = include_str!("../../openapi.json");

/// The header a worker names itself with on uploads (its lease request's `worker`).
pub const WORKER_HEADER: &str = "x-lux-worker";

/// One route of the API, as [`route_table`] lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouteInfo {
    pub method: Method,
    /// The path as axum matches it (`{id}` a segment, `{*path}` the rest).
    pub path: &'static str,
    /// Served without the bearer token (only `/healthz`).
    pub public: bool,
}

struct Route {
    info: RouteInfo,
    handler: MethodRouter<AppState>,
}

fn at<H, T>(method: Method, path: &'static str, handler: H) -> Route
where
    H: Handler<T, AppState>,
    T: 'static,
{
    let filter = MethodFilter::try_from(method.clone()).expect("a standard method");
    Route { info: RouteInfo { method, path, public: false }, handler: on(filter, handler) }
}

/// Marks a route as served without the token.
fn public(mut route: Route) -> Route {
    route.info.public = true;
    route
}

/// The one list of routes: [`router`] serves exactly these, and every one
/// that is not `public` sits behind the token check. Tests enumerate it
/// (and compare it with `openapi.json`), so a new route cannot skip auth.
fn routes() -> Vec<Route> {
    vec![
        public(at(Method::GET, "/healthz", healthz)),
        at(Method::GET, "/metrics", metrics::metrics),
        at(Method::GET, "/v1/openapi.json", openapi),
        at(Method::POST, "/v1/jobs", jobs::create),
        at(Method::GET, "/v1/jobs", jobs::list),
        at(Method::GET, "/v1/jobs/{id}", jobs::status),
        at(Method::GET, "/v1/jobs/{id}/spec", jobs::spec),
        at(Method::POST, "/v1/jobs/{id}/cancel", jobs::cancel),
        at(Method::POST, "/v1/jobs/{id}/restart", jobs::restart),
        at(Method::POST, "/v1/jobs/{id}/priority", jobs::priority),
        at(Method::DELETE, "/v1/jobs/{id}", jobs::delete),
        at(Method::GET, "/v1/jobs/{id}/preview.png", jobs::preview),
        at(Method::GET, "/v1/jobs/{id}/energy", jobs::energy),
        at(Method::GET, "/v1/workers", workers::list),
        at(Method::GET, "/v1/jobs/{id}/outputs", outputs::list),
        at(Method::GET, "/v1/jobs/{id}/outputs/{*path}", outputs::get),
        at(Method::PUT, "/v1/jobs/{id}/units/{unit}", uploads::upload),
        at(Method::PUT, "/v1/assets/{sha256}", assets::put),
        at(Method::GET, "/v1/assets/{sha256}", assets::get),
        at(Method::POST, "/v1/leases", leases::acquire),
        at(Method::POST, "/v1/leases/{lease}/heartbeat", leases::heartbeat),
        at(Method::POST, "/v1/leases/{lease}/fail", leases::fail),
    ]
}

/// Every API route the router serves (the dashboard's are [`page_table`]).
pub fn route_table() -> Vec<RouteInfo> {
    routes().into_iter().map(|r| r.info).collect()
}

/// Who may load a dashboard page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PageAccess {
    /// Anyone: the login form and the static assets (they hold no data).
    Open,
    /// A logged-in browser (any browser when the service has no token);
    /// others are sent to `/login`. A state-changing one also needs the CSRF token.
    Session,
}

/// One dashboard route (HTML for people, not part of the `/v1` API or its document).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PageInfo {
    pub method: Method,
    pub path: &'static str,
    pub access: PageAccess,
}

struct Page {
    info: PageInfo,
    handler: MethodRouter<AppState>,
}

fn page<H, T>(method: Method, path: &'static str, access: PageAccess, handler: H) -> Page
where
    H: Handler<T, AppState>,
    T: 'static,
{
    let filter = MethodFilter::try_from(method.clone()).expect("a standard method");
    Page { info: PageInfo { method, path, access }, handler: on(filter, handler) }
}

/// The one list of dashboard routes; every `Session` one sits behind [`require_session`].
fn pages() -> Vec<Page> {
    use PageAccess::{Open, Session};
    vec![
        page(Method::GET, "/", Session, dashboard::index),
        page(Method::GET, "/jobs/{id}", Session, dashboard::job_page),
        page(Method::POST, "/logout", Session, dashboard::logout),
        page(Method::GET, "/login", Open, dashboard::login_form),
        page(Method::POST, "/login", Open, dashboard::login),
        page(Method::GET, "/dashboard/app.js", Open, dashboard::script),
        page(Method::GET, "/dashboard/style.css", Open, dashboard::style),
    ]
}

/// Every dashboard route the router serves.
pub fn page_table() -> Vec<PageInfo> {
    pages().into_iter().map(|p| p.info).collect()
}

/// Builds the router.
pub fn router(state: AppState, config: &ServerConfig) -> Router {
    let (mut public, mut api) = (Router::new(), Router::new());
    for Route { info, handler } in routes() {
        if info.public {
            public = public.route(info.path, handler);
        } else {
            api = api.route(info.path, handler);
        }
    }
    let api = api.route_layer(middleware::from_fn_with_state(state.clone(), require_token));
    let (mut open, mut session) = (Router::new(), Router::new());
    for Page { info, handler } in pages() {
        match info.access {
            PageAccess::Open => open = open.route(info.path, handler),
            PageAccess::Session => session = session.route(info.path, handler),
        }
    }
    let session = session.route_layer(middleware::from_fn_with_state(state.clone(), require_session));
    let max_body = config.max_body_bytes;
    public
        .merge(api)
        .merge(open)
        .merge(session)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(middleware::from_fn(move |request: Request, next: Next| refuse_oversized(max_body, request, next)))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, config.request_timeout))
        .with_state(state)
}

/// Whether the presented token is the configured one, in time that depends
/// on neither where they differ nor the presented length: both are hashed to
/// 32 bytes, and every byte of the digests is compared.
pub(super) fn token_matches(presented: &[u8], token: &[u8]) -> bool {
    use sha2::{Digest, Sha256};
    constant_time_eq(&Sha256::digest(presented), &Sha256::digest(token))
}

/// Equal-length byte strings compared without an early exit: every byte is
/// looked at whatever the first difference.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The bearer token, or a dashboard session (whose state-changing requests
/// carry its CSRF token); with no token configured, anyone. A browser's
/// state-changing request from another origin is refused in every case.
async fn require_token(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let headers = request.headers();
    let unsafe_method = is_unsafe(request.method());
    if unsafe_method && cross_origin(headers) {
        return ApiError::Forbidden("a state-changing request from another origin".into()).into_response();
    }
    if let Some(token) = &state.token {
        let presented =
            headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(|v| v.strip_prefix("Bearer "));
        // A missing header is compared too, so it takes the time a wrong token does.
        let matches = token_matches(presented.unwrap_or("").as_bytes(), token.as_bytes());
        if presented.is_some() && !matches {
            return ApiError::Unauthorized.into_response();
        }
        if presented.is_none() {
            let csrf = session_cookie(headers).and_then(|id| state.sessions.csrf_of(&id, std::time::Instant::now()));
            let Some(csrf) = csrf else { return ApiError::Unauthorized.into_response() };
            if unsafe_method && !csrf_presented(headers, &csrf) {
                return ApiError::Forbidden(format!("missing or wrong {CSRF_HEADER} header for this session"))
                    .into_response();
            }
        }
    }
    next.run(request).await
}

fn csrf_presented(headers: &axum::http::HeaderMap, csrf: &str) -> bool {
    headers.get(CSRF_HEADER).and_then(|v| v.to_str().ok()).is_some_and(|v| token_matches(v.as_bytes(), csrf.as_bytes()))
}

/// The session of a dashboard page, for its CSRF `<meta>` tag (empty when the service has no token).
#[derive(Debug, Clone)]
pub struct PageSession {
    pub csrf: String,
    /// The session cookie's value (logout ends it).
    pub id: Option<String>,
}

/// Dashboard pages: a live session or a redirect to `/login`; a
/// state-changing page request also needs its CSRF token and the same origin.
async fn require_session(State(state): State<AppState>, mut request: Request, next: Next) -> Response {
    let headers = request.headers();
    let unsafe_method = is_unsafe(request.method());
    if unsafe_method && cross_origin(headers) {
        return ApiError::Forbidden("a state-changing request from another origin".into()).into_response();
    }
    let session = if state.token.is_none() {
        PageSession { csrf: String::new(), id: None }
    } else {
        let id = session_cookie(headers);
        match id.as_deref().and_then(|id| state.sessions.csrf_of(id, std::time::Instant::now())) {
            Some(csrf) => {
                if unsafe_method && !csrf_presented(headers, &csrf) {
                    return ApiError::Forbidden(format!("missing or wrong {CSRF_HEADER} header for this session"))
                        .into_response();
                }
                PageSession { csrf, id }
            }
            None => return axum::response::Redirect::to("/login").into_response(),
        }
    };
    request.extensions_mut().insert(session);
    next.run(request).await
}

/// Answers 413 from the Content-Length alone, before reading the body (a
/// body without one is cut off at the same limit by `DefaultBodyLimit`).
async fn refuse_oversized(max_body: usize, request: Request, next: Next) -> Response {
    let declared =
        request.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    match declared {
        Some(len) if len > max_body as u64 => {
            ApiError::PayloadTooLarge(format!("request body of {len} bytes is over the {max_body}-byte limit"))
                .into_response()
        }
        _ => next.run(request).await,
    }
}

async fn healthz() -> &'static str {
    "ok\n"
}

async fn openapi() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The router's route table and the OpenAPI document list the same
    /// routes, and the document marks exactly the public ones `security: []`.
    #[test]
    fn openapi_documents_every_route() {
        let doc: serde_json::Value = serde_json::from_str(OPENAPI).expect("openapi.json is JSON");
        let paths = doc["paths"].as_object().expect("paths");
        let mut documented: Vec<(String, String, bool)> = paths
            .iter()
            .flat_map(|(path, ops)| {
                ops.as_object().expect("operations").iter().map(move |(method, op)| {
                    let public = op.get("security").and_then(|s| s.as_array()).is_some_and(|s| s.is_empty());
                    (path.clone(), method.to_uppercase(), public)
                })
            })
            .collect();
        let mut served: Vec<(String, String, bool)> =
            route_table().into_iter().map(|r| (r.path.replace("{*", "{"), r.method.to_string(), r.public)).collect();
        documented.sort();
        served.sort();
        assert_eq!(served, documented);
        assert_eq!(route_table().iter().filter(|r| r.public).map(|r| r.path).collect::<Vec<_>>(), ["/healthz"]);
    }

    #[test]
    fn token_comparison() {
        assert!(token_matches(b"secret", b"secret"));
        // A difference at the first byte, at the last, a prefix, an
        // extension, the empty token: all refused.
        for wrong in [&b"Secret"[..], b"secreT", b"secre", b"secret2", b"", b"secret\0"] {
            assert!(!token_matches(wrong, b"secret"), "{wrong:?}");
        }
        // The byte comparison looks at the full length: a difference only in
        // the last of 32 bytes is found.
        let a = [7u8; 32];
        let mut b = a;
        b[31] ^= 1;
        assert!(constant_time_eq(&a, &a));
        assert!(!constant_time_eq(&a, &b));
        assert!(!constant_time_eq(&a[..31], &a));
    }
}
