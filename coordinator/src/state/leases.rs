//! Worker leases: who is tracing which unit, until when; and which workers a job no longer trusts.
//! Pure bookkeeping; the caller passes the time.

use lux_api::wire::BlockedWorker;
use lux_common::job::Unit;
use std::collections::HashMap;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    pub id: String,
    pub job: String,
    pub unit: Unit,
    pub worker: String,
    pub expires: Instant,
}

#[derive(Debug, Default)]
struct Failures {
    count: u32,
    last_reason: String,
}

/// One worker's rejected uploads for one job, as the blocked-worker file
/// keeps them (see `state::blocked`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct WorkerFailures {
    pub job: String,
    pub worker: String,
    pub failures: u32,
    pub reason: String,
}

/// The live leases. A unit is leased to at most one worker at a time; a
/// lease not renewed within its ttl expires and the unit can be leased again.
/// A worker whose uploads for a job are rejected `max_failures` times is
/// blocked for that job: it gets no more of its units.
#[derive(Debug)]
pub struct LeaseTable {
    ttl: Duration,
    max_failures: u32,
    prefix: String,
    next: u64,
    leases: HashMap<String, Lease>,
    /// job → unit → lease id.
    by_unit: HashMap<String, HashMap<u32, String>>,
    /// job → worker → rejected uploads.
    failures: HashMap<String, HashMap<String, Failures>>,
    expired_total: u64,
}

impl LeaseTable {
    /// `prefix` keeps lease ids unique across coordinator restarts.
    pub fn new(ttl: Duration, prefix: impl Into<String>) -> LeaseTable {
        LeaseTable::with_max_failures(ttl, prefix, 3)
    }

    /// As [`LeaseTable::new`], blocking a worker for a job after `max_failures`
    /// rejected uploads (at least 1).
    pub fn with_max_failures(ttl: Duration, prefix: impl Into<String>, max_failures: u32) -> LeaseTable {
        LeaseTable {
            ttl,
            max_failures: max_failures.max(1),
            prefix: prefix.into(),
            next: 0,
            leases: HashMap::new(),
            by_unit: HashMap::new(),
            failures: HashMap::new(),
            expired_total: 0,
        }
    }

    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// Drops leases past their expiry; returns how many.
    pub fn expire(&mut self, now: Instant) -> usize {
        self.expire_leases(now).len()
    }

    /// Drops leases past their expiry and returns them (each a unit whose
    /// worker died or stalled).
    pub fn expire_leases(&mut self, now: Instant) -> Vec<Lease> {
        let expired: Vec<Lease> = self.leases.values().filter(|l| l.expires <= now).cloned().collect();
        for lease in &expired {
            self.remove(&lease.id);
        }
        self.expired_total += expired.len() as u64;
        expired
    }

    pub fn is_leased(&self, job: &str, unit: u32) -> bool {
        self.by_unit.get(job).is_some_and(|units| units.contains_key(&unit))
    }

    pub fn grant(&mut self, job: &str, unit: Unit, worker: &str, now: Instant) -> Lease {
        self.next += 1;
        let lease = Lease {
            id: format!("{}-{}", self.prefix, self.next),
            job: job.to_string(),
            unit,
            worker: worker.to_string(),
            expires: now + self.ttl,
        };
        self.by_unit.entry(job.to_string()).or_default().insert(unit.index, lease.id.clone());
        self.leases.insert(lease.id.clone(), lease.clone());
        lease
    }

    /// Renews a live lease; `false` if it is unknown or already expired.
    pub fn heartbeat(&mut self, id: &str, now: Instant) -> bool {
        match self.leases.get_mut(id) {
            Some(l) if l.expires > now => {
                l.expires = now + self.ttl;
                true
            }
            _ => false,
        }
    }

    /// Ends a live lease now and returns it (its worker gave it up).
    pub fn take(&mut self, id: &str) -> Option<Lease> {
        let lease = self.leases.get(id).cloned()?;
        self.remove(id);
        Some(lease)
    }

    /// The worker holding the live lease of `unit`, if any.
    pub fn holder(&self, job: &str, unit: u32) -> Option<&str> {
        let id = self.by_unit.get(job)?.get(&unit)?;
        self.leases.get(id).map(|l| l.worker.as_str())
    }

