//! Retention: finished jobs (done, failed, cancelled) older than a limit are deleted, so a coordinator's disk does not fill with old jobs.

use super::Coordinator;
use lux_api::wire::{Deleted, Phase};
use std::time::{Duration, SystemTime};

impl Coordinator {
    /// Deletes every job that finished (done, failed or cancelled) more than
    /// `keep` before `now`, and returns what was freed. A job's finish time
    /// is the modification time of its render.json, its cancel marker, or
    /// (failed) its record. Blocks.
    pub fn expire(&self, keep: Duration, now: SystemTime) -> Vec<Deleted> {
        let mut freed = Vec::new();
        for entry in self.entries() {
            let dir = entry.store.dir();
            let marker = match entry.phase() {
                Phase::Done => entry.store.out_dir().join("render.json"),
                Phase::Cancelled => dir.join("cancelled"),
                Phase::Failed => dir.join("job.json"),
                _ => continue,
            };
            let Ok(finished) = std::fs::metadata(&marker).and_then(|m| m.modified()) else { continue };
            if now.duration_since(finished).is_ok_and(|age| age > keep) {
                match self.delete(&entry.store.job.id) {
                    Ok(deleted) => freed.push(deleted),
                    Err(e) => tracing::warn!(job = %entry.store.job.id, error = %e, "retention: delete failed"),
                }
            }
        }
        freed
    }
}
