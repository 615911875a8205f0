//! The coordinator's state and its operations: every job, lease and upload goes through [`Coordinator`].
//!
//! HTTP handlers and the local render call these methods and nothing
//! below them, so a rule (when a job is complete, what an upload counts
//! against) is written once. Methods that touch the disk block: the service
//! calls them off the async runtime.

pub mod admission;
pub mod blocked;
mod counters;
pub mod entry;
pub mod leases;
mod manage;
pub mod quarantine;
pub mod registry;
mod retention;

pub use counters::Counters;
pub use entry::{JobEntry, PAUSE_PROBE_INTERVAL};
pub use manage::Submitted;
pub use registry::Registry;

use crate::finalize::live::MAX_PREVIEW_WIDTH;
use crate::finalize::{ExrPrecision, preview_png};
use crate::job::JobSpec;
use crate::store::{Ingest, JobStore, StoreError, is_hash};
use leases::LeaseTable;
use lux_api::wire::{
    AssetStored, HeartbeatReply, JobStatus, LeaseGrant, LiveEnergy, MAX_WORKER_NAME_CHARS, OutputList, Phase,
    UploadStatus, WorkerBlock, WorkerLease, WorkerView,
};
use lux_common::histogram::TileHistogram;
use lux_common::mesh::{MeshData, MeshFormat};
use lux_common::scene::sha256_hex;
use quarantine::LossLedger;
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
    /// Memory one unit may need; a job whose units need more is refused.
    pub unit_memory_budget_bytes: u64,
    /// Distinct workers whose leases of one unit end with no upload before
    /// the unit is quarantined and its job fails.
    pub quarantine_after: u32,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        CoordinatorConfig {
            lease_ttl: Duration::from_secs(30),
            max_failures: 3,
            exr_precision: ExrPrecision::Float,
            unit_memory_budget_bytes: lux_common::budget::DEFAULT_UNIT_MEMORY_BUDGET_BYTES,
            quarantine_after: quarantine::DEFAULT_QUARANTINE_AFTER,
        }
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
    /// The job cannot run within this coordinator's limits (memory per
    /// unit, finalisation, disk); the message has the numbers.
    #[error("{0}")]
    Refused(String),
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
    losses: Mutex<LossLedger>,
    counters: Counters,
    config: CoordinatorConfig,
}

