//! One job in the coordinator: its store and its phase, and the moves between phases.

use crate::finalize::{
    ExrPrecision, FinalReport, FinalizeError, KeptWhileTracing, MovieEncoder, finalize_from, write_render_record,
};
use crate::store::{JobStore, StoreError};
use lux_api::wire::{JobStatus, Phase};
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a paused job hands out one lease to probe whether its disk has
/// room again (workers holding a traced unit also retry their uploads), and
/// how often a job paused in finalisation checks for freed space.
pub const PAUSE_PROBE_INTERVAL: Duration = Duration::from_secs(5);

/// A job paused because its outputs did not fit, as its status says.
pub const FINALIZE_DISK_FULL_REASON: &str = "data disk full during finalisation; waiting for space";

#[derive(Debug)]
struct EntryState {
    phase: Phase,
    error: Option<String>,
    /// Units merged by this process, and when the first was, for the ETA.
    merged_here: u64,
    first_merge: Option<Instant>,
    /// Why the job is paused, and when it may lease its next probe unit.
    paused: Option<(String, Instant)>,
    /// Set while a complete job waits for space to finalise again: the
    /// data disk's free bytes after its last try (None when unreadable).
    finalize_waiting: Option<Option<u64>>,
}

/// One job: its store and its phase.
#[derive(Debug)]
pub struct JobEntry {
    pub store: JobStore,
    /// The dashboard's views of the partial volume (caches).
    pub live: crate::finalize::live::LiveView,
    state: Mutex<EntryState>,
}

impl JobEntry {
    pub(super) fn new(store: JobStore) -> JobEntry {
        let failed = store.failed_reason();
        let phase = if store.is_cancelled() {
            Phase::Cancelled
        } else if failed.is_some() {
            Phase::Failed
        } else if store.out_dir().join("render.json").exists() {
            Phase::Done
        } else if store.is_complete() {
            Phase::Finalizing
        } else {
            Phase::Rendering
        };
        JobEntry {
            store,
            live: Default::default(),
            state: Mutex::new(EntryState {
                phase,
                error: failed,
                merged_here: 0,
                first_merge: None,
                paused: None,
                finalize_waiting: None,
            }),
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
            priority: self.store.priority(),
        }
    }

