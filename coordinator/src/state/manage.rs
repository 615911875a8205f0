//! Job management: priorities, restart of a cancelled or failed job, deletion, and what a re-submission does.

use super::entry::RestartError;
use super::{Coordinator, JobEntry, OpError};
use crate::job::JobSpec;
use lux_api::wire::{Deleted, JobStatus, Phase};
use std::sync::Arc;

/// What a submission did.
#[derive(Debug)]
pub struct Submitted {
    pub entry: Arc<JobEntry>,
    /// A new job (otherwise the one with the same spec).
    pub created: bool,
    /// Set when the job must be finalised by the caller (a restarted job
    /// whose units were all merged already).
    pub finalize: Option<Arc<JobEntry>>,
}

impl Coordinator {
    /// Creates a job at `priority` (0 when absent), or finds the one with
    /// the same spec: that one takes `priority` if given, and renders again
    /// if it was cancelled or failed (what a user re-submitting means), so a
    /// re-submission never answers with a job that will not finish. Blocks.
    pub fn submit_with(&self, spec: &JobSpec, priority: Option<i64>) -> Result<Submitted, OpError> {
        self.admit(spec)?;
        let (entry, created) = self.registry.create_with(spec, priority.unwrap_or(0))?;
        let id = entry.store.job.id.clone();
        tracing::info!(job = %id, created, priority = entry.store.priority(), "job submitted");
        if !created {
            if let Some(p) = priority.filter(|p| *p != entry.store.priority()) {
                self.set_priority(&id, p)?;
            }
        }
        let finalize = match entry.phase() {
            Phase::Cancelled | Phase::Failed if !created => self.restart(&id)?.1,
            _ => None,
        };
        Ok(Submitted { entry, created, finalize })
    }

    /// Renders a cancelled or failed job again from the units already
    /// merged; returns its status and, if every unit was merged already, the
    /// job for the caller to finalise. Blocks.
    pub fn restart(&self, id: &str) -> Result<(JobStatus, Option<Arc<JobEntry>>), OpError> {
        let entry = self.find(id)?;
        entry.restart().map_err(|e| match e {
            RestartError::Phase(phase) => OpError::Conflict(format!(
                "job {id} is {phase}; only a {} or {} job can be restarted",
                Phase::Cancelled,
                Phase::Failed
            )),
            RestartError::Store(e) => OpError::Store(e),
        })?;
        // A fresh start: earlier losses of its units do not count toward a new quarantine.
        self.losses.lock().expect("lock").forget_job(id);
        let (done, total) = entry.store.progress();
        tracing::info!(job = %id, units_done = done, units_total = total, "job restarted");
        let finalize = entry.begin_finalizing().then(|| entry.clone());
        Ok((self.status_of(&entry), finalize))
    }

    /// Deletes a job and its store (accumulators and outputs); refused while
    /// it is finalising. Its leases end; uploads for it answer 404. Blocks.
    pub fn delete(&self, id: &str) -> Result<Deleted, OpError> {
        let entry = self.find(id)?;
        entry.begin_delete().map_err(|phase| {
            OpError::Conflict(format!("job {id} is {phase}; delete it once it is {} or {}", Phase::Done, Phase::Failed))
        })?;
        self.registry.remove(id);
        self.release_job(id);
        let freed_bytes = entry.store.delete()?;
        tracing::info!(job = %id, freed_bytes, "job deleted");
        Ok(Deleted { id: id.to_string(), freed_bytes })
    }

    /// Changes a job's priority (kept in its record) and its place in the queue. Blocks.
    pub fn set_priority(&self, id: &str, priority: i64) -> Result<JobStatus, OpError> {
        let entry = self.find(id)?;
        entry.store.set_priority(priority)?;
        self.registry.reorder();
        tracing::info!(job = %id, priority, "job priority changed");
        Ok(self.status_of(&entry))
    }
}
