//! The stateless worker loop: lease a unit, trace it on all cores, upload its EXR chunk, repeat.
//!
//! A worker holds nothing the coordinator needs: if it dies, its lease
//! expires and the unit goes to another worker; if the coordinator dies, the
//! worker keeps retrying with backoff and uploads by (job, unit), which a
//! restarted coordinator accepts. A unit traced twice gives the same bytes,
//! so a late or repeated upload is harmless.

use anyhow::Context;
use lux_api::wire::{LeaseFailure, LeaseGrant, LeaseRequest, UploadReply, UploadStatus};
use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::job::{JobSpec, ValidJob};
use lux_common::render::{RenderError, render_unit};
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

mod assets;
pub mod cli;

use assets::CoordinatorAssets;
use lux_api::{Client, error_text};
use std::path::PathBuf;

#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Base URL, e.g. `http://127.0.0.1:7878`.
    pub coordinator: String,
    pub token: Option<String>,
    /// Name reported with each lease.
    pub name: String,
    /// Longest wait between polls when there is no work or the coordinator is unreachable.
    pub max_backoff: Duration,
    /// Where fetched mesh files are kept, by hash.
    pub asset_cache: PathBuf,
    /// Memory this worker may use for one unit, stated with each lease so
    /// the coordinator leases only units that fit.
    pub memory_bytes: Option<u64>,
    /// Tracing threads, stated with each lease.
    pub threads: Option<u32>,
}

/// The longest pause between polls when there is no work, by default.
pub const DEFAULT_MAX_BACKOFF: Duration = Duration::from_secs(2);

/// Test-only fault switch: a worker whose environment sets this to a job id
/// prefix aborts (SIGABRT) mid-trace on every unit of that job, as a worker
/// killed by a unit would. The fault tests use it; never set it in production.
pub const TEST_CRASH_ON_JOB_ENV: &str = "LUX_TEST_CRASH_ON_JOB";

/// What a worker did before it stopped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerStats {
    pub units_uploaded: u64,
    pub duplicates: u64,
    pub rejected: u64,
}

/// Sleeps up to `d`, waking early when `stop` is set.
fn nap(d: Duration, stop: &AtomicBool) {
    let step = Duration::from_millis(20);
    let mut left = d;
    while !stop.load(Ordering::Relaxed) && !left.is_zero() {
        let s = step.min(left);
        std::thread::sleep(s);
        left -= s;
    }
}

/// Runs until `stop` is set, then finishes and uploads the unit in hand.
pub fn run(config: &WorkerConfig, stop: &AtomicBool) -> anyhow::Result<WorkerStats> {
    let client = Client::new(&config.coordinator, config.token.clone());
    let mut jobs: HashMap<String, Arc<ValidJob>> = HashMap::new();
    let mut stats = WorkerStats::default();
    let mut backoff = Duration::from_millis(50);
    let crash_on_job = std::env::var(TEST_CRASH_ON_JOB_ENV).ok().filter(|p| !p.is_empty());
    let mut request =
        LeaseRequest { worker: config.name.clone(), memory_bytes: config.memory_bytes, threads: config.threads };
    while !stop.load(Ordering::Relaxed) {
        let grant = match client.post_json("/v1/leases", &request) {
            Ok(a) if a.status == 200 => serde_json::from_slice::<LeaseGrant>(&a.body).context("lease answer")?,
            Ok(a) if a.status == 204 => {
                nap(backoff, stop);
                backoff = (backoff * 2).min(config.max_backoff);
                continue;
            }
            // A coordinator older than the capacity fields refuses them
            // (its LeaseRequest denies unknown fields): lease as before.
            Ok(a) if a.status == 422 && (request.memory_bytes.is_some() || request.threads.is_some()) => {
                tracing::warn!(error = %error_text(&a), "the coordinator refused our capacity fields; leasing without them");
                request = LeaseRequest::named(config.name.clone());
                continue;
            }
            Ok(a) if a.status == 401 || a.status == 403 => {
                anyhow::bail!("the coordinator refused our token ({}): {}", a.status, error_text(&a))
            }
            Ok(a) => {
                tracing::warn!(status = a.status, error = %error_text(&a), "lease request failed; retrying");
                nap(backoff, stop);
                backoff = (backoff * 2).min(config.max_backoff);
                continue;
            }
            Err(e) => {
                tracing::warn!(error = %e, coordinator = %config.coordinator, "coordinator unreachable; retrying");
                nap(backoff, stop);
                backoff = (backoff * 2).min(config.max_backoff);
                continue;
            }
        };
        backoff = Duration::from_millis(50);
        let span = tracing::info_span!("unit", job = %grant.job_id, unit = grant.unit.index, worker = %config.name);
        let _enter = span.enter();
        let job = match jobs.get(&grant.job_id) {
            Some(j) => j.clone(),
            None => {
                let a = match client.get(&format!("/v1/jobs/{}/spec", grant.job_id)) {
                    Ok(a) => a,
                    Err(e) => {
                        tracing::warn!(error = %e, "coordinator unreachable fetching the job spec; retrying");
                        nap(config.max_backoff, stop);
                        continue;
                    }
                };
                if a.status != 200 {
                    // The lease expires and the unit goes elsewhere; pause so
                    // a job whose spec cannot be read is not leased in a tight loop.
                    tracing::warn!(status = a.status, error = %error_text(&a), "job spec unavailable; skipping lease");
                    nap(config.max_backoff, stop);
                    continue;
                }
                let spec: JobSpec = serde_json::from_slice(&a.body).context("job spec")?;
                let assets = CoordinatorAssets { client: &client, cache: config.asset_cache.clone() };
                let valid = match spec.validate_with(&assets) {
                    Ok(valid) => Arc::new(valid),
                    Err(e) => {
                        // A mesh that cannot be fetched now may be fetchable
                        // later; the lease expires and the unit goes elsewhere.
                        tracing::warn!(error = %e, "cannot prepare this job; skipping the lease");
                        nap(config.max_backoff, stop);
                        continue;
                    }
                };
                jobs.insert(grant.job_id.clone(), valid.clone());
                valid
            }
        };
        let traced = {
            let finished = AtomicBool::new(false);
            std::thread::scope(|s| {
                s.spawn(|| heartbeat(&client, &grant, &finished));
                if crash_on_job.as_deref().is_some_and(|prefix| grant.job_id.starts_with(prefix)) {
                    eprintln!("{TEST_CRASH_ON_JOB_ENV}: aborting mid-trace on job {}", grant.job_id);
                    std::process::abort();
                }
                let started = std::time::Instant::now();
                let traced = render_unit(&job.scene, &job.settings, &grant.unit);
                finished.store(true, Ordering::Relaxed);
                let paths = grant.unit.tile.pixel_count() as f64 * grant.unit.samples.count as f64;
                let seconds = started.elapsed().as_secs_f64();
                tracing::info!(seconds, paths_per_second = paths / seconds.max(1e-9), "unit traced");
                traced
            })
        };
        let hist = match traced {
            Ok(h) => h,
            Err(e @ RenderError::OutOfMemory { .. }) => {
                // Give the unit back at once; the coordinator counts it towards
                // the unit's quarantine and may lease it to a bigger worker.
                tracing::error!(error = %e, "out of memory for this unit; reporting it to the coordinator");
                let failure = LeaseFailure { reason: format!("worker {}: {e}", config.name) };
                if let Err(e) = client.post_json(&format!("/v1/leases/{}/fail", grant.lease_id), &failure) {
                    tracing::warn!(error = %e, "could not report the failure; the lease will expire");
                }
                continue;
            }
            Err(e) => {
                tracing::warn!(error = %e, "coordinator sent a unit this job cannot render; skipping");
                continue;
            }
        };
        let info = ChunkInfo::for_unit(&grant.job_id, grant.unit, &job.settings);
        match encode_chunk(&hist, &info, grant.shard_bins) {
            Ok(chunk) => upload(&client, config, &grant, &chunk, stop, &mut stats),
            // Sums past f32's range cannot travel; the unit is not uploaded
            // and the coordinator's log will show its lease expiring.
            Err(e) => tracing::error!(error = %e, "cannot encode this unit's chunk; skipping"),
        }
    }
    Ok(stats)
}

