//! The coordinator's jobs in queue order, each with its phase, rebuilt from the store on start.

use crate::finalize::{ExrPrecision, finalize, find_ffmpeg, write_render_record};
use crate::job::JobSpec;

use crate::store::{JobStore, Store, StoreError};
use serde::Serialize;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Units are being traced.
    Rendering,
    /// Every unit is merged; outputs are being written.
    Finalizing,
    Done,
    Failed,
    Cancelled,
}

#[derive(Debug)]
struct EntryState {
    phase: Phase,
    error: Option<String>,
    /// Units merged by this process, and when the first was, for the ETA.
    merged_here: u64,
    first_merge: Option<Instant>,
}

/// One job: its store and its phase.
#[derive(Debug)]
pub struct JobEntry {
    pub store: JobStore,
    state: Mutex<EntryState>,
}

/// What `GET /v1/jobs/{id}` answers.
#[derive(Debug, Clone, Serialize)]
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
}

impl JobEntry {
    fn new(store: JobStore) -> JobEntry {
        let phase = if store.is_cancelled() {
            Phase::Cancelled
        } else if store.out_dir().join("render.json").exists() {
            Phase::Done
        } else if store.is_complete() {
            Phase::Finalizing
        } else {
            Phase::Rendering
        };
        JobEntry { store, state: Mutex::new(EntryState { phase, error: None, merged_here: 0, first_merge: None }) }
    }

    pub fn phase(&self) -> Phase {
        self.state.lock().expect("lock").phase
    }

    pub fn status(&self) -> JobStatus {
        let state = self.state.lock().expect("lock");
        let (done, total) = self.store.progress();
        let eta_seconds = match (state.phase, state.first_merge) {
            (Phase::Rendering, Some(first)) if state.merged_here > 1 => {
                let rate = state.merged_here as f64 / first.elapsed().as_secs_f64().max(1e-3);
                Some((total - done) as f64 / rate)
            }
            _ => None,
        };
        JobStatus {
            id: self.store.job.id.clone(),
            phase: state.phase,
            units_done: done,
            units_total: total,
            progress: if total == 0 { 1.0 } else { done as f64 / total as f64 },
            spp_done: self.store.complete_spp(),
            spp_total: self.store.job.settings.spp(),
            eta_seconds,
            created_unix_ms: self.store.created_unix_ms,
            error: state.error.clone(),
        }
    }

    pub fn note_merge(&self) {
        let mut state = self.state.lock().expect("lock");
        state.merged_here += 1;
        state.first_merge.get_or_insert_with(Instant::now);
    }

    /// Moves a complete rendering job to Finalizing; true if this call did
    /// (so exactly one caller runs the finalisation).
    pub fn begin_finalizing(&self) -> bool {
        let mut state = self.state.lock().expect("lock");
        if state.phase == Phase::Rendering && self.store.is_complete() {
            state.phase = Phase::Finalizing;
            true
        } else {
            false
        }
    }

    /// Writes the outputs (blocking; run it off the async runtime).
    pub fn finalize(&self, precision: ExrPrecision) {
        let started = Instant::now();
        let out = self.store.out_dir();
        let result = finalize(&self.store, &out, precision, find_ffmpeg().is_some()).and_then(|report| {
            write_render_record(
                &out,
                &self.store,
                &report,
                serde_json::json!({ "timings": { "finalize_seconds": started.elapsed().as_secs_f64() } }),
            )
        });
        let mut state = self.state.lock().expect("lock");
        match result {
            Ok(()) => {
                tracing::info!(job = %self.store.job.id, seconds = started.elapsed().as_secs_f64(), "job finalised");
                state.phase = Phase::Done;
            }
            Err(e) => {
                tracing::error!(job = %self.store.job.id, error = %e, "finalisation failed");
                state.phase = Phase::Failed;
                state.error = Some(format!("finalisation failed: {e}"));
            }
        }
    }

    pub fn cancel(&self) -> Result<(), StoreError> {
        let mut state = self.state.lock().expect("lock");
        if matches!(state.phase, Phase::Rendering) {
            self.store.cancel()?;
            state.phase = Phase::Cancelled;
        }
        Ok(())
    }
}

/// All jobs, oldest first (the lease queue order).
#[derive(Debug)]
pub struct Registry {
    store: Store,
    jobs: RwLock<Vec<Arc<JobEntry>>>,
}

impl Registry {
    /// Loads every job in the store.
    pub fn open(store: Store) -> Result<Registry, StoreError> {
        let mut jobs = Vec::new();
        for id in store.job_ids()? {
            jobs.push(Arc::new(JobEntry::new(store.open_job(&id)?)));
        }
        jobs.sort_by_key(|j| (j.store.created_unix_ms, j.store.job.id.clone()));
        Ok(Registry { store, jobs: RwLock::new(jobs) })
    }

    /// Creates a job, or returns the existing one with the same spec (`false`).
    pub fn create(&self, spec: &JobSpec) -> Result<(Arc<JobEntry>, bool), StoreError> {
        let id = crate::job::Job::new(spec)?.id;
        if let Some(existing) = self.get(&id) {
            return Ok((existing, false));
        }
        let mut jobs = self.jobs.write().expect("lock");
        if let Some(existing) = jobs.iter().find(|j| j.store.job.id == id) {
            return Ok((existing.clone(), false));
        }
        let entry = Arc::new(JobEntry::new(self.store.create_job(spec)?));
        jobs.push(entry.clone());
        Ok((entry, true))
    }

    pub fn get(&self, id: &str) -> Option<Arc<JobEntry>> {
        self.jobs.read().expect("lock").iter().find(|j| j.store.job.id == id).cloned()
    }

    pub fn list(&self) -> Vec<Arc<JobEntry>> {
        self.jobs.read().expect("lock").clone()
    }
}