    /// The unit is done (by whichever worker): forget its lease.
    pub fn release_unit(&mut self, job: &str, unit: u32) {
        if let Some(id) = self.by_unit.get(job).and_then(|u| u.get(&unit)).cloned() {
            self.remove(&id);
        }
    }

    /// Forgets the job's leases and its record of failing workers; true if
    /// it had such a record (so the caller saves the list again).
    pub fn release_job(&mut self, job: &str) -> bool {
        if let Some(units) = self.by_unit.remove(job) {
            for id in units.values() {
                self.leases.remove(id);
            }
        }
        self.failures.remove(job).is_some()
    }

    /// Every job's failing workers, sorted by job then worker (what the
    /// blocked-worker file holds).
    pub fn failure_records(&self) -> Vec<WorkerFailures> {
        let mut out: Vec<WorkerFailures> = self
            .failures
            .iter()
            .flat_map(|(job, workers)| {
                workers.iter().map(move |(worker, f)| WorkerFailures {
                    job: job.clone(),
                    worker: worker.clone(),
                    failures: f.count,
                    reason: f.last_reason.clone(),
                })
            })
            .collect();
        out.sort_by(|a, b| (&a.job, &a.worker).cmp(&(&b.job, &b.worker)));
        out
    }

    /// Takes back the failing workers a previous run recorded.
    pub fn restore_failures(&mut self, records: Vec<WorkerFailures>) {
        for r in records {
            let f = self.failures.entry(r.job).or_default().entry(r.worker).or_default();
            f.count = r.failures;
            f.last_reason = r.reason;
        }
    }

    /// `worker`'s upload of `unit` was rejected (a 4xx for its chunk): its
    /// lease of that unit, if it holds it, ends now so the unit can go to
    /// another worker, and the failure is counted. Returns true if this
    /// failure blocked the worker for the job.
    pub fn record_failure(&mut self, job: &str, unit: u32, worker: &str, reason: &str) -> bool {
        if self.holder(job, unit) == Some(worker) {
            self.release_unit(job, unit);
        }
        let f = self.failures.entry(job.to_string()).or_default().entry(worker.to_string()).or_default();
        f.count += 1;
        f.last_reason = reason.to_string();
        f.count == self.max_failures
    }

    /// Whether `worker` gets no more units of `job`.
    pub fn is_blocked(&self, job: &str, worker: &str) -> bool {
        self.failures.get(job).and_then(|w| w.get(worker)).is_some_and(|f| f.count >= self.max_failures)
    }

    /// The workers blocked for `job`, by name.
    pub fn blocked(&self, job: &str) -> Vec<BlockedWorker> {
        let mut out: Vec<BlockedWorker> = self
            .failures
            .get(job)
            .into_iter()
            .flatten()
            .filter(|(_, f)| f.count >= self.max_failures)
            .map(|(w, f)| BlockedWorker { worker: w.clone(), failures: f.count, reason: f.last_reason.clone() })
            .collect();
        out.sort_by(|a, b| a.worker.cmp(&b.worker));
        out
    }

    /// Every live lease (in no particular order).
    pub fn leases(&self) -> impl Iterator<Item = &Lease> {
        self.leases.values()
    }

    /// Every (job, blocked worker) pair.
    pub fn blocked_everywhere(&self) -> Vec<(String, BlockedWorker)> {
        self.failures.keys().flat_map(|job| self.blocked(job).into_iter().map(move |b| (job.clone(), b))).collect()
    }

    fn remove(&mut self, id: &str) {
        if let Some(l) = self.leases.remove(id) {
            if let Some(units) = self.by_unit.get_mut(&l.job) {
                units.remove(&l.unit.index);
                if units.is_empty() {
                    self.by_unit.remove(&l.job);
                }
            }
        }
    }

    pub fn active(&self) -> usize {
        self.leases.len()
    }

