//! The coordinator's state and its operations: every job, lease and upload goes through [`Coordinator`].
//!
//! HTTP handlers and the local render call these methods and nothing
//! below them, so a rule (when a job is complete, what an upload counts
//! against) is written once. Methods that touch the disk block: the service
//! calls them off the async runtime.

mod counters;
pub mod entry;
pub mod leases;
mod manage;
pub mod registry;
mod retention;

pub use counters::Counters;
pub use entry::{JobEntry, PAUSE_PROBE_INTERVAL};
pub use manage::Submitted;
pub use registry::Registry;

use crate::finalize::{ExrPrecision, preview_png};
use crate::job::JobSpec;
use crate::store::{Ingest, StoreError};
use leases::LeaseTable;
use lux_api::wire::{HeartbeatReply, JobStatus, LeaseGrant, OutputList, Phase, UploadStatus};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What the operations need to know besides the jobs.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// How long a lease lives without a heartbeat.
    pub lease_ttl: Duration,
    /// Rejected uploads (422) after which a worker gets no more units of that job.
    pub max_failures: u32,
    /// Precision of the per-bin EXR outputs.
    pub exr_precision: ExrPrecision,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        CoordinatorConfig { lease_ttl: Duration::from_secs(30), max_failures: 3, exr_precision: ExrPrecision::Float }
    }
}

/// Why an operation did not happen. Each variant says whose fault it was;
/// the service maps them to status codes.
#[derive(Debug, thiserror::Error)]
pub enum OpError {
    /// No such job, unit or lease.
    #[error("{0}")]
    NotFound(String),
    /// The job is not in a phase that allows this.
    #[error("{0}")]
    Conflict(String),
    /// The request is well formed but wrong (an invalid job, a bad worker name).
    #[error("{0}")]
    Unprocessable(String),
    /// The data disk is full; the job is paused.
    #[error("{0}")]
    DiskFull(String),
    /// The store refused or failed; [`StoreError::is_client_error`] tells which.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Writing an image failed.
    #[error(transparent)]
    Finalize(#[from] crate::finalize::FinalizeError),
}

/// The result of an upload.
#[derive(Debug)]
pub struct Uploaded {
    pub status: UploadStatus,
    /// Set exactly once per job, by the upload that completed it: the caller
    /// must finalise this job (see [`JobEntry::finalize_into`]).
    pub completed: Option<Arc<JobEntry>>,
}

/// Every job, lease and counter of one coordinator.
#[derive(Debug)]
pub struct Coordinator {
    registry: Registry,
    leases: Mutex<LeaseTable>,
    counters: Counters,
    config: CoordinatorConfig,
}

impl Coordinator {
    pub fn new(registry: Registry, config: CoordinatorConfig) -> Coordinator {
        // Lease ids carry the start time, so they stay unique across restarts.
        let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
        Coordinator {
            registry,
            leases: Mutex::new(LeaseTable::with_max_failures(
                config.lease_ttl,
                format!("{started:x}"),
                config.max_failures,
            )),
            counters: Counters::default(),
            config,
        }
    }

