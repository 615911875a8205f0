//! The JSON bodies of `/v1`, requests and answers, as both ends read and write them.

use lux_common::job::Unit;
use serde::{Deserialize, Serialize};

/// Longest worker name, in characters (as the OpenAPI document's `maxLength` counts).
pub const MAX_WORKER_NAME_CHARS: usize = 256;

/// `POST /v1/leases` body.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// A name for logs and metrics (host name, pod name).
    pub worker: String,
    /// Memory the worker may use for one unit, bytes; the coordinator
    /// leases only units that need no more. Absent (older workers): any unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_bytes: Option<u64>,
    /// Tracing threads the worker runs (for logs; every unit runs on any count).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<u32>,
}

impl LeaseRequest {
    /// A request from `worker` that states no capacity.
    pub fn named(worker: impl Into<String>) -> LeaseRequest {
        LeaseRequest { worker: worker.into(), memory_bytes: None, threads: None }
    }
}

/// `POST /v1/leases` answer when there is work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaseGrant {
    pub lease_id: String,
    pub job_id: String,
    pub unit: Unit,
    /// Bins per part of the EXR chunk to upload.
    pub shard_bins: u32,
    /// Seconds the lease lives without a heartbeat.
    pub ttl_seconds: f64,
}

/// `PUT /v1/jobs/{id}/units/{unit}` answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UploadStatus {
    /// The unit's samples are now in the job's volume.
    Merged,
    /// The unit was already merged; nothing changed.
    Duplicate,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UploadReply {
    pub status: UploadStatus,
}

/// Every error answer: a message a person can act on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorBody {
    pub error: String,
}

/// A job's phase, as the API names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Units are being traced.
    Rendering,
    /// The data disk is full: uploads are refused (507) and no units are
    /// leased but a probe; rendering resumes by itself after the next upload
    /// that fits. A complete job whose finalisation found the disk full is
    /// paused too, and finalised again once space is freed.
    Paused,
    /// Every unit is merged; outputs are being written.
    Finalizing,
    Done,
    Failed,
    Cancelled,
}

impl Phase {
    /// The name the API uses (`rendering`, `done`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Rendering => "rendering",
            Phase::Paused => "paused",
            Phase::Finalizing => "finalizing",
            Phase::Done => "done",
            Phase::Failed => "failed",
            Phase::Cancelled => "cancelled",
        }
    }

    /// Every phase, in the order of a job's life.
    pub const ALL: [Phase; 6] =
        [Phase::Rendering, Phase::Paused, Phase::Finalizing, Phase::Done, Phase::Failed, Phase::Cancelled];
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A worker a job stopped leasing to, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockedWorker {
    pub worker: String,
    /// Rejected uploads of this worker for this job.
    pub failures: u32,
    /// The last rejection's message.
    pub reason: String,
}

/// `GET /v1/jobs/{id}` answer (also `POST /v1/jobs`, the cancel answer, and each item of `GET /v1/jobs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobStatus {
    pub id: String,
    pub phase: Phase,
    pub units_done: usize,
    pub units_total: usize,
    /// Fraction of units merged, 0..=1.
    pub progress: f64,
    /// Samples per pixel merged for every pixel (whole batches).
    pub spp_done: u64,
    pub spp_total: u64,
    /// Seconds to go at this coordinator's merge rate so far; absent until it is known.
    pub eta_seconds: Option<f64>,
    pub created_unix_ms: u64,
    pub error: Option<String>,
    /// Why the job is paused (phase `paused`), e.g. the data disk is full.
    pub paused_reason: Option<String>,
    /// Workers this job no longer leases to, with the reason.
    pub blocked_workers: Vec<BlockedWorker>,
    /// Lease order: higher first, submission order within a priority.
    #[serde(default)]
    pub priority: i64,
}

/// `POST /v1/leases/{lease}/fail` body: the worker cannot trace its unit
/// (it could not allocate the tile histogram, say). The lease ends at once
/// and counts as a loss of the unit towards its quarantine.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseFailure {
    /// What went wrong, for the log and the job's failure reason.
    pub reason: String,
}

/// `POST /v1/leases/{lease}/heartbeat` answer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeartbeatReply {
    /// Seconds the lease now lives without another heartbeat.
    pub ttl_seconds: f64,
}

/// `GET /v1/jobs/{id}/outputs` answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputList {
    /// Paths relative to the job's output directory, `/`-separated, sorted.
    pub files: Vec<String>,
}

/// `PUT /v1/assets/{sha256}` answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AssetStored {
    pub sha256: String,
    pub bytes: u64,
    /// False when the coordinator already had it (nothing was written).
    pub created: bool,
}

/// `POST /v1/jobs/{id}/priority` body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorityRequest {
    /// Higher is leased first; jobs of equal priority go in submission order.
    pub priority: i64,
}

/// `DELETE /v1/jobs/{id}` answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Deleted {
    pub id: String,
    /// Bytes the job's store (accumulators and outputs) held on the data disk.
    pub freed_bytes: u64,
}

/// `GET /v1/jobs/{id}/energy` answer: the energy curve of what is merged so
/// far (each tile's sums divided by the samples it holds, as the early preview does).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveEnergy {
    pub units_done: usize,
    pub units_total: usize,
    /// Start of bin 0, picoseconds.
    pub t0_ps: f64,
    /// Width of one bin, picoseconds.
    pub dt_ps: f64,
    /// Per bin: luminance summed over the frame (the finished job's `energy_curve`, estimated).
    pub energy: Vec<f64>,
    /// The bin with the most energy, absent until a unit is merged.
    pub brightest_bin: Option<u32>,
}

/// One lease a worker holds, in `GET /v1/workers`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerLease {
    pub lease: String,
    pub job: String,
    pub unit: u32,
    /// Seconds since the lease was granted or last renewed.
    pub heartbeat_age_s: f64,
    /// Seconds until the lease expires without a heartbeat.
    pub expires_in_s: f64,
}

/// A job that no longer leases to a worker, in `GET /v1/workers`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerBlock {
    pub job: String,
    /// Rejected uploads of this worker for this job.
    pub failures: u32,
    /// The last rejection's message.
    pub reason: String,
}

/// `GET /v1/workers` item: a worker this coordinator knows of (it holds a
/// lease or is blocked by a job; workers are stateless, so an idle one is not known).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkerView {
    pub worker: String,
    pub leases: Vec<WorkerLease>,
    pub blocked: Vec<WorkerBlock>,
}
