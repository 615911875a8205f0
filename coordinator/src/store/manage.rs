//! What a user changes about a stored job after submitting it: its priority, a restart after a cancel, its deletion.

use super::files::{atomic_write, io};
use super::{JobRecord, JobStore, StoreError};
use std::fs;
use std::path::Path;
use std::sync::atomic::Ordering;

impl JobStore {
    /// The job's place in the lease order: higher first.
    pub fn priority(&self) -> i64 {
        self.priority.load(Ordering::SeqCst)
    }

    /// Rewrites the record with a new priority (atomically, so a crash
    /// leaves the old record or the new), then takes it.
    pub fn set_priority(&self, priority: i64) -> Result<(), StoreError> {
        let path = self.dir.join("job.json");
        let text = fs::read(&path).map_err(io(&path))?;
        let mut record: JobRecord = serde_json::from_slice(&text)
            .map_err(|e| StoreError::Record { path: path.clone(), reason: e.to_string() })?;
        record.priority = priority;
        atomic_write(&path, &serde_json::to_vec_pretty(&record).expect("a record serialises"))?;
        self.priority.store(priority, Ordering::SeqCst);
        Ok(())
    }

    /// Removes the cancel and failure markers: uploads are accepted again,
    /// and a restarted coordinator renders the job instead of reading it as
    /// failed. The accumulators were never touched by the cancel or the
    /// failure, so every unit merged before still counts.
    pub fn uncancel(&self) -> Result<(), StoreError> {
        for marker in ["cancelled", "failed"] {
            let marker = self.dir.join(marker);
            match fs::remove_file(&marker) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(StoreError::Io { path: marker, source: e });
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Removes the job's directory (record, accumulators, outputs) and
    /// returns the bytes it held. Every tile lock is taken first, so no merge
    /// is half-way through a file, and merges that wait for a lock find the
    /// job deleted instead of recreating its directory.
    pub fn delete(&self) -> Result<u64, StoreError> {
        self.deleted.store(true, Ordering::SeqCst);
        let _guards: Vec<_> = self.tile_locks.iter().map(|l| l.lock().expect("lock")).collect();
        let bytes = disk_bytes(&self.dir);
        match fs::remove_dir_all(&self.dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(StoreError::Io { path: self.dir.clone(), source: e })
            }
            _ => Ok(bytes),
        }
    }
}

/// Bytes of the regular files under `dir` (symbolic links not followed).
pub fn disk_bytes(dir: &Path) -> u64 {
    let Ok(entries) = fs::read_dir(dir) else { return 0 };
    entries
        .filter_map(|e| e.ok())
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => disk_bytes(&e.path()),
            Ok(t) if t.is_file() => e.metadata().map_or(0, |m| m.len()),
            _ => 0,
        })
        .sum()
}
