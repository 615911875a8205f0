//! The worker's command line, shared by `lux-worker` and `lux worker` so both take the same flags.

use crate::{WorkerConfig, default_name, install_signal_handlers, run};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Worker flags. Every flag can also be set by the environment variable named in brackets.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerArgs {
    /// Coordinator base URL.
    #[arg(long, env = "LUX_COORDINATOR", default_value = "http://127.0.0.1:7878")]
    pub coordinator: String,
    /// Bearer token (required by coordinators not on loopback).
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// Read the bearer token from this file (a Docker or Kubernetes secret); surrounding whitespace is ignored.
    #[arg(long = "token-file", env = "LUX_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
    /// Tracing threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    pub threads: Option<usize>,
    /// Name reported to the coordinator (default: host name and process id).
    #[arg(long, env = "LUX_WORKER_NAME")]
    pub name: Option<String>,
    /// Longest pause between polls, seconds.
    #[arg(long = "max-backoff-s", env = "LUX_MAX_BACKOFF_S", default_value_t = 2.0)]
    pub max_backoff_s: f64,
}

/// Starts the thread pool and signal handlers, then runs until SIGTERM/SIGINT.
pub fn run_worker(args: &WorkerArgs) -> anyhow::Result<()> {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("starting the thread pool")?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    install_signal_handlers(&stop).context("installing signal handlers")?;
    let config = WorkerConfig {
        coordinator: args.coordinator.clone(),
        token: resolve_token(args.token.as_deref(), args.token_file.as_deref())?,
        name: args.name.clone().unwrap_or_else(default_name),
        max_backoff: Duration::from_secs_f64(args.max_backoff_s.clamp(0.01, 60.0)),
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

/// The bearer token from `--token` or `--token-file` (at most one is given; clap enforces it).
/// An empty `--token` means none; an unreadable or empty token file is an error, because an
/// operator who names a secret file expects it to be used.
pub fn resolve_token(token: Option<&str>, token_file: Option<&Path>) -> anyhow::Result<Option<String>> {
    if let Some(path) = token_file {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading the token file {}", path.display()))?;
        let token = text.trim();
        if token.is_empty() {
            anyhow::bail!("the token file {} is empty", path.display());
        }
        if token.chars().any(|c| c.is_control() || c == ' ') {
            anyhow::bail!("the token file {} holds more than one line or word", path.display());
        }
        return Ok(Some(token.to_string()));
    }
    Ok(token.filter(|t| !t.is_empty()).map(str::to_string))
}

#[cfg(test)]
mod tests {
    use super::resolve_token;

    #[test]
    fn token_file_is_trimmed_and_checked() {
        let dir = std::env::temp_dir().join(format!("lux-token-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let file = dir.join("token");
        std::fs::write(&file, "s3cret\n").expect("write");
        assert_eq!(resolve_token(None, Some(&file)).expect("ok").as_deref(), Some("s3cret"));
        std::fs::write(&file, "  \n").expect("write");
        let empty = resolve_token(None, Some(&file)).expect_err("empty file");
        assert!(empty.to_string().contains("is empty"), "{empty}");
        std::fs::write(&file, "one\ntwo\n").expect("write");
        assert!(resolve_token(None, Some(&file)).is_err());
        let missing = resolve_token(None, Some(&dir.join("nope"))).expect_err("missing file");
        assert!(format!("{missing:#}").contains("nope"), "{missing:#}");
        assert_eq!(resolve_token(Some(""), None).expect("ok"), None);
        assert_eq!(resolve_token(Some("t"), None).expect("ok").as_deref(), Some("t"));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
