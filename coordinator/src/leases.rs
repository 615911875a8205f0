//! Worker leases: who is tracing which unit, until when. Pure bookkeeping; the caller passes the time.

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

/// The live leases. A unit is leased to at most one worker at a time; a
/// lease not renewed within its ttl expires and the unit can be leased again.
#[derive(Debug)]
pub struct LeaseTable {
    ttl: Duration,
    prefix: String,
    next: u64,
    leases: HashMap<String, Lease>,
    by_unit: HashMap<(String, u32), String>,
    expired_total: u64,
}

impl LeaseTable {
    /// `prefix` keeps lease ids unique across coordinator restarts.
    pub fn new(ttl: Duration, prefix: impl Into<String>) -> LeaseTable {
        LeaseTable {
            ttl,
            prefix: prefix.into(),
            next: 0,
            leases: HashMap::new(),
            by_unit: HashMap::new(),
            expired_total: 0,
        }
    }

    pub fn ttl(&self) -> Duration {
        self.ttl
    }

    /// Drops leases past their expiry; returns how many.
    pub fn expire(&mut self, now: Instant) -> usize {
        let expired: Vec<String> = self.leases.values().filter(|l| l.expires <= now).map(|l| l.id.clone()).collect();
        for id in &expired {
            self.remove(id);
        }
        self.expired_total += expired.len() as u64;
        expired.len()
    }

    pub fn is_leased(&self, job: &str, unit: u32) -> bool {
        self.by_unit.contains_key(&(job.to_string(), unit))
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
        self.by_unit.insert((job.to_string(), unit.index), lease.id.clone());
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

    /// The unit is done (by whichever worker): forget its lease.
    pub fn release_unit(&mut self, job: &str, unit: u32) {
        if let Some(id) = self.by_unit.get(&(job.to_string(), unit)).cloned() {
            self.remove(&id);
        }
    }

    pub fn release_job(&mut self, job: &str) {
        let ids: Vec<String> = self.leases.values().filter(|l| l.job == job).map(|l| l.id.clone()).collect();
        for id in ids {
            self.remove(&id);
        }
    }

    fn remove(&mut self, id: &str) {
        if let Some(l) = self.leases.remove(id) {
            self.by_unit.remove(&(l.job, l.unit.index));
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
    }
}