    pub fn expired_total(&self) -> u64 {
        self.expired_total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lux_common::job::{SampleRange, TileRect};

    fn unit(index: u32) -> Unit {
        Unit {
            index,
            tile: TileRect { x0: 0, y0: 0, width: 1, height: 1 },
            samples: SampleRange { start: 0, count: 1 },
        }
    }

    #[test]
    fn lease_expires_without_heartbeat() {
        let t0 = Instant::now();
        let mut table = LeaseTable::new(Duration::from_secs(10), "t");
        let lease = table.grant("job", unit(3), "w1", t0);
        assert!(table.is_leased("job", 3));
        assert!(table.heartbeat(&lease.id, t0 + Duration::from_secs(9)));
        assert_eq!(table.expire(t0 + Duration::from_secs(18)), 0, "the heartbeat renewed it");
        assert_eq!(table.expire(t0 + Duration::from_secs(19)), 1);
        assert!(!table.is_leased("job", 3));
        assert!(!table.heartbeat(&lease.id, t0 + Duration::from_secs(20)));
        assert_eq!(table.expired_total(), 1);
    }

    #[test]
    fn release_frees_the_unit() {
        let t0 = Instant::now();
        let mut table = LeaseTable::new(Duration::from_secs(10), "t");
        table.grant("a", unit(1), "w", t0);
        table.grant("a", unit(2), "w", t0);
        table.grant("b", unit(1), "w", t0);
        table.release_unit("a", 1);
        assert!(!table.is_leased("a", 1) && table.is_leased("b", 1));
        table.release_job("a");
        assert_eq!(table.active(), 1);
        assert!(!table.is_leased("a", 2));
    }

    #[test]
    fn a_worker_is_blocked_after_max_failures_for_that_job_only() {
        let t0 = Instant::now();
        let mut table = LeaseTable::with_max_failures(Duration::from_secs(10), "t", 3);
        for attempt in 1..=3 {
            table.grant("a", unit(5), "bad", t0);
            assert!(!table.is_blocked("a", "bad"), "blocked before failure {attempt}");
            let blocked_now = table.record_failure("a", 5, "bad", &format!("garbage #{attempt}"));
            assert_eq!(blocked_now, attempt == 3);
            assert!(!table.is_leased("a", 5), "the failing worker's lease ends so another worker can take the unit");
        }
        assert!(table.is_blocked("a", "bad"));
        assert!(!table.is_blocked("b", "bad"), "blocking is per job");
        assert!(!table.is_blocked("a", "good"));
        assert_eq!(
            table.blocked("a"),
            vec![BlockedWorker { worker: "bad".into(), failures: 3, reason: "garbage #3".into() }]
        );
        assert!(!table.record_failure("a", 5, "bad", "again"), "only the blocking failure reports true");
        table.release_job("a");
        assert!(!table.is_blocked("a", "bad") && table.blocked("a").is_empty());
    }

    #[test]
    fn failure_records_round_trip_into_a_new_table() {
        let mut table = LeaseTable::with_max_failures(Duration::from_secs(10), "t", 2);
        for reason in ["garbage #1", "garbage #2"] {
            table.record_failure("a", 1, "bad", reason);
        }
        table.record_failure("b", 1, "flaky", "once");
        let records = table.failure_records();
        assert_eq!(records.len(), 2);
        let mut restarted = LeaseTable::with_max_failures(Duration::from_secs(10), "u", 2);
        restarted.restore_failures(records.clone());
        assert_eq!(restarted.failure_records(), records);
        assert!(restarted.is_blocked("a", "bad") && !restarted.is_blocked("b", "flaky"));
        assert!(restarted.record_failure("b", 1, "flaky", "twice"), "the restored count goes on");
        assert!(restarted.release_job("a") && !restarted.release_job("a"));
    }

    #[test]
    fn a_failure_does_not_end_another_workers_lease() {
        let t0 = Instant::now();
        let mut table = LeaseTable::with_max_failures(Duration::from_secs(10), "t", 2);
        table.grant("a", unit(1), "good", t0);
        // A late garbage upload of unit 1 by a worker that lost the lease.
        table.record_failure("a", 1, "bad", "garbage");
        assert_eq!(table.holder("a", 1), Some("good"));
        assert!(table.blocked("a").is_empty(), "one failure of two");
    }
}