    pub fn config(&self) -> &CoordinatorConfig {
        &self.config
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Every job, in queue order.
    pub fn entries(&self) -> Vec<Arc<JobEntry>> {
        self.registry.list()
    }

    /// Jobs whose units are all merged but whose outputs were never written
    /// (a crash during finalisation): the caller finalises them again.
    pub fn unfinished(&self) -> Vec<Arc<JobEntry>> {
        self.registry.list().into_iter().filter(|e| e.phase() == Phase::Finalizing).collect()
    }

    fn find(&self, id: &str) -> Result<Arc<JobEntry>, OpError> {
        self.registry.get(id).ok_or_else(|| OpError::NotFound(format!("job {id} not found")))
    }

    /// The job's status with the workers it blocked.
    pub fn status_of(&self, entry: &JobEntry) -> JobStatus {
        let mut status = entry.status();
        status.blocked_workers = self.leases.lock().expect("lock").blocked(&entry.store.job.id);
        status
    }

    /// Creates a job (true) or finds the one with the same spec (false). Blocks.
    pub fn submit(&self, spec: &JobSpec) -> Result<(Arc<JobEntry>, bool), OpError> {
        let (entry, created) = self.registry.create(spec)?;
        tracing::info!(job = %entry.store.job.id, created, "job submitted");
        Ok((entry, created))
    }

    pub fn job(&self, id: &str) -> Result<JobStatus, OpError> {
        Ok(self.status_of(&*self.find(id)?))
    }

    pub fn jobs(&self) -> Vec<JobStatus> {
        self.registry.list().iter().map(|j| self.status_of(j)).collect()
    }

    pub fn spec(&self, id: &str) -> Result<JobSpec, OpError> {
        Ok(self.find(id)?.store.job.spec.clone())
    }

    /// Cancels a rendering or paused job and frees its leases; a job in
    /// any other phase is left as it is.
    pub fn cancel(&self, id: &str) -> Result<JobStatus, OpError> {
        let entry = self.find(id)?;
        entry.cancel()?;
        self.leases.lock().expect("lock").release_job(id);
        Ok(self.status_of(&entry))
    }

    /// The next unit for `worker`: the oldest job first, skipping jobs that
    /// blocked it and units already leased.
    pub fn lease(&self, worker: &str, now: Instant) -> Result<Option<LeaseGrant>, OpError> {
        if worker.is_empty() || worker.len() > 256 {
            return Err(OpError::Unprocessable("worker: must be 1 to 256 characters".into()));
        }
        let mut leases = self.leases.lock().expect("lock");
        leases.expire(now);
        for entry in self.registry.list() {
            let job = &entry.store.job.id;
            if leases.is_blocked(job, worker) || !entry.leasable(now) {
                continue;
            }
            if let Some(unit) = entry.store.next_missing(|u| leases.is_leased(job, u)) {
                let lease = leases.grant(job, unit, worker, now);
                self.counters.leases_granted.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(job = %job, unit = unit.index, worker = %worker, lease = %lease.id, "lease granted");
                return Ok(Some(LeaseGrant {
                    lease_id: lease.id,
                    job_id: job.clone(),
                    unit,
                    shard_bins: entry.store.shard_bins(),
                    ttl_seconds: leases.ttl().as_secs_f64(),
                }));
            }
        }
        Ok(None)
    }

    pub fn heartbeat(&self, lease: &str, now: Instant) -> Result<HeartbeatReply, OpError> {
        let mut leases = self.leases.lock().expect("lock");
        if leases.heartbeat(lease, now) {
            Ok(HeartbeatReply { ttl_seconds: leases.ttl().as_secs_f64() })
        } else {
            Err(OpError::NotFound(format!(
                "lease {lease} is unknown or expired; upload the result anyway if it is traced"
            )))
        }
    }

    /// Validates a unit's chunk and merges it. A rejected chunk counts
    /// against the worker that names itself in `worker` (never against a
    /// lease holder that may not have sent it); a full disk pauses the job.
    /// Blocks.
    pub fn upload(&self, id: &str, unit: u32, bytes: &[u8], worker: Option<&str>) -> Result<Uploaded, OpError> {
        let entry = self.find(id)?;
        if entry.phase() == Phase::Cancelled {
            return Err(OpError::Conflict(format!("job {id} is cancelled")));
        }
        self.counters.chunk_bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        let ingest = match entry.store.ingest(unit, bytes) {
            Ok(ingest) => ingest,
            Err(e) => return Err(self.refused(&entry, unit, worker, e)),
        };
        if entry.resume() {
            tracing::info!(job = %id, "a write succeeded; job resumed");
        }
        self.leases.lock().expect("lock").release_unit(id, unit);
        let status = match ingest {
            Ingest::Merged => {
                self.counters.chunks_merged.fetch_add(1, Ordering::Relaxed);
                entry.note_merge();
                UploadStatus::Merged
            }
            Ingest::Duplicate => {
                self.counters.chunks_duplicate.fetch_add(1, Ordering::Relaxed);
                UploadStatus::Duplicate
            }
        };
        let completed = (ingest == Ingest::Merged && entry.begin_finalizing()).then(|| {
            tracing::info!(job = %id, "all units merged; finalising");
            entry.clone()
        });
        Ok(Uploaded { status, completed })
    }

    fn refused(&self, entry: &JobEntry, unit: u32, worker: Option<&str>, e: StoreError) -> OpError {
        let id = &entry.store.job.id;
        if e.is_client_error() {
            self.counters.chunks_rejected.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(job = %id, unit, error = %e, "chunk rejected");
            if let (StoreError::Chunk(_), Some(worker)) = (&e, worker.filter(|w| !w.is_empty() && w.len() <= 256)) {
                if self.leases.lock().expect("lock").record_failure(id, unit, worker, &e.to_string()) {
                    tracing::warn!(job = %id, worker = %worker, "worker blocked for this job after repeated rejected uploads");
                }
            }
            OpError::Store(e)
        } else if e.is_disk_full() {
            self.counters.disk_full.fetch_add(1, Ordering::Relaxed);
            tracing::error!(job = %id, unit, error = %e, "data disk full; job paused until space is freed");
            entry.pause("the data disk is full; uploads are refused until space is freed".into(), Instant::now());
            OpError::DiskFull(format!(
                "the coordinator's data disk is full; job {id} is paused and this upload can be retried once space \
                 is freed"
            ))
        } else {
            OpError::Store(e)
        }
    }

    /// The early preview PNG of what is merged so far; `None` before the first unit. Blocks.
    pub fn preview(&self, id: &str) -> Result<Option<Vec<u8>>, OpError> {
        let entry = self.find(id)?;
        Ok(preview_png(&entry.store)?)
    }

    /// The output directory of a done job.
    pub fn output_dir(&self, id: &str) -> Result<PathBuf, OpError> {
        let entry = self.find(id)?;
        match entry.phase() {
            Phase::Done => Ok(entry.store.out_dir()),
            phase => Err(OpError::Conflict(format!("job {id} is {phase}, not done; its outputs do not exist yet"))),
        }
    }

    /// The files of a done job's outputs. Blocks.
    pub fn outputs(&self, id: &str) -> Result<OutputList, OpError> {
        let root = self.output_dir(id)?;
        Ok(OutputList { files: crate::store::list_regular_files(&root) })
    }

    /// A snapshot of the gauges `/metrics` shows.
    pub fn lease_gauges(&self) -> (usize, u64) {
        let l = self.leases.lock().expect("lock");
        (l.active(), l.expired_total())
    }
}
