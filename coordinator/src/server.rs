//! The coordinator service: the `/v1` HTTP API over the registry, the leases and the store.
//!
//! [`run`] serves a bound listener until `shutdown` resolves; `lux serve` and
//! the tests share it. Handlers validate at the edge and answer every error
//! through [`ApiError`].

use crate::api_error::ApiError;
use crate::finalize::{ExrPrecision, preview_png};
use crate::job::JobSpec;
use crate::leases::LeaseTable;
use crate::registry::{JobEntry, JobStatus, Phase, Registry};
use crate::store::{Ingest, StoreError};
use axum::body::Bytes;
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, Path, Request, State};
use axum::handler::Handler;
use axum::http::Method;
use axum::http::{StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodFilter, MethodRouter, on};
use axum::{Json, Router};
use lux_common::wire::{LeaseGrant, LeaseRequest, UploadReply, UploadStatus};
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;

/// The OpenAPI document of this API (kept in the repository, served as is).
pub const OPENAPI: &str = include_str!("../openapi.json");

#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Bearer token; required for every route but `/healthz` when set.
    pub token: Option<String>,
    pub lease_ttl: Duration,
    /// Largest request body accepted, bytes.
    pub max_body_bytes: usize,
    /// Longest a request may take, from its head to the last byte of the answer.
    pub request_timeout: Duration,
    /// Longest a connection may take to send a request's head (a client
    /// that never finishes its headers, or an idle keep-alive connection,
    /// is closed after this).
    pub header_timeout: Duration,
    /// Precision of the per-bin EXR outputs.
    pub exr_precision: ExrPrecision,
    /// Rejected uploads (422) after which a worker gets no more units of that job.
    pub max_failures: u32,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            token: None,
            lease_ttl: Duration::from_secs(30),
            max_body_bytes: 512 << 20,
            request_timeout: Duration::from_secs(300),
            header_timeout: Duration::from_secs(30),
            exr_precision: ExrPrecision::Float,
            max_failures: 3,
        }
    }
}

#[derive(Debug, Default)]
struct Counters {
    chunks_merged: AtomicU64,
    chunks_duplicate: AtomicU64,
    chunks_rejected: AtomicU64,
    chunk_bytes: AtomicU64,
    leases_granted: AtomicU64,
    disk_full: AtomicU64,
}

/// Everything a handler needs.
#[derive(Debug, Clone)]
pub struct AppState {
    registry: Arc<Registry>,
    leases: Arc<Mutex<LeaseTable>>,
    token: Option<Arc<str>>,
    counters: Arc<Counters>,
    exr_precision: ExrPrecision,
}

impl AppState {
    pub fn new(registry: Registry, config: &ServerConfig) -> AppState {
        let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
        AppState {
            registry: Arc::new(registry),
            leases: Arc::new(Mutex::new(LeaseTable::with_max_failures(
                config.lease_ttl,
                format!("{started:x}"),
                config.max_failures,
            ))),
            token: config.token.as_deref().map(Arc::from),
            counters: Arc::new(Counters::default()),
            exr_precision: config.exr_precision,
        }
    }
}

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
        at(Method::GET, "/metrics", metrics),
        at(Method::GET, "/v1/openapi.json", openapi),
        at(Method::POST, "/v1/jobs", create_job),
        at(Method::GET, "/v1/jobs", list_jobs),
        at(Method::GET, "/v1/jobs/{id}", job_status),
        at(Method::GET, "/v1/jobs/{id}/spec", job_spec),
        at(Method::POST, "/v1/jobs/{id}/cancel", cancel_job),
        at(Method::GET, "/v1/jobs/{id}/preview.png", preview),
        at(Method::GET, "/v1/jobs/{id}/outputs", list_outputs),
        at(Method::GET, "/v1/jobs/{id}/outputs/{*path}", get_output),
        at(Method::PUT, "/v1/jobs/{id}/units/{unit}", upload_chunk),
        at(Method::POST, "/v1/leases", acquire_lease),
        at(Method::POST, "/v1/leases/{lease}/heartbeat", heartbeat),
    ]
}