impl Coordinator {
    pub fn new(registry: Registry, config: CoordinatorConfig) -> Coordinator {
        // Lease ids carry the start time, so they stay unique across restarts.
        let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
        let mut leases = LeaseTable::with_max_failures(config.lease_ttl, format!("{started:x}"), config.max_failures);
        match blocked::load(registry.store().root()) {
            // Records of jobs deleted meanwhile are dropped with the next save.
            Ok(records) => {
                leases.restore_failures(records.into_iter().filter(|r| registry.get(&r.job).is_some()).collect())
            }
            // Losing the list only lets a bad worker fail again up to --max-failures times.
            Err(e) => tracing::error!(error = %e, "blocked-worker list unreadable; starting with none"),
        }
        Coordinator {
            registry,
            leases: Mutex::new(leases),
            losses: Mutex::new(LossLedger::new(config.quarantine_after)),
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

    /// Jobs paused because finalisation found the data disk full, for which
    /// space was freed since: each is now finalising and the caller
    /// finalises it again. Blocks (reads the disk's free space).
    pub fn finalizations_to_retry(&self) -> Vec<Arc<JobEntry>> {
        let waiting = self.registry.list().into_iter().filter(|e| e.waits_to_finalize());
        waiting
            .filter(|e| e.retry_finalizing(entry::free_bytes(e.store.dir())))
            .inspect(|e| tracing::info!(job = %e.store.job.id, "space was freed; finalising again"))
            .collect()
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

    /// Creates a job (true) or finds the one with the same spec (false);
    /// see [`Coordinator::submit_with`]. Blocks.
    pub fn submit(&self, spec: &JobSpec) -> Result<(Arc<JobEntry>, bool), OpError> {
        let submitted = self.submit_with(spec, None)?;
        Ok((submitted.entry, submitted.created))
    }

    /// Refuses a new job that does not fit (a job already here is never refused).
    fn admit(&self, spec: &JobSpec) -> Result<(), OpError> {
        if self.registry.get(&crate::job::Job::id_of(spec)).is_some() {
            return Ok(());
        }
        admission::admit(spec, &self.admission_limits(), self.registry.store().root(), &self.registry.store().assets())
            .map_err(|reason| {
                tracing::warn!(%reason, "job refused");
                OpError::Refused(reason)
            })
    }

    /// What a new job is admitted against.
    pub fn admission_limits(&self) -> admission::AdmissionLimits {
        admission::AdmissionLimits {
            unit_memory_budget_bytes: self.config.unit_memory_budget_bytes,
            shard_budget_bytes: self.registry.store().shard_budget_bytes(),
        }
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
        self.release_job(id);
        self.losses.lock().expect("lock").forget_job(id);
        Ok(self.status_of(&entry))
    }

    /// The next unit for `worker`: the oldest job first, skipping jobs that
    /// blocked it and units already leased.
    pub fn lease(&self, worker: &str, now: Instant) -> Result<Option<LeaseGrant>, OpError> {
        self.lease_within(worker, None, now)
    }

    /// As [`Coordinator::lease`] for a worker that may use `memory_bytes`
    /// for a unit: jobs whose units need more are skipped, so they wait for
    /// a bigger worker instead of killing this one.
    pub fn lease_within(
        &self,
        worker: &str,
        memory_bytes: Option<u64>,
        now: Instant,
    ) -> Result<Option<LeaseGrant>, OpError> {
        let chars = worker.chars().count();
        if chars == 0 || chars > MAX_WORKER_NAME_CHARS {
            return Err(OpError::Unprocessable(format!(
                "worker: must be 1 to {MAX_WORKER_NAME_CHARS} characters, got {chars}"
            )));
        }
        let mut leases = self.leases.lock().expect("lock");
        for lost in leases.expire_leases(now) {
            self.lost(&mut leases, &lost.job, lost.unit.index, &lost.worker);
        }
        for entry in self.registry.list() {
            let job = &entry.store.job.id;
            if leases.is_blocked(job, worker) || !entry.leasable(now) {
                continue;
            }
            if memory_bytes.is_some_and(|m| self.unit_memory_bytes(&entry) > m) {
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

    /// The worker holding `lease` cannot trace its unit (`reason`): the
    /// lease ends now and counts as a loss of the unit (see `quarantine`).
    pub fn lease_failed(&self, lease: &str, reason: &str) -> Result<(), OpError> {
        let mut leases = self.leases.lock().expect("lock");
        let Some(l) = leases.take(lease) else {
            return Err(OpError::NotFound(format!("lease {lease} is unknown or expired")));
        };
        let reason: String = reason.chars().take(1000).collect();
        tracing::warn!(job = %l.job, unit = l.unit.index, worker = %l.worker, %reason, "worker cannot trace its unit");
        self.lost(&mut leases, &l.job, l.unit.index, &l.worker);
        Ok(())
    }

    /// Validates a unit's chunk and merges it. A rejected chunk counts
    /// against the worker that names itself in `worker` (never against a
    /// lease holder that may not have sent it); a full disk pauses the job.
    /// Blocks.
    pub fn upload(&self, id: &str, unit: u32, bytes: &[u8], worker: Option<&str>) -> Result<Uploaded, OpError> {
        self.merge_with(id, unit, worker, |store| {
            self.counters.chunk_bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
            store.ingest(unit, bytes)
        })
    }

    /// A unit traced in this process (`lux render`), merged as its upload
    /// would be but without encoding and decoding a chunk; `hist` is left
    /// rounded as the store added it. Blocks.
    pub fn merge_traced(&self, id: &str, unit: u32, hist: &mut TileHistogram) -> Result<Uploaded, OpError> {
        self.merge_with(id, unit, None, |store| store.merge_traced(unit, hist))
    }

    /// What an upload does around the store's merge: refusals, progress,
    /// the unit's lease and losses, counters, and completion.
    fn merge_with(
        &self,
        id: &str,
        unit: u32,
        worker: Option<&str>,
        merge: impl FnOnce(&JobStore) -> Result<Ingest, StoreError>,
    ) -> Result<Uploaded, OpError> {
        let entry = self.find(id)?;
        if entry.phase() == Phase::Cancelled {
            return Err(OpError::Conflict(format!("job {id} is cancelled")));
        }
        let ingest = match merge(&entry.store) {
            Ok(ingest) => ingest,
            Err(e) => return Err(self.refused(&entry, unit, worker, e)),
        };
        if entry.resume() {
            tracing::info!(job = %id, "a write succeeded; job resumed");
        }
        self.leases.lock().expect("lock").release_unit(id, unit);
        self.losses.lock().expect("lock").forget_unit(id, unit);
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

    /// Memory the job's largest unit needs in a worker.
    fn unit_memory_bytes(&self, entry: &JobEntry) -> u64 {
        let shard_budget = self.registry.store().shard_budget_bytes();
        lux_common::budget::JobRequirements::of(entry.store.job.valid(), shard_budget).unit_memory_bytes
    }

    /// `worker`'s lease of `unit` ended with no upload. The loss that makes
    /// the unit's count reach `quarantine_after` fails the job: its leases
    /// end and the queue moves on to the next job.
    fn lost(&self, leases: &mut LeaseTable, job: &str, unit: u32, worker: &str) {
        tracing::info!(job = %job, unit, worker = %worker, "lease ended with no upload");
        let Some(quarantined) = self.losses.lock().expect("lock").record(job, unit, worker) else { return };
        let reason = quarantined.reason();
        if self.registry.get(job).is_some_and(|entry| entry.fail(&reason)) {
            self.counters.units_quarantined.fetch_add(1, Ordering::Relaxed);
            tracing::error!(job = %job, unit, worker = %worker, %reason, "unit quarantined; job failed");
            if leases.release_job(job) {
                self.save_blocked(leases);
            }
            self.losses.lock().expect("lock").forget_job(job);
        }
    }

    fn refused(&self, entry: &JobEntry, unit: u32, worker: Option<&str>, e: StoreError) -> OpError {
        let id = &entry.store.job.id;
        if e.is_client_error() {
            self.counters.chunks_rejected.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(job = %id, unit, error = %e, "chunk rejected");
            if let (StoreError::Chunk(_), Some(worker)) =
                (&e, worker.filter(|w| !w.is_empty() && w.chars().count() <= MAX_WORKER_NAME_CHARS))
            {
                let mut leases = self.leases.lock().expect("lock");
                // Saved while the count still decides something: a worker
                // already blocked can go on sending garbage, and each save
                // fsyncs under the lease lock.
                let was_blocked = leases.is_blocked(id, worker);
                if leases.record_failure(id, unit, worker, &e.to_string()) {
                    tracing::warn!(job = %id, worker = %worker, "worker blocked for this job after repeated rejected uploads");
                }
                if !was_blocked {
                    self.save_blocked(&leases);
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

    /// Ends the job's leases and forgets its failing workers, on disk too.
    pub(super) fn release_job(&self, id: &str) {
        let mut leases = self.leases.lock().expect("lock");
        if leases.release_job(id) {
            self.save_blocked(&leases);
        }
    }

    /// Writes the blocked-worker list (called with the lease lock held, so
    /// saves happen in the order of the changes).
    fn save_blocked(&self, leases: &LeaseTable) {
        if let Err(e) = blocked::save(self.registry.store().root(), leases.failure_records()) {
            // The list in memory still holds; only a restart would forget it.
            tracing::error!(error = %e, "could not save the blocked-worker list");
        }
    }

    /// The early preview PNG of what is merged so far; `None` before the first unit. Blocks.
    pub fn preview(&self, id: &str) -> Result<Option<Vec<u8>>, OpError> {
        let entry = self.find(id)?;
        Ok(preview_png(&entry.store)?)
    }

    /// The energy curve of what job `id` has merged so far. Blocks.
    pub fn energy(&self, id: &str) -> Result<LiveEnergy, OpError> {
        let entry = self.find(id)?;
        let curve = entry.live.energy(&entry.store)?;
        let (units_done, units_total) = entry.store.progress();
        let bins = entry.store.job.settings.bins();
        Ok(LiveEnergy {
            units_done,
            units_total,
            t0_ps: bins.t0_s() * 1e12,
            dt_ps: bins.dt_s() * 1e12,
            energy: curve.energy,
            brightest_bin: curve.brightest_bin,
        })
    }

    /// A PNG of time bin `bin` of what job `id` has merged so far, at the
    /// job's one exposure, at most `max_width` pixels wide (clamped to
    /// [`MAX_PREVIEW_WIDTH`]); `None` until a unit is merged. Blocks.
    pub fn bin_preview(&self, id: &str, bin: u32, max_width: Option<u32>) -> Result<Option<Vec<u8>>, OpError> {
        let entry = self.find(id)?;
        let bins = entry.store.job.settings.bins().count();
        if bin >= bins {
            return Err(OpError::NotFound(format!("job {id} has bins 0..{bins}; there is no bin {bin}")));
        }
        let width = max_width.unwrap_or(MAX_PREVIEW_WIDTH).clamp(1, MAX_PREVIEW_WIDTH);
        Ok(entry.live.bin_png(&entry.store, bin, width)?)
    }

    /// The workers holding leases or blocked by a job, by name.
    pub fn workers(&self) -> Vec<WorkerView> {
        let now = Instant::now();
        let table = self.leases.lock().expect("lock");
        let ttl = table.ttl();
        let mut by_name: std::collections::BTreeMap<String, WorkerView> = Default::default();
        // Expired leases stay in the table until the next lease request purges them.
        for lease in table.leases().filter(|l| l.expires > now) {
            let left = lease.expires.saturating_duration_since(now);
            let w = by_name.entry(lease.worker.clone()).or_insert_with(|| WorkerView {
                worker: lease.worker.clone(),
                leases: Vec::new(),
                blocked: Vec::new(),
            });
            w.leases.push(WorkerLease {
                lease: lease.id.clone(),
                job: lease.job.clone(),
                unit: lease.unit.index,
                heartbeat_age_s: ttl.saturating_sub(left).as_secs_f64(),
                expires_in_s: left.as_secs_f64(),
            });
        }
        for (job, b) in table.blocked_everywhere() {
            let w = by_name.entry(b.worker.clone()).or_insert_with(|| WorkerView {
                worker: b.worker.clone(),
                leases: Vec::new(),
                blocked: Vec::new(),
            });
            w.blocked.push(WorkerBlock { job, failures: b.failures, reason: b.reason });
        }
        let mut out: Vec<WorkerView> = by_name.into_values().collect();
        for w in &mut out {
            w.leases.sort_by(|a, b| (&a.job, a.unit).cmp(&(&b.job, b.unit)));
            w.blocked.sort_by(|a, b| a.job.cmp(&b.job));
        }
        out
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

    /// Keeps a mesh file by its hash, which must be `sha256`. The bytes must
    /// read as an OBJ or a PLY mesh (indices in range, finite vertices), so a
    /// truncated or hostile file is refused and nothing is stored. Blocks.
    pub fn put_asset(&self, sha256: &str, bytes: &[u8]) -> Result<AssetStored, OpError> {
        if !is_hash(sha256) {
            return Err(OpError::NotFound(format!("{sha256:?} is not a SHA-256 (64 lowercase hex digits)")));
        }
        let actual = sha256_hex(bytes);
        if actual != sha256 {
            return Err(OpError::Unprocessable(format!("the body's SHA-256 is {actual}, the path names {sha256}")));
        }
        let obj = MeshData::read(MeshFormat::Obj, bytes);
        let ply = MeshData::read(MeshFormat::Ply, bytes);
        if let (Err(obj), Err(ply)) = (&obj, &ply) {
            return Err(OpError::Unprocessable(format!("not a readable mesh: as OBJ, {obj}; as PLY, {ply}")));
        }
        let (sha256, created) = self.registry.store().assets().put(bytes)?;
        tracing::info!(%sha256, bytes = bytes.len(), created, "mesh asset stored");
        Ok(AssetStored { sha256, bytes: bytes.len() as u64, created })
    }

    /// A stored mesh file's bytes. Blocks.
    pub fn asset(&self, sha256: &str) -> Result<Vec<u8>, OpError> {
        self.registry.store().assets().get(sha256).ok_or_else(|| OpError::NotFound(format!("no asset {sha256}")))
    }

    /// A snapshot of the gauges `/metrics` shows.
    pub fn lease_gauges(&self) -> (usize, u64) {
        let l = self.leases.lock().expect("lock");
        (l.active(), l.expired_total())
    }
}