    pub fn note_merge(&self) {
        let mut state = self.state.lock().expect("lock");
        state.merged_here += 1;
        state.first_merge.get_or_insert_with(Instant::now);
        // A line per tenth of the job, so a log shows it moving without a line per unit.
        let (done, total) = self.store.progress();
        if total >= 10 && done * 10 / total != (done - 1) * 10 / total {
            tracing::info!(job = %self.store.job.id, units_done = done, units_total = total, "job {} % merged", done * 100 / total);
        }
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

    /// A write succeeded: a paused job renders again. Returns true if it was
    /// paused. A job paused in finalisation has nothing left to render and
    /// stays paused (see [`JobEntry::retry_finalizing`]).
    pub fn resume(&self) -> bool {
        let mut state = self.state.lock().expect("lock");
        if state.phase == Phase::Paused && state.finalize_waiting.is_none() {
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
            state.finalize_waiting = None;
            state.phase = Phase::Finalizing;
            true
        } else {
            false
        }
    }

    /// For a job paused because finalisation found the disk full: moves it
    /// to Finalizing once the data disk has more free bytes than after the
    /// last try (`free_bytes`: the disk's free bytes now, None when
    /// unreadable, which retries). True if the caller must finalise it.
    pub fn retry_finalizing(&self, free_bytes: Option<u64>) -> bool {
        let waiting = self.state.lock().expect("lock").finalize_waiting;
        match (waiting, free_bytes) {
            (None, _) => false,
            (Some(Some(before)), Some(now)) if now <= before => false,
            _ => self.begin_finalizing(),
        }
    }

    /// Whether the job waits for space to finalise.
    pub fn waits_to_finalize(&self) -> bool {
        self.state.lock().expect("lock").finalize_waiting.is_some()
    }

    /// Writes the outputs into `out` (blocking; run it off the async
    /// runtime), from what `kept` holds of the volume and its measurement,
    /// else the store, and `render.json` last, with `extra` fields given the report
    /// and the finalisation's seconds; the job becomes `done`, or `failed`
    /// with the reason. A full data disk (ENOSPC, EDQUOT) pauses the job
    /// instead, keeping its store: when `out` is the job's own output
    /// directory the half-written outputs are removed first (a user's
    /// directory, as `lux render` writes, is left for the rerun to overwrite).
    pub fn finalize_into(
        &self,
        out: &Path,
        kept: KeptWhileTracing,
        precision: ExrPrecision,
        movie: MovieEncoder,
        extra: impl FnOnce(&FinalReport, f64) -> serde_json::Value,
    ) -> Result<FinalReport, FinalizeError> {
        let started = Instant::now();
        let result = finalize_from(&self.store, kept, out, precision, movie).and_then(|report| {
            let record = extra(&report, started.elapsed().as_secs_f64());
            write_render_record(out, &self.store, &report, record)?;
            Ok(report)
        });
        let disk_full = result.as_ref().err().is_some_and(is_disk_full);
        if disk_full && out == self.store.out_dir() {
            // Before the phase changes, so a retry never races this removal.
            if let Err(e) = std::fs::remove_dir_all(out) {
                tracing::warn!(job = %self.store.job.id, error = %e, "could not remove the partial outputs");
            }
        }
        let mut state = self.state.lock().expect("lock");
        match &result {
            Ok(_) => {
                tracing::info!(job = %self.store.job.id, seconds = started.elapsed().as_secs_f64(), "job finalised");
                state.phase = Phase::Done;
            }
            Err(e) if disk_full => {
                tracing::error!(job = %self.store.job.id, error = %e, "{FINALIZE_DISK_FULL_REASON}; job paused");
                state.phase = Phase::Paused;
                state.paused = Some((FINALIZE_DISK_FULL_REASON.to_string(), Instant::now() + PAUSE_PROBE_INTERVAL));
                state.finalize_waiting = Some(free_bytes(self.store.dir()));
            }
            Err(e) => {
                tracing::error!(job = %self.store.job.id, error = %e, "finalisation failed");
                state.phase = Phase::Failed;
                state.error = Some(format!("finalisation failed: {e}"));
            }
        }
        result
    }

    /// A unit cannot be rendered (see `state::quarantine`): a rendering or
    /// paused job becomes `failed` with `reason`, recorded in the store so a
    /// restart keeps it failed. True if this call failed it.
    pub fn fail(&self, reason: &str) -> bool {
        let mut state = self.state.lock().expect("lock");
        if !matches!(state.phase, Phase::Rendering | Phase::Paused) {
            return false;
        }
        if let Err(e) = self.store.mark_failed(reason) {
            tracing::error!(job = %self.store.job.id, error = %e, "could not record the failure; a restart will retry the job");
        }
        state.paused = None;
        state.finalize_waiting = None;
        state.phase = Phase::Failed;
        state.error = Some(reason.to_string());
        true
    }

    pub fn cancel(&self) -> Result<(), StoreError> {
        let mut state = self.state.lock().expect("lock");
        if matches!(state.phase, Phase::Rendering | Phase::Paused) {
            self.store.cancel()?;
            state.paused = None;
            state.finalize_waiting = None;
            state.phase = Phase::Cancelled;
        }
        Ok(())
    }

    /// A cancelled or failed job renders again, keeping every merged unit
    /// (a failed job is complete, so the caller finalises it again).
    /// Any other phase is refused with the reason.
    pub fn restart(&self) -> Result<(), RestartError> {
        let mut state = self.state.lock().expect("lock");
        match state.phase {
            Phase::Cancelled | Phase::Failed => {
                self.store.uncancel().map_err(RestartError::Store)?;
                state.phase = Phase::Rendering;
                state.error = None;
                state.paused = None;
                Ok(())
            }
            phase => Err(RestartError::Phase(phase)),
        }
    }

    /// Stops the job for good before its store is deleted: no more leases,
    /// and no upload can start its finalisation. Refused (with the phase)
    /// while finalising, when a writer is using the store.
    pub fn begin_delete(&self) -> Result<(), Phase> {
        let mut state = self.state.lock().expect("lock");
        match state.phase {
            Phase::Finalizing => Err(Phase::Finalizing),
            _ => {
                state.phase = Phase::Cancelled;
                state.paused = None;
                state.finalize_waiting = None;
                Ok(())
            }
        }
    }
}

/// Whether finalisation stopped because the data disk is full.
fn is_disk_full(e: &FinalizeError) -> bool {
    matches!(e, FinalizeError::Store(store) if store.is_disk_full())
}

/// Free bytes on the file system holding `dir`.
pub fn free_bytes(dir: &Path) -> Option<u64> {
    fs4::available_space(dir).ok()
}

/// Why a restart did not happen.
#[derive(Debug)]
pub enum RestartError {
    /// Only cancelled and failed jobs restart; this is the job's phase.
    Phase(Phase),
    Store(StoreError),
}
