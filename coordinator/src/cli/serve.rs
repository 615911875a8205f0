//! `lux serve`: the coordinator service on a data directory.

use crate::finalize::ExrPrecision;
use crate::service::{AppState, ServerConfig, run};
use crate::state::Registry;
use crate::store::{DEFAULT_SHARD_BUDGET_BYTES, Store};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;

fn defaults() -> ServerConfig {
    ServerConfig::default()
}

#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "LUX_LISTEN", default_value_t = format!("127.0.0.1:{}", lux_api::DEFAULT_PORT))]
    pub listen: String,
    /// Data directory (the store).
    #[arg(long, env = "LUX_DATA", default_value = "lux-data")]
    pub data: PathBuf,
    /// Bearer token clients and workers must present; required unless listening on loopback.
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// Read the bearer token from this file (a Docker or Kubernetes secret).
    #[arg(long = "token-file", env = "LUX_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// Seconds a lease lives without a heartbeat.
    #[arg(long = "lease-ttl-s", env = "LUX_LEASE_TTL_S", default_value_t = defaults().lease_ttl.as_secs_f64())]
    pub lease_ttl_s: f64,
    /// Rejected uploads (422) after which a worker gets no more units of that job.
    #[arg(long = "max-failures", env = "LUX_MAX_FAILURES", default_value_t = defaults().max_failures)]
    pub max_failures: u32,
    /// Largest request body, MiB.
    #[arg(long = "max-body-mib", env = "LUX_MAX_BODY_MIB", default_value_t = defaults().max_body_bytes >> 20)]
    pub max_body_mib: usize,
    /// Write the per-bin EXR outputs as half floats (half the disk).
    #[arg(long = "exr-half", env = "LUX_EXR_HALF")]
    pub exr_half: bool,
    /// Memory one unit may need in a worker, MiB (tile histogram and chunk
    /// buffers); a job whose units need more is refused at submission.
    #[arg(long = "unit-memory-mib", env = "LUX_UNIT_MEMORY_MIB", default_value_t = defaults().unit_memory_budget_bytes >> 20)]
    pub unit_memory_mib: u64,
    /// Distinct workers whose leases of one unit end with no upload (died,
    /// stalled, could not trace it) before the unit is quarantined and its job fails.
    #[arg(long = "quarantine-after", env = "LUX_QUARANTINE_AFTER", default_value_t = defaults().quarantine_after)]
    pub quarantine_after: u32,
    /// Memory budget of one full-frame time-bin shard, MiB (fixed per job at creation).
    #[arg(long = "shard-mib", env = "LUX_SHARD_MIB", default_value_t = DEFAULT_SHARD_BUDGET_BYTES >> 20)]
    pub shard_mib: u64,
    /// Delete finished (done, failed, cancelled) jobs and their stores this many hours after they finished.
    #[arg(long = "retention-h", env = "LUX_RETENTION_H")]
    pub retention_h: Option<f64>,
}

pub fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    let addr: std::net::SocketAddr =
        args.listen.parse().with_context(|| format!("--listen {:?} is not host:port", args.listen))?;
    let token = lux_api::resolve_token(args.token.as_deref(), args.token_file.as_deref())?;
    if !addr.ip().is_loopback() && token.is_none() {
        anyhow::bail!(
            "refusing to listen on {addr} without a token: set --token, --token-file, LUX_TOKEN or LUX_TOKEN_FILE \
             (required off loopback)"
        );
    }
    if !(args.lease_ttl_s.is_finite() && args.lease_ttl_s > 0.0) {
        anyhow::bail!("--lease-ttl-s must be a positive number of seconds, got {}", args.lease_ttl_s);
    }
    if args.retention_h.is_some_and(|h| !(h.is_finite() && h >= 0.0)) {
        anyhow::bail!("--retention-h must be a non-negative number of hours, got {:?}", args.retention_h);
    }
    // Held until the process exits; the kernel frees it if the process is killed.
    let _lock = crate::store::lock::StoreLock::acquire(&args.data, "lux serve")?;
    let store = Store::with_shard_budget(&args.data, args.shard_mib.max(1) << 20)
        .with_context(|| format!("opening the data directory {}", args.data.display()))?;
    let registry = Registry::open(store).context("loading jobs from the data directory")?;
    let config = ServerConfig {
        token,
        lease_ttl: std::time::Duration::from_secs_f64(args.lease_ttl_s),
        max_body_bytes: args.max_body_mib << 20,
        max_failures: args.max_failures.max(1),
        unit_memory_budget_bytes: args.unit_memory_mib.max(1) << 20,
        quarantine_after: args.quarantine_after.max(1),
        exr_precision: if args.exr_half { ExrPrecision::Half } else { ExrPrecision::Float },
        retention: args.retention_h.map(|h| std::time::Duration::from_secs_f64(h * 3600.0)),
        ..ServerConfig::default()
    };
    let state = AppState::new(registry, &config);
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| format!("binding {addr}"))?;
        tracing::info!(%addr, data = %args.data.display(), "coordinator listening");
        eprintln!("lux coordinator listening on http://{}", listener.local_addr()?);
        run(listener, state, config, shutdown_signal()).await.context("serving")
    })
}

async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
        return std::future::pending().await;
    };
    tokio::select! {
        _ = term.recv() => {},
        _ = int.recv() => {},
    }
    tracing::info!("shutting down: finishing in-flight requests");
}
