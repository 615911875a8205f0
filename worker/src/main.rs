//! `lux-worker`: a render worker for a Lux Aurumque coordinator.

use clap::Parser;
use lux_worker::{WorkerConfig, run};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[derive(Debug, Parser)]
#[command(
    name = "lux-worker",
    version,
    about = "Leases units from a Lux Aurumque coordinator, traces them, uploads the chunks."
)]
struct Args {
    /// Coordinator base URL.
    #[arg(long, env = "LUX_COORDINATOR")]
    coordinator: String,
    /// Bearer token (required by coordinators not on loopback).
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Tracing threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    threads: Option<usize>,
    /// Name reported to the coordinator (default: host name and process id).
    #[arg(long, env = "LUX_WORKER_NAME")]
    name: Option<String>,
    /// Longest pause between polls, seconds.
    #[arg(long = "max-backoff-s", env = "LUX_MAX_BACKOFF_S", default_value_t = 2.0)]
    max_backoff_s: f64,
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("LUX_LOG").unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global()?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    lux_worker::install_signal_handlers(&stop)?;
    let config = WorkerConfig {
        coordinator: args.coordinator,
        token: args.token,
        name: args.name.unwrap_or_else(lux_worker::default_name),
        max_backoff: Duration::from_secs_f64(args.max_backoff_s.clamp(0.01, 60.0)),
    };
    let stats = run(&config, &stop)?;
    tracing::info!(
        uploaded = stats.units_uploaded,
        duplicates = stats.duplicates,
        rejected = stats.rejected,
        "worker stopped"
    );
    Ok(())
}
