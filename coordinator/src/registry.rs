//! The coordinator's jobs in queue order, each with its phase, rebuilt from the store on start.

use crate::finalize::{ExrPrecision, finalize, find_ffmpeg, write_render_record};
use crate::job::JobSpec;
use crate::leases::BlockedWorker;

use crate::store::{JobStore, Store, StoreError};
use serde::Serialize;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

/// How often a paused job hands out one lease to probe whether its disk has
/// room again (workers holding a traced unit also retry their uploads).
pub const PAUSE_PROBE_INTERVAL: Duration = Duration::from_secs(5);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Units are being traced.
    Rendering,
    /// The data disk is full: uploads are refused (507) and no units are
    /// leased but a probe; rendering resumes by itself after the next upload
    /// that fits.
    Paused,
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
    /// Why the job is paused, and when it may lease its next probe unit.
    paused: Option<(String, Instant)>,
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
    /// Why the job is paused (phase `paused`), e.g. the data disk is full.
    pub paused_reason: Option<String>,
    /// Workers this job no longer leases to, with the reason.
    pub blocked_workers: Vec<BlockedWorker>,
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
        JobEntry {
            store,
            state: Mutex::new(EntryState { phase, error: None, merged_here: 0, first_merge: None, paused: None }),
        }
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
            paused_reason: state.paused.as_ref().map(|(reason, _)| reason.clone()),
            blocked_workers: Vec::new(),
        }
    }

    pub fn note_merge(&self) {
        let mut state = self.state.lock().expect("lock");
        state.merged_here += 1;
        state.first_merge.get_or_insert_with(Instant::now);
    }

    /// The store could not write (disk full): stop leasing this job's units
    /// until a write succeeds. Returns true if this call paused it.
    pub fn pause(&self, reason: String, now: Instant) -> bool {
        let mut state = self.state.lock().expect("lock");
        match state.phase {
            Phase::Rendering => {
                state.phase = Phase::Paused;
                state.paused = Some((reason, now + PAUSE_PROBE_INTERVAL));
                true
            }
            Phase::Paused => {
                if let Some((r, _)) = state.paused.as_mut() {
                    *r = reason;
                }
                false
            }
            _ => false,
        }
    }

    /// A write succeeded: a paused job renders again. Returns true if it was paused.
    pub fn resume(&self) -> bool {
        let mut state = self.state.lock().expect("lock");
        if state.phase == Phase::Paused {
            state.phase = Phase::Rendering;
            state.paused = None;
            true
        } else {
            false
        }
    }

    /// Whether a unit of this job may be leased at `now`: while rendering,
    /// always; while paused, once per [`PAUSE_PROBE_INTERVAL`].
    pub fn leasable(&self, now: Instant) -> bool {
        let mut state = self.state.lock().expect("lock");
        match state.phase {
            Phase::Rendering => true,
            Phase::Paused => match state.paused.as_mut() {
                Some((_, probe_at)) if *probe_at <= now => {
                    *probe_at = now + PAUSE_PROBE_INTERVAL;
                    true
                }
                _ => false,
            },
            _ => false,
        }
    }

    /// Moves a complete rendering job to Finalizing; true if this call did
    /// (so exactly one caller runs the finalisation).
    pub fn begin_finalizing(&self) -> bool {
        let mut state = self.state.lock().expect("lock");
        if matches!(state.phase, Phase::Rendering | Phase::Paused) && self.store.is_complete() {
            state.paused = None;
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
        if matches!(state.phase, Phase::Rendering | Phase::Paused) {
            self.store.cancel()?;
            state.paused = None;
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
        jobs.sort_by_key(|j| (j.store.created_unix_ms, j.store.queue_seq, j.store.job.id.clone()));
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
        let seq = jobs.iter().map(|j| j.store.queue_seq).max().map_or(1, |s| s + 1);
        let entry = Arc::new(JobEntry::new(self.store.create_job_queued(spec, seq)?));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> JobSpec {
        let mut spec = JobSpec { tile: 8, batch_spp: Some(1), ..Default::default() };
        spec.settings.width = 8;
        spec.settings.height = 8;
        spec.settings.spp = 2;
        spec.settings.bins = 4;
        spec
    }

    #[test]
    fn a_paused_job_leases_one_probe_per_interval_and_resumes_on_a_write() {
        let dir = std::env::temp_dir().join(format!("lux-registry-pause-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let registry = Registry::open(Store::open(&dir).expect("store")).expect("registry");
        let (entry, _) = registry.create(&tiny()).expect("job");
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        assert!(entry.leasable(t0));
        assert!(entry.pause("disk full".into(), t0));
        assert!(!entry.pause("still full".into(), t0 + ms(1)), "already paused");
        assert_eq!(entry.phase(), Phase::Paused);
        assert_eq!(entry.status().paused_reason.as_deref(), Some("still full"));
        assert!(!entry.leasable(t0));
        assert!(!entry.leasable(t0 + PAUSE_PROBE_INTERVAL - ms(1)));
        assert!(entry.leasable(t0 + PAUSE_PROBE_INTERVAL), "one probe lease after the interval");
        assert!(!entry.leasable(t0 + PAUSE_PROBE_INTERVAL + ms(1)), "only one");
        assert!(entry.leasable(t0 + PAUSE_PROBE_INTERVAL * 2));
        assert!(entry.resume());
        assert!(!entry.resume());
        assert_eq!(entry.phase(), Phase::Rendering);
        assert_eq!(entry.status().paused_reason, None);
        assert!(entry.leasable(t0));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn queue_order_survives_a_reopen_when_jobs_share_a_millisecond() {
        let dir = std::env::temp_dir().join(format!("lux-registry-order-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let registry = Registry::open(Store::open(&dir).expect("store")).expect("registry");
        let ids: Vec<String> = (0..20)
            .map(|seed| {
                let mut spec = tiny();
                spec.settings.seed = seed;
                registry.create(&spec).expect("job").0.store.job.id.clone()
            })
            .collect();
        // Make every job share one creation millisecond (fast disks do), so
        // only the recorded queue position can keep the order.
        for id in &ids {
            let path = dir.join("jobs").join(id).join("job.json");
            let mut record: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&path).expect("record")).expect("json");
            record["created_unix_ms"] = 1.into();
            std::fs::write(&path, serde_json::to_vec(&record).expect("json")).expect("write");
        }
        let reopened = Registry::open(Store::open(&dir).expect("store")).expect("registry");
        let order: Vec<String> = reopened.list().iter().map(|j| j.store.job.id.clone()).collect();
        assert_eq!(order, ids);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