/// Every route the router serves.
pub fn route_table() -> Vec<RouteInfo> {
    routes().into_iter().map(|r| r.info).collect()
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
    let max_body = config.max_body_bytes;
    public
        .merge(api)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(middleware::from_fn(move |request: Request, next: Next| refuse_oversized(max_body, request, next)))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, config.request_timeout))
        .with_state(state)
}

/// Serves until `shutdown` resolves, then finishes in-flight requests.
/// Jobs found complete but not finalised (a crash during finalisation) are
/// finalised again.
///
/// The accept loop is axum::serve's, plus a header-read timeout: axum::serve
/// gives hyper no timer, so a client that never finished its request head
/// held its connection (and a task) for ever.
pub async fn run(
    listener: TcpListener,
    state: AppState,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    use hyper_util::service::TowerToHyperService;
    for entry in state.registry.list() {
        if entry.phase() == Phase::Finalizing {
            spawn_finalize(entry, state.exr_precision);
        }
    }
    let app = router(state, &config);
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(config.header_timeout);
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors and the like: back off, as axum::serve does.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let connection = http.serve_connection(TokioIo::new(stream), TowerToHyperService::new(app.clone()));
        let connection = graceful.watch(connection);
        tokio::spawn(async move {
            if let Err(e) = connection.await {
                tracing::debug!(error = %e, "connection ended with an error");
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
    Ok(())
}

/// Whether the presented token is the configured one, in time that depends
/// on neither where they differ nor the presented length: both are hashed to
/// 32 bytes, and every byte of the digests is compared.
fn token_matches(presented: &[u8], token: &[u8]) -> bool {
    use sha2::{Digest, Sha256};
    constant_time_eq(&Sha256::digest(presented), &Sha256::digest(token))
}

/// Equal-length byte strings compared without an early exit: every byte is
/// looked at whatever the first difference.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn require_token(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let Some(token) = &state.token {
        let presented = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        // A missing header is compared too, so it takes the time a wrong token does.
        let matches = token_matches(presented.unwrap_or("").as_bytes(), token.as_bytes());
        if presented.is_none() || !matches {
            return ApiError::Unauthorized.into_response();
        }
    }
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

fn json_body<T>(body: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|Json(v)| v).map_err(|e| match e {
        JsonRejection::JsonDataError(e) => ApiError::Unprocessable(format!("invalid job: {}", e.body_text())),
        // A body without a Content-Length that runs past the limit is cut
        // off while buffering: that is a 413, not malformed JSON.
        other if other.status() == StatusCode::PAYLOAD_TOO_LARGE => ApiError::PayloadTooLarge(other.body_text()),
        other => ApiError::BadRequest(other.body_text()),
    })
}

/// The job's status with the workers it blocked.
fn job_status_of(state: &AppState, entry: &JobEntry) -> JobStatus {
    let mut status = entry.status();
    status.blocked_workers = state.leases.lock().expect("lock").blocked(&entry.store.job.id);
    status
}

/// The header a worker names itself with on uploads (its lease request's `worker`).
pub const WORKER_HEADER: &str = "x-lux-worker";

fn find(state: &AppState, id: &str) -> Result<Arc<JobEntry>, ApiError> {
    state.registry.get(id).ok_or_else(|| ApiError::NotFound(format!("job {id} not found")))
}

async fn create_job(
    State(state): State<AppState>,
    body: Result<Json<JobSpec>, JsonRejection>,
) -> Result<Response, ApiError> {
    let spec = json_body(body)?;
    let registry = state.registry.clone();
    let (entry, created) = tokio::task::spawn_blocking(move || registry.create(&spec))
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))??;
    tracing::info!(job = %entry.store.job.id, created, "job submitted");
    let status = if created { StatusCode::CREATED } else { StatusCode::OK };
    Ok((status, [(header::LOCATION, format!("/v1/jobs/{}", entry.store.job.id))], Json(job_status_of(&state, &entry)))
        .into_response())
}

async fn list_jobs(State(state): State<AppState>) -> Json<Vec<JobStatus>> {
    Json(state.registry.list().iter().map(|j| job_status_of(&state, j)).collect())
}

