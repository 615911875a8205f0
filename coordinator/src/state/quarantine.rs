//! Quarantine: a unit whose leases keep ending with no upload, from distinct workers, is taken out of circulation and its job fails with the reason.
//!
//! A unit that kills every worker that traces it (a crash, an abort on
//! allocation) would otherwise be leased for ever, each worker restarted by
//! compose or Kubernetes only to die on it again. Losses are counted per
//! worker name, so one worker that loses the same unit twice counts once; a
//! restarted worker process has a new name (host and pid). Pure bookkeeping:
//! the coordinator feeds it the leases that ended and fails the job.

use std::collections::HashMap;

/// Distinct workers that must lose a unit before it is quarantined (`lux serve --quarantine-after`).
pub const DEFAULT_QUARANTINE_AFTER: u32 = 3;

/// A unit lost by enough workers to be taken out of circulation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Quarantined {
    pub job: String,
    pub unit: u32,
    /// The workers that lost it, in order; the last one is the latest.
    pub workers: Vec<String>,
}

impl Quarantined {
    /// The job's failure reason, as its status and log show it.
    pub fn reason(&self) -> String {
        format!(
            "unit {} was lost by {} workers (leases ended with no upload: the worker died, stalled or could not \
             trace it); last worker {}; workers: {}",
            self.unit,
            self.workers.len(),
            self.workers.last().map_or("?", String::as_str),
            self.workers.join(", ")
        )
    }
}

/// Which workers lost which unit.
#[derive(Debug)]
pub struct LossLedger {
    after: u32,
    /// job → unit → the distinct workers that lost it, in order.
    losses: HashMap<String, HashMap<u32, Vec<String>>>,
}

impl LossLedger {
    /// Quarantines a unit after `after` distinct workers (at least 1).
    pub fn new(after: u32) -> LossLedger {
        LossLedger { after: after.max(1), losses: HashMap::new() }
    }

    /// `worker`'s lease of `unit` ended with no upload. Returns the
    /// quarantine when this loss is the one that reaches the threshold.
    pub fn record(&mut self, job: &str, unit: u32, worker: &str) -> Option<Quarantined> {
        let workers = self.losses.entry(job.to_string()).or_default().entry(unit).or_default();
        if workers.iter().any(|w| w == worker) {
            return None;
        }
        workers.push(worker.to_string());
        (workers.len() as u32 == self.after).then(|| Quarantined {
            job: job.to_string(),
            unit,
            workers: workers.clone(),
        })
    }

    /// Distinct workers that lost `unit` so far.
    pub fn losses(&self, job: &str, unit: u32) -> usize {
        self.losses.get(job).and_then(|u| u.get(&unit)).map_or(0, Vec::len)
    }

    /// The unit was uploaded: its earlier losses were not its fault.
    pub fn forget_unit(&mut self, job: &str, unit: u32) {
        if let Some(units) = self.losses.get_mut(job) {
            units.remove(&unit);
        }
    }

    /// The job ended (failed, cancelled): forget it.
    pub fn forget_job(&mut self, job: &str) {
        self.losses.remove(job);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_unit_is_quarantined_by_the_kth_distinct_worker_only() {
        let mut ledger = LossLedger::new(3);
        assert_eq!(ledger.record("a", 17, "w1"), None);
        assert_eq!(ledger.record("a", 17, "w1"), None, "the same worker twice counts once");
        assert_eq!(ledger.record("a", 16, "w2"), None, "another unit has its own count");
        assert_eq!(ledger.record("b", 17, "w2"), None, "another job has its own count");
        assert_eq!(ledger.record("a", 17, "w2"), None);
        assert_eq!(ledger.losses("a", 17), 2);
        let q = ledger.record("a", 17, "w3").expect("the third distinct worker quarantines");
        assert_eq!(q.workers, ["w1", "w2", "w3"]);
        assert!(q.reason().starts_with("unit 17 was lost by 3 workers"), "{}", q.reason());
        assert!(q.reason().contains("last worker w3"), "{}", q.reason());
        assert_eq!(ledger.record("a", 17, "w4"), None, "reported once");
        ledger.forget_unit("a", 16);
        assert_eq!(ledger.losses("a", 16), 0);
        ledger.forget_job("a");
        assert_eq!(ledger.losses("a", 17), 0);
        assert_eq!(ledger.losses("b", 17), 1);
    }
}
