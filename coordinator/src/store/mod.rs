//! The data directory: jobs, their time-bin-sharded accumulators, atomic writes and recovery.
//!
//! ```text
//! DATA/jobs/<id>/job.json                   the job record (only its priority is rewritten)
//! DATA/jobs/<id>/acc/s<shard>/t<tile>.acc   one accumulator per (shard, tile)
//! DATA/jobs/<id>/units/t<tile>/u<unit>.exr  an upload kept as it came, until folded into its tile's accumulators
//! DATA/jobs/<id>/cancelled                  present once cancelled
//! ```
//!
//! Every file is written to a temporary name, fsynced, and renamed into
//! place, so a crash leaves either the old or the new accumulator, never a
//! half-merged one. Each
//! accumulator lists the units merged into it, so a unit is merged into a
//! shard at most once even if it is uploaded twice or the process dies
//! between shards; on open, a job's progress is rebuilt from those lists.

mod accumulator;
mod assets;
mod files;
mod job_store;
pub mod lock;
mod manage;

pub use accumulator::{Accumulator, AccumulatorError, AccumulatorHeader};
pub use assets::{StoreAssets, is_hash};
pub use files::{atomic_write, is_disk_full, list_regular_files, replace_file, sync_outputs, write_output};
pub use job_store::{Ingest, JobStore};
pub use manage::disk_bytes;

use crate::job::{Job, JobError, JobSpec};
use files::io;
use lux_common::chunk::ChunkError;
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::PathBuf;

/// Default memory budget for one full-frame shard (W × H × bins-per-shard × 3 × f64).
pub const DEFAULT_SHARD_BUDGET_BYTES: u64 = 256 << 20;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{0}")]
    InvalidJob(#[from] JobError),
    #[error("job {0} not found")]
    UnknownJob(String),
    #[error("unit {unit} is not in job {job} (which has {units} units)")]
    UnknownUnit { job: String, unit: u32, units: usize },
    #[error("job {0} is cancelled")]
    Cancelled(String),
    #[error("chunk rejected: {0}")]
    Chunk(#[from] ChunkError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Accumulator { path: PathBuf, source: AccumulatorError },
    #[error("{path}: kept upload is unreadable: {source}")]
    KeptChunk { path: PathBuf, source: ChunkError },
    #[error("{path}: does not belong to this job or tile")]
    ForeignAccumulator { path: PathBuf },
    #[error("{path}: job record is unreadable: {reason}")]
    Record { path: PathBuf, reason: String },
    #[error("writing tile {tile}'s sums from memory: {reason}")]
    Checkpoint { tile: usize, reason: String },
}

impl StoreError {
    /// Whether the data directory's file system is out of space (or quota),
    /// which clears once space is freed: the job pauses instead of failing.
    pub fn is_disk_full(&self) -> bool {
        match self {
            StoreError::Io { source, .. } => is_disk_full(source),
            _ => false,
        }
    }

    /// Whether the request was at fault (a 4xx), as opposed to the store.
    pub fn is_client_error(&self) -> bool {
        matches!(
            self,
            StoreError::InvalidJob(_)
                | StoreError::UnknownJob(_)
                | StoreError::UnknownUnit { .. }
                | StoreError::Cancelled(_)
                | StoreError::Chunk(_)
        )
    }
}

/// What is stored about a job besides its accumulators.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct JobRecord {
    pub(crate) spec: JobSpec,
    /// Bins per shard, fixed at creation (the accumulator files depend on it).
    pub(crate) shard_bins: u32,
    /// Creation time, milliseconds since the Unix epoch (orders the queue).
    #[serde(default)]
    pub(crate) created_unix_ms: u64,
    /// Place in the queue among jobs created in the same millisecond (the
    /// registry's submission order, so a restart keeps the order).
    #[serde(default)]
    pub(crate) queue_seq: u64,
    /// Lease order: higher first, submission order within a priority. The
    /// one field rewritten after creation (records before it read as 0).
    #[serde(default)]
    pub(crate) priority: i64,
}

/// The data directory.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
    shard_budget_bytes: u64,
}

impl Store {
    pub fn open(root: impl Into<PathBuf>) -> Result<Store, StoreError> {
        Store::with_shard_budget(root, DEFAULT_SHARD_BUDGET_BYTES)
    }

    pub fn with_shard_budget(root: impl Into<PathBuf>, shard_budget_bytes: u64) -> Result<Store, StoreError> {
        let root = root.into();
        let jobs = root.join("jobs");
        fs::create_dir_all(&jobs).map_err(io(&jobs))?;
        Ok(Store { root, shard_budget_bytes })
    }

    /// The data directory's mesh files, by hash.
    pub fn assets(&self) -> StoreAssets {
        StoreAssets::of_root(&self.root)
    }

    /// The data directory.
    pub fn root(&self) -> &std::path::Path {
        &self.root
    }

    /// Memory budget of one full-frame shard of a new job.
    pub fn shard_budget_bytes(&self) -> u64 {
        self.shard_budget_bytes
    }

    fn job_dir(&self, id: &str) -> PathBuf {
        self.root.join("jobs").join(id)
    }

    /// Creates the job, or opens it if the same spec was submitted before.
    pub fn create_job(&self, spec: &JobSpec) -> Result<JobStore, StoreError> {
        self.create_job_queued(spec, 0)
    }

    /// As [`Store::create_job`], recording the job's place in the queue.
    pub fn create_job_queued(&self, spec: &JobSpec, queue_seq: u64) -> Result<JobStore, StoreError> {
        self.create_job_with(spec, queue_seq, 0)
    }

    /// As [`Store::create_job_queued`], with the priority a new job starts at
    /// (an existing job keeps its own).
    pub fn create_job_with(&self, spec: &JobSpec, queue_seq: u64, priority: i64) -> Result<JobStore, StoreError> {
        let job = Job::with_assets(spec, &self.assets())?;
        let dir = self.job_dir(&job.id);
        let record_path = dir.join("job.json");
        if !record_path.exists() {
            let (w, h, bins) = (job.settings.width(), job.settings.height(), job.settings.bins().count());
            let shard_bins = lux_common::budget::shard_bins_for(w, h, bins, self.shard_budget_bytes);
            let created_unix_ms =
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
            let record = JobRecord { spec: spec.clone(), shard_bins, created_unix_ms, queue_seq, priority };
            atomic_write(&record_path, &serde_json::to_vec_pretty(&record).expect("a record serialises"))?;
        }
        JobStore::open(dir)
    }

    /// Opens an existing job.
    pub fn open_job(&self, id: &str) -> Result<JobStore, StoreError> {
        // Ids are hex hashes; anything else cannot name a job (and cannot escape the directory).
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(StoreError::UnknownJob(id.to_string()));
        }
        let dir = self.job_dir(id);
        if !dir.join("job.json").exists() {
            return Err(StoreError::UnknownJob(id.to_string()));
        }
        JobStore::open(dir)
    }

    /// Every job in the directory, oldest id first.
    pub fn job_ids(&self) -> Result<Vec<String>, StoreError> {
        let jobs = self.root.join("jobs");
        let mut ids: Vec<String> = fs::read_dir(&jobs)
            .map_err(io(&jobs))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().join("job.json").exists())
            .filter_map(|e| e.file_name().to_str().map(String::from))
            .collect();
        ids.sort();
        Ok(ids)
    }
}