/// Renews the lease every third of its lifetime until `finished` is set.
fn heartbeat(client: &Client, grant: &LeaseGrant, finished: &AtomicBool) {
    let period = Duration::from_secs_f64((grant.ttl_seconds / 3.0).clamp(0.05, 60.0));
    loop {
        nap(period, finished);
        if finished.load(Ordering::Relaxed) {
            return;
        }
        match client.post_json(&format!("/v1/leases/{}/heartbeat", grant.lease_id), &serde_json::json!({})) {
            Ok(a) if a.status == 200 => {}
            Ok(a) => {
                tracing::debug!(status = a.status, "heartbeat not accepted (lease expired or coordinator restarted)")
            }
            Err(e) => tracing::debug!(error = %e, "heartbeat failed"),
        }
    }
}

/// Uploads with retries: connection errors and 5xx are retried with backoff
/// (the coordinator may be restarting); a 4xx is final.
fn upload(
    client: &Client,
    config: &WorkerConfig,
    grant: &LeaseGrant,
    chunk: &[u8],
    stop: &AtomicBool,
    stats: &mut WorkerStats,
) {
    let path = format!("/v1/jobs/{}/units/{}", grant.job_id, grant.unit.index);
    let mut backoff = Duration::from_millis(100);
    for attempt in 1.. {
        match client.put_bytes_as(&path, chunk, Some(config.name.as_str())) {
            Ok(a) if a.status == 200 => {
                match serde_json::from_slice::<UploadReply>(&a.body) {
                    Ok(r) if r.status == UploadStatus::Duplicate => stats.duplicates += 1,
                    _ => {}
                }
                stats.units_uploaded += 1;
                return;
            }
            Ok(a) if (400..500).contains(&a.status) => {
                tracing::warn!(status = a.status, error = %error_text(&a), "chunk rejected");
                stats.rejected += 1;
                return;
            }
            Ok(a) => tracing::warn!(attempt, status = a.status, error = %error_text(&a), "upload failed; retrying"),
            Err(e) => tracing::warn!(attempt, error = %e, "upload failed; retrying"),
        }
        // A stopping worker still tries for a while: the traced unit is worth keeping.
        if stop.load(Ordering::Relaxed) && attempt >= 5 {
            tracing::warn!("giving up on the upload to stop; the unit will be traced again elsewhere");
            return;
        }
        nap(backoff, &AtomicBool::new(false));
        backoff = (backoff * 2).min(config.max_backoff);
    }
}

/// SIGTERM or SIGINT sets `stop` (finish the unit in hand, then exit); a
/// second one exits at once.
pub fn install_signal_handlers(stop: &Arc<AtomicBool>) -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for signal in [SIGTERM, SIGINT] {
        signal_hook::flag::register_conditional_shutdown(signal, 1, stop.clone())?;
        signal_hook::flag::register(signal, stop.clone())?;
    }
    Ok(())
}

/// Host name (from /etc/hostname or $HOSTNAME) and process id.
pub fn default_name() -> String {
    let host = std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok().map(|s| s.trim().to_string()))
        .unwrap_or_else(|| "worker".into());
    format!("{host}-{}", std::process::id())
}
