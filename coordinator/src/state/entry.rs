//! One job in the coordinator: its store and its phase, and the moves between phases.

use crate::finalize::{ExrPrecision, FinalReport, FinalizeError, finalize, write_render_record};
use crate::store::{JobStore, StoreError};
use lux_api::wire::{JobStatus, Phase};
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a paused job hands out one lease to probe whether its disk has
/// room again (workers holding a traced unit also retry their uploads).
pub const PAUSE_PROBE_INTERVAL: Duration = Duration::from_secs(5);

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
            state: Mutex::new(EntryState { phase, error: failed, merged_here: 0, first_merge: None, paused: None }),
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

    /// Writes the outputs into `out` (blocking; run it off the async
    /// runtime) and `render.json` last, with `extra` fields given the report
    /// and the finalisation's seconds; the job becomes `done`, or `failed`
    /// with the reason.
    pub fn finalize_into(
        &self,
        out: &Path,
        precision: ExrPrecision,
        video: bool,
        extra: impl FnOnce(&FinalReport, f64) -> serde_json::Value,
    ) -> Result<FinalReport, FinalizeError> {
        let started = Instant::now();
        let result = finalize(&self.store, out, precision, video).and_then(|report| {
            let record = extra(&report, started.elapsed().as_secs_f64());
            write_render_record(out, &self.store, &report, record)?;
            Ok(report)
        });
        let mut state = self.state.lock().expect("lock");
        match &result {
            Ok(_) => {
                tracing::info!(job = %self.store.job.id, seconds = started.elapsed().as_secs_f64(), "job finalised");
                state.phase = Phase::Done;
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
        state.phase = Phase::Failed;
        state.error = Some(reason.to_string());
        true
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
                Ok(())
            }
        }
    }
}

/// Why a restart did not happen.
#[derive(Debug)]
pub enum RestartError {
    /// Only cancelled and failed jobs restart; this is the job's phase.
    Phase(Phase),
    Store(StoreError),
}
