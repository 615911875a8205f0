//! One store, one owner: an exclusive OS advisory lock on a data directory, held for the life of the process that opened it.
//!
//! Merges are read-modify-writes of accumulator files serialised only by an
//! in-process lock (ARCHITECTURE.md, "The store"), so two processes on one
//! store could lose a unit. `flock` is released by the kernel when its
//! holder dies, SIGKILL included, so a stale lock never blocks a restart;
//! the holder file beside it is only there to name the holder in the
//! refusal, and is overwritten by the next owner.

use fs4::{FileExt, TryLockError};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The lock file's name in the data directory (hidden, so output listings skip it).
pub const LOCK_FILE: &str = ".lux-lock";

/// Why a store could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "the store {dir} is in use by {holder}; stop that process, or give this one another data directory \
         (two owners could lose merged units)"
    )]
    Held { dir: PathBuf, holder: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// The exclusive lock of one data directory; released when dropped or when the process dies.
#[derive(Debug)]
pub struct StoreLock {
    _file: File,
    path: PathBuf,
}

impl StoreLock {
    /// Locks `dir` (created if missing) for this process, recording `role`
    /// (e.g. `lux serve`) with the pid, host and time for anyone refused.
    pub fn acquire(dir: &Path, role: &str) -> Result<StoreLock, LockError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| LockError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(LOCK_FILE);
        // Not truncated on open: the holder's record must survive a refused attempt.
        let mut file =
            OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(io(&path))?;
        match FileExt::try_lock(&file) {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut record = String::new();
                let _ = file.read_to_string(&mut record);
                let holder = match record.trim() {
                    "" => "another process (it has not written its name yet)".to_string(),
                    r => r.to_string(),
                };
                return Err(LockError::Held { dir: dir.to_path_buf(), holder });
            }
            Err(TryLockError::Error(e)) => return Err(LockError::Io { path, source: e }),
        }
        let record = format!("{role} (pid {}, host {}, since {})\n", std::process::id(), host_name(), now_utc());
        file.set_len(0).map_err(io(&path))?;
        file.rewind().map_err(io(&path))?;
        file.write_all(record.as_bytes()).and_then(|()| file.sync_all()).map_err(io(&path))?;
        Ok(StoreLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// This machine's name, as the kernel has it (a container's or pod's name).
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// The time now as `YYYY-MM-DDTHH:MM:SSZ`.
fn now_utc() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Days since 1970-01-01 to a civil date (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + (month <= 2) as i64;
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_and_names_the_holder_and_a_dropped_lock_frees_the_store() {
        let dir = std::env::temp_dir().join(format!("lux-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = StoreLock::acquire(&dir, "lux serve").expect("first lock");
        // flock locks belong to open files, so a second open in this process is refused too.
        let e = StoreLock::acquire(&dir, "lux render").expect_err("second lock");
        let message = e.to_string();
        assert!(message.contains(&format!("lux serve (pid {}, host ", std::process::id())), "{message}");
        assert!(message.contains("since 20"), "{message}");
        drop(first);
        let again = StoreLock::acquire(&dir, "lux render").expect("free after drop");
        assert!(std::fs::read_to_string(again.path()).expect("record").starts_with("lux render (pid "));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
