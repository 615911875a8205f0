//! The coordinator's jobs in queue order, rebuilt from the store on start.

use super::entry::JobEntry;
use crate::job::JobSpec;
use crate::store::{Store, StoreError};
use std::sync::{Arc, Mutex, RwLock};

/// All jobs, oldest first (the lease queue order).
#[derive(Debug)]
pub struct Registry {
    store: Store,
    jobs: RwLock<Vec<Arc<JobEntry>>>,
    /// Serialises job creation (so queue positions are handed out in order)
    /// without holding `jobs` while a store is written: readers and leases
    /// go on meanwhile.
    creating: Mutex<()>,
}

impl Registry {
    /// Loads every job in the store.
    pub fn open(store: Store) -> Result<Registry, StoreError> {
        let mut jobs = Vec::new();
        for id in store.job_ids()? {
            jobs.push(Arc::new(JobEntry::new(store.open_job(&id)?)));
        }
        sort_queue(&mut jobs);
        Ok(Registry { store, jobs: RwLock::new(jobs), creating: Mutex::new(()) })
    }

    /// Creates a job, or returns the existing one with the same spec (`false`).
    pub fn create(&self, spec: &JobSpec) -> Result<(Arc<JobEntry>, bool), StoreError> {
        self.create_with(spec, 0)
    }

    /// As [`Registry::create`], a new job starting at `priority`.
    pub fn create_with(&self, spec: &JobSpec, priority: i64) -> Result<(Arc<JobEntry>, bool), StoreError> {
        let id = crate::job::Job::id_of(spec);
        if let Some(existing) = self.get(&id) {
            return Ok((existing, false));
        }
        let _creating = self.creating.lock().expect("lock");
        if let Some(existing) = self.get(&id) {
            return Ok((existing, false));
        }
        let seq = self.jobs.read().expect("lock").iter().map(|j| j.store.queue_seq).max().map_or(1, |s| s + 1);
        let entry = Arc::new(JobEntry::new(self.store.create_job_with(spec, seq, priority)?));
        let mut jobs = self.jobs.write().expect("lock");
        jobs.push(entry.clone());
        sort_queue(&mut jobs);
        Ok((entry, true))
    }

    /// The data directory the jobs live in.
    pub fn store(&self) -> &Store {
        &self.store
    }

    pub fn get(&self, id: &str) -> Option<Arc<JobEntry>> {
        self.jobs.read().expect("lock").iter().find(|j| j.store.job.id == id).cloned()
    }

    pub fn list(&self) -> Vec<Arc<JobEntry>> {
        self.jobs.read().expect("lock").clone()
    }

    /// Puts the queue back in order after a priority changed.
    pub fn reorder(&self) {
        sort_queue(&mut self.jobs.write().expect("lock"));
    }

    /// Takes a job out of the queue (its store is deleted by the caller).
    pub fn remove(&self, id: &str) -> Option<Arc<JobEntry>> {
        let mut jobs = self.jobs.write().expect("lock");
        let at = jobs.iter().position(|j| j.store.job.id == id)?;
        Some(jobs.remove(at))
    }
}

/// Lease order: higher priority first, then submission order (creation
/// time, then the recorded queue position), all of it read from the job
/// records, so a restart of the coordinator or of a job keeps it.
fn sort_queue(jobs: &mut [Arc<JobEntry>]) {
    jobs.sort_by_key(|j| {
        (std::cmp::Reverse(j.store.priority()), j.store.created_unix_ms, j.store.queue_seq, j.store.job.id.clone())
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::entry::PAUSE_PROBE_INTERVAL;
    use lux_api::wire::Phase;
    use std::time::{Duration, Instant};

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

    /// A restarted quarantined job kept its `failed` marker, so the next
    /// coordinator start read it as failed again and never leased its units.
    #[test]
    fn a_restarted_failed_job_is_not_failed_again_after_a_reopen() {
        let dir = std::env::temp_dir().join(format!("lux-registry-restart-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let registry = Registry::open(Store::open(&dir).expect("store")).expect("registry");
        let (entry, _) = registry.create(&tiny()).expect("job");
        assert!(entry.fail("unit 0 was lost by 3 workers"));
        entry.restart().expect("restart");
        assert_eq!(entry.phase(), Phase::Rendering);
        let id = entry.store.job.id.clone();
        drop((entry, registry));
        let reopened = Registry::open(Store::open(&dir).expect("store")).expect("registry");
        let entry = reopened.get(&id).expect("job");
        assert_eq!(entry.phase(), Phase::Rendering, "{:?}", entry.status().error);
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
