//! The worker's command line, shared by `lux-worker` and `lux worker` so both take the same flags.

use crate::{WorkerConfig, default_name, install_signal_handlers, run};
use anyhow::Context;
use lux_api::ConnectArgs;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Worker flags. Every flag can also be set by the environment variable named in brackets.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Tracing threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    pub threads: Option<usize>,
    /// Name reported to the coordinator (default: host name and process id).
    #[arg(long, env = "LUX_WORKER_NAME")]
    pub name: Option<String>,
    /// Memory this worker may use for one unit, MiB (default: the cgroup's
    /// memory limit, else the machine's memory); the coordinator leases only
    /// units that fit.
    #[arg(long = "memory-mib", env = "LUX_WORKER_MEMORY_MIB")]
    pub memory_mib: Option<u64>,
    /// Longest pause between polls, seconds.
    #[arg(long = "max-backoff-s", env = "LUX_MAX_BACKOFF_S", default_value_t = crate::DEFAULT_MAX_BACKOFF.as_secs_f64())]
    pub max_backoff_s: f64,
    /// Where fetched mesh files are cached, by hash (default: the system's temporary directory, lux-assets).
    #[arg(long = "asset-cache", env = "LUX_ASSET_CACHE")]
    pub asset_cache: Option<std::path::PathBuf>,
}

/// Memory this process may use: the cgroup v2 limit (a container's), else
/// the machine's total memory; None if neither can be read.
fn memory_limit_bytes() -> Option<u64> {
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max").ok().and_then(|s| s.trim().parse::<u64>().ok());
    cgroup.or_else(|| {
        let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
        let kib: u64 = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib * 1024)
    })
}

/// Starts the thread pool and signal handlers, then runs until SIGTERM/SIGINT.
pub fn run_worker(args: &WorkerArgs) -> anyhow::Result<()> {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("starting the thread pool")?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    install_signal_handlers(&stop).context("installing signal handlers")?;
    let config = WorkerConfig {
        coordinator: args.connect.coordinator.clone(),
        token: args.connect.token()?,
        name: args.name.clone().unwrap_or_else(default_name),
        max_backoff: Duration::from_secs_f64(args.max_backoff_s.clamp(0.01, 60.0)),
        asset_cache: args.asset_cache.clone().unwrap_or_else(|| std::env::temp_dir().join("lux-assets")),
        memory_bytes: args.memory_mib.map(|m| m << 20).or_else(memory_limit_bytes),
        threads: u32::try_from(rayon::current_num_threads()).ok(),
    };
    let stats = run(&config, &stop)?;
    tracing::info!(
        uploaded = stats.units_uploaded,
        duplicates = stats.duplicates,
        rejected = stats.rejected,
        "worker stopped"
    );
    eprintln!(
        "worker stopped: {} units uploaded ({} duplicates, {} rejected)",
        stats.units_uploaded, stats.duplicates, stats.rejected
    );
    Ok(())
}
