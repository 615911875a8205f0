//! The coordinator's event counters, read by `/metrics`.

use std::sync::atomic::AtomicU64;

/// Counts since start; each is bumped by the operation it names.
#[derive(Debug, Default)]
pub struct Counters {
    pub chunks_merged: AtomicU64,
    pub chunks_duplicate: AtomicU64,
    pub chunks_rejected: AtomicU64,
    pub chunk_bytes: AtomicU64,
    pub leases_granted: AtomicU64,
    pub disk_full: AtomicU64,
    /// Units taken out of circulation (their jobs failed).
    pub units_quarantined: AtomicU64,
}
