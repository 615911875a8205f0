//! The coordinator service: the `/v1` HTTP API over a [`Coordinator`], and its accept loop.
//!
//! [`run`] serves a bound listener until `shutdown` resolves; `lux serve` and
//! the tests share it. Routes are listed once in [`routes`]; each resource's
//! handlers live in a file of their own and stay a few lines, calling the
//! coordinator's operations.

mod assets;
mod body;
mod dashboard;
pub mod error;
mod jobs;
mod leases;
mod metrics;
pub mod outputs;
pub mod routes;
pub mod session;
mod uploads;
mod workers;

pub use routes::{OPENAPI, PageAccess, PageInfo, RouteInfo, WORKER_HEADER, page_table, route_table, router};

use crate::finalize::ExrPrecision;
use crate::state::{Coordinator, CoordinatorConfig, JobEntry, Registry};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;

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
    /// Memory one unit may need; bigger jobs are refused at submission.
    pub unit_memory_budget_bytes: u64,
    /// Distinct workers that lose a unit before it is quarantined.
    pub quarantine_after: u32,
    /// Finished jobs older than this are deleted (checked every minute); kept for ever when absent.
    pub retention: Option<Duration>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        let coordinator = CoordinatorConfig::default();
        ServerConfig {
            token: None,
            lease_ttl: coordinator.lease_ttl,
            max_body_bytes: 512 << 20,
            request_timeout: Duration::from_secs(300),
            header_timeout: Duration::from_secs(30),
            exr_precision: coordinator.exr_precision,
            max_failures: coordinator.max_failures,
            unit_memory_budget_bytes: coordinator.unit_memory_budget_bytes,
            quarantine_after: coordinator.quarantine_after,
            retention: None,
        }
    }
}

impl ServerConfig {
    /// The part of the configuration the operations use.
    pub fn coordinator(&self) -> CoordinatorConfig {
        CoordinatorConfig {
            lease_ttl: self.lease_ttl,
            max_failures: self.max_failures,
            exr_precision: self.exr_precision,
            unit_memory_budget_bytes: self.unit_memory_budget_bytes,
            quarantine_after: self.quarantine_after,
        }
    }
}

/// Everything a handler needs: the coordinator and the token.
#[derive(Debug, Clone)]
pub struct AppState {
    coordinator: Arc<Coordinator>,
    token: Option<Arc<str>>,
    sessions: Arc<session::Sessions>,
}

impl AppState {
    pub fn new(registry: Registry, config: &ServerConfig) -> AppState {
        AppState {
            coordinator: Arc::new(Coordinator::new(registry, config.coordinator())),
            token: config.token.as_deref().map(Arc::from),
            sessions: Arc::default(),
        }
    }
}

/// Runs a completed job's finalisation on the blocking pool, writing into
/// its store's output directory.
pub(crate) fn spawn_finalize(entry: Arc<JobEntry>, precision: ExrPrecision) {
    tokio::task::spawn_blocking(move || {
        let out = entry.store.out_dir();
        // The outcome is the job's phase (done or failed with the reason), logged there.
        let _ = entry.finalize_into(
            &out,
            crate::finalize::KeptWhileTracing::default(),
            precision,
            // In process: the images carry no ffmpeg.
            crate::finalize::MovieEncoder::H264,
            |_, seconds| serde_json::json!({ "timings": { "finalize_seconds": seconds } }),
        );
    });
}

/// Runs `f` on the blocking pool (disk work), as a handler's result.
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, error::ApiError> + Send + 'static,
) -> Result<T, error::ApiError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| error::ApiError::Internal(e.to_string()))?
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
    for entry in state.coordinator.unfinished() {
        tracing::info!(job = %entry.store.job.id, "finalising a job left complete by an earlier run");
        spawn_finalize(entry, state.coordinator.config().exr_precision);
    }
    {
        // Jobs paused by a full disk during finalisation try again once space is freed.
        let coordinator = state.coordinator.clone();
        tokio::spawn(async move {
            let mut every = tokio::time::interval(crate::state::PAUSE_PROBE_INTERVAL);
            loop {
                every.tick().await;
                let c = coordinator.clone();
                let Ok(retry) = tokio::task::spawn_blocking(move || c.finalizations_to_retry()).await else { continue };
                for entry in retry {
                    spawn_finalize(entry, coordinator.config().exr_precision);
                }
            }
        });
    }
    if let Some(keep) = config.retention {
        let coordinator = state.coordinator.clone();
        tokio::spawn(async move {
            let mut every = tokio::time::interval(Duration::from_secs(60));
            loop {
                every.tick().await;
                let coordinator = coordinator.clone();
                let _ =
                    tokio::task::spawn_blocking(move || coordinator.expire(keep, std::time::SystemTime::now())).await;
            }
        });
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