async fn job_status(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobStatus>, ApiError> {
    let entry = find(&state, &id)?;
    Ok(Json(job_status_of(&state, &entry)))
}

async fn job_spec(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobSpec>, ApiError> {
    Ok(Json(find(&state, &id)?.store.job.spec.clone()))
}

async fn cancel_job(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobStatus>, ApiError> {
    let entry = find(&state, &id)?;
    entry.cancel()?;
    state.leases.lock().expect("lock").release_job(&id);
    Ok(Json(job_status_of(&state, &entry)))
}

async fn acquire_lease(
    State(state): State<AppState>,
    body: Result<Json<LeaseRequest>, JsonRejection>,
) -> Result<Response, ApiError> {
    let request = json_body(body)?;
    if request.worker.is_empty() || request.worker.len() > 256 {
        return Err(ApiError::Unprocessable("worker: must be 1 to 256 characters".into()));
    }
    let now = Instant::now();
    let mut leases = state.leases.lock().expect("lock");
    leases.expire(now);
    for entry in state.registry.list() {
        let job = &entry.store.job.id;
        if leases.is_blocked(job, &request.worker) || !entry.leasable(now) {
            continue;
        }
        if let Some(unit) = entry.store.next_missing(|u| leases.is_leased(job, u)) {
            let lease = leases.grant(job, unit, &request.worker, now);
            state.counters.leases_granted.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(job = %job, unit = unit.index, worker = %request.worker, lease = %lease.id, "lease granted");
            return Ok(Json(LeaseGrant {
                lease_id: lease.id,
                job_id: job.clone(),
                unit,
                shard_bins: entry.store.shard_bins(),
                ttl_seconds: leases.ttl().as_secs_f64(),
            })
            .into_response());
        }
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// The body (`{}`) is read even though it carries nothing: a request body
/// left unread makes hyper close the connection after the answer, and a
/// client that reuses it for its next request (the upload) gets "peer
/// disconnected" (the load generator saw ~0.04 % of uploads fail so).
async fn heartbeat(
    State(state): State<AppState>,
    Path(lease): Path<String>,
    _body: Bytes,
) -> Result<Json<serde_json::Value>, ApiError> {
    let mut leases = state.leases.lock().expect("lock");
    if leases.heartbeat(&lease, Instant::now()) {
        Ok(Json(serde_json::json!({ "ttl_seconds": leases.ttl().as_secs_f64() })))
    } else {
        Err(ApiError::NotFound(format!(
            "lease {lease} is unknown or expired; upload the result anyway if it is traced"
        )))
    }
}

async fn upload_chunk(
    State(state): State<AppState>,
    Path((id, unit)): Path<(String, String)>,
    headers: axum::http::HeaderMap,
    body: Bytes,
) -> Result<Json<UploadReply>, ApiError> {
    let entry = find(&state, &id)?;
    let unit: u32 = unit.parse().map_err(|_| ApiError::NotFound(format!("unit {unit:?} is not a unit index")))?;
    if entry.phase() == Phase::Cancelled {
        return Err(ApiError::Conflict(format!("job {id} is cancelled")));
    }
    state.counters.chunk_bytes.fetch_add(body.len() as u64, Ordering::Relaxed);
    let worker_entry = entry.clone();
    let precision = state.exr_precision;
    let result = tokio::task::spawn_blocking(move || {
        let outcome = worker_entry.store.ingest(unit, &body);
        // The job's completion is decided here, in the task that merged, not
        // after the await below: a client that hangs up mid-merge (a worker
        // killed while uploading) drops this handler, but not the merge, and
        // the job's last unit must still start its finalisation.
        if outcome.is_ok() && worker_entry.resume() {
            tracing::info!(job = %worker_entry.store.job.id, "a write succeeded; job resumed");
        }
        if let Ok(Ingest::Merged) = outcome {
            worker_entry.note_merge();
            if worker_entry.begin_finalizing() {
                spawn_finalize(worker_entry.clone(), precision);
            }
        }
        outcome
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))?;
    let outcome = match result {
        Ok(outcome) => outcome,
        Err(e) => {
            if e.is_client_error() {
                state.counters.chunks_rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(job = %id, unit, error = %e, "chunk rejected");
                if matches!(e, StoreError::Chunk(_)) {
                    note_bad_chunk(&state, &id, unit, &headers, &e.to_string());
                }
            } else if e.is_disk_full() {
                state.counters.disk_full.fetch_add(1, Ordering::Relaxed);
                tracing::error!(job = %id, unit, error = %e, "data disk full; job paused until space is freed");
                entry.pause("the data disk is full; uploads are refused until space is freed".into(), Instant::now());
                return Err(ApiError::InsufficientStorage(format!(
                    "the coordinator's data disk is full; job {id} is paused and this upload can be retried \
                     once space is freed"
                )));
            }
            return Err(e.into());
        }
    };
    state.leases.lock().expect("lock").release_unit(&id, unit);
    let status = match outcome {
        Ingest::Merged => {
            state.counters.chunks_merged.fetch_add(1, Ordering::Relaxed);
            UploadStatus::Merged
        }
        Ingest::Duplicate => {
            state.counters.chunks_duplicate.fetch_add(1, Ordering::Relaxed);
            UploadStatus::Duplicate
        }
    };
    Ok(Json(UploadReply { status }))
}

/// Counts a rejected chunk against the worker that sent it, named by
/// [`WORKER_HEADER`]; blocks it for the job after `max_failures`. An upload
/// that names no worker is not counted: the unit's lease holder may not be
/// the one who sent it, and must not be blamed for another's request.
fn note_bad_chunk(state: &AppState, job: &str, unit: u32, headers: &axum::http::HeaderMap, reason: &str) {
    let named = headers.get(WORKER_HEADER).and_then(|v| v.to_str().ok()).filter(|w| !w.is_empty() && w.len() <= 256);
    let Some(worker) = named else {
        return;
    };
    if state.leases.lock().expect("lock").record_failure(job, unit, worker, reason) {
        tracing::warn!(job, worker = %worker, "worker blocked for this job after repeated rejected uploads");
    }
}

fn spawn_finalize(entry: Arc<JobEntry>, precision: ExrPrecision) {
    tracing::info!(job = %entry.store.job.id, "all units merged; finalising");
    tokio::task::spawn_blocking(move || entry.finalize(precision));
}

async fn preview(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let entry = find(&state, &id)?;
    let png = tokio::task::spawn_blocking(move || preview_png(&entry.store))
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    match png {
        Some(bytes) => Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response()),
        None => Err(ApiError::Conflict(format!("job {id} has no merged unit yet; its preview does not exist"))),
    }
}

fn done_entry(state: &AppState, id: &str) -> Result<Arc<JobEntry>, ApiError> {
    let entry = find(state, id)?;
    match entry.phase() {
        Phase::Done => Ok(entry),
        phase => Err(ApiError::Conflict(format!("job {id} is {phase:?}, not done; its outputs do not exist yet"))),
    }
}

async fn list_outputs(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let entry = done_entry(&state, &id)?;
    let root = entry.store.out_dir();
    let files = tokio::task::spawn_blocking(move || {
        let mut files = Vec::new();
        walk(&root, &root, &mut files);
        files.sort();
        files
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok(Json(serde_json::json!({ "files": files })))
}

/// Lists the regular files under `dir`. Symbolic links are neither listed
/// nor followed (finalisation writes none; one placed there could point
/// anywhere), matching what [`get_output`] serves.
fn walk(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.filter_map(|e| e.ok()) {
        let p = e.path();
        let name = e.file_name();
        if name.to_string_lossy().starts_with('.') {
            continue; // temporary files of atomic writes
        }
        let Ok(kind) = e.file_type() else { continue };
        if kind.is_dir() {
            walk(root, &p, out);
        } else if kind.is_file() {
            if let Ok(rel) = p.strip_prefix(root) {
                out.push(rel.to_string_lossy().into_owned());
            }
        }
    }
}

/// `root/rel` if every part of `rel` below `root` is a plain directory and
/// the last a regular file: no symbolic link is followed out of `root`.
async fn regular_file_under(root: &std::path::Path, rel: &std::path::Path) -> Option<std::path::PathBuf> {
    let mut path = root.to_path_buf();
    let parts: Vec<_> = rel.components().collect();
    for (i, part) in parts.iter().enumerate() {
        path.push(part);
        let kind = tokio::fs::symlink_metadata(&path).await.ok()?.file_type();
        let last = i + 1 == parts.len();
        if !(if last { kind.is_file() } else { kind.is_dir() }) {
            return None;
        }
    }
    Some(path)
}

/// A download path is a relative path of plain names: no `..`, no absolute
/// or hidden parts, so it cannot leave the job's output directory.
fn safe_relative(path: &str) -> Option<std::path::PathBuf> {
    let mut out = std::path::PathBuf::new();
    for part in path.split('/') {
        if part.is_empty()
            || part == "."
            || part == ".."
            || part.starts_with('.')
            || part.contains('\\')
            || part.contains('\0')
        {
            return None;
        }
        out.push(part);
    }
    (!out.as_os_str().is_empty()).then_some(out)
}

async fn get_output(
    State(state): State<AppState>,
    Path((id, path)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let entry = done_entry(&state, &id)?;
    let rel = safe_relative(&path)
        .ok_or_else(|| ApiError::BadRequest(format!("{path:?} is not a plain relative output path")))?;
    let missing = || ApiError::NotFound(format!("job {id} has no output {path}"));
    let file = regular_file_under(&entry.store.out_dir(), &rel).await.ok_or_else(missing)?;
    let bytes = tokio::fs::read(&file).await.map_err(|_| missing())?;
    let content_type = match rel.extension().and_then(|e| e.to_str()) {
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("mp4") => "video/mp4",
        _ => "application/octet-stream",
    };
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}

async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    let jobs = state.registry.list();
    let mut by_phase = std::collections::BTreeMap::new();
    let (mut units_done, mut units_total) = (0usize, 0usize);
    for j in &jobs {
        *by_phase.entry(format!("{:?}", j.phase()).to_lowercase()).or_insert(0u64) += 1;
        let (d, t) = j.store.progress();
        units_done += d;
        units_total += t;
    }
    let (active, expired) = {
        let l = state.leases.lock().expect("lock");
        (l.active(), l.expired_total())
    };
    let c = &state.counters;
    let mut text = String::new();
    text.push_str("# HELP lux_jobs Jobs by phase.\n# TYPE lux_jobs gauge\n");
    for phase in ["rendering", "paused", "finalizing", "done", "failed", "cancelled"] {
        text.push_str(&format!("lux_jobs{{phase=\"{phase}\"}} {}\n", by_phase.get(phase).copied().unwrap_or(0)));
    }
    let lines = [
        ("lux_units_done", "gauge", "Units merged, over all jobs.", units_done as u64),
        ("lux_units_total", "gauge", "Units planned, over all jobs.", units_total as u64),
        ("lux_leases_active", "gauge", "Leases held by workers.", active as u64),
        (
            "lux_leases_granted_total",
            "counter",
            "Leases granted since start.",
            c.leases_granted.load(Ordering::Relaxed),
        ),
        ("lux_leases_expired_total", "counter", "Leases that expired without a result.", expired),
        ("lux_chunk_bytes_total", "counter", "Bytes of chunk uploads received.", c.chunk_bytes.load(Ordering::Relaxed)),
        (
            "lux_disk_full_total",
            "counter",
            "Uploads refused because the data disk was full.",
            c.disk_full.load(Ordering::Relaxed),
        ),
    ];
    for (name, kind, help, value) in lines {
        text.push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n"));
    }
    text.push_str("# HELP lux_chunks_total Chunk uploads by result.\n# TYPE lux_chunks_total counter\n");
    for (result, v) in
        [("merged", &c.chunks_merged), ("duplicate", &c.chunks_duplicate), ("rejected", &c.chunks_rejected)]
    {
        text.push_str(&format!("lux_chunks_total{{result=\"{result}\"}} {}\n", v.load(Ordering::Relaxed)));
    }
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_paths_cannot_escape() {
        assert!(safe_relative("frames/frame_0001.png").is_some());
        for bad in ["../job.json", "frames/../../x", "/etc/passwd", "", ".lux-store/jobs", "a//b", "a\\..\\b", "exr/."]
        {
            assert!(safe_relative(bad).is_none(), "{bad:?}");
        }
    }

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
