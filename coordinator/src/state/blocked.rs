//! The blocked-worker file: each job's workers with rejected uploads (and so the blocked ones), kept across coordinator restarts.
//!
//! `DATA/blocked-workers.json` holds every [`WorkerFailures`] record, written
//! whole (temporary file, fsync, rename) after each change, so a SIGKILL
//! leaves the old list or the new. Changes are rare (a rejected upload, a
//! job that ends), so rewriting the whole list is cheap.

use super::leases::WorkerFailures;
use crate::store::{StoreError, atomic_write};
use std::path::{Path, PathBuf};

/// The file's name in the data directory.
pub const BLOCKED_WORKERS_FILE: &str = "blocked-workers.json";

#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct BlockedFile {
    version: u32,
    workers: Vec<WorkerFailures>,
}

const VERSION: u32 = 1;

fn path(root: &Path) -> PathBuf {
    root.join(BLOCKED_WORKERS_FILE)
}

/// Why the file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BlockedFileError {
    #[error("{path}: {reason}")]
    Unreadable { path: PathBuf, reason: String },
}

/// The records a previous run saved; none when there is no file.
pub fn load(root: &Path) -> Result<Vec<WorkerFailures>, BlockedFileError> {
    let path = path(root);
    let bytes = match std::fs::read(&path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(BlockedFileError::Unreadable { path, reason: e.to_string() }),
    };
    let file: BlockedFile = serde_json::from_slice(&bytes)
        .map_err(|e| BlockedFileError::Unreadable { path: path.clone(), reason: e.to_string() })?;
    if file.version != VERSION {
        return Err(BlockedFileError::Unreadable {
            path,
            reason: format!("version {} (this coordinator reads version {VERSION})", file.version),
        });
    }
    Ok(file.workers)
}

/// Replaces the file with `workers`.
pub fn save(root: &Path, workers: Vec<WorkerFailures>) -> Result<(), StoreError> {
    let file = BlockedFile { version: VERSION, workers };
    atomic_write(&path(root), &serde_json::to_vec_pretty(&file).expect("the list serialises"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saved_records_load_back_and_a_bad_file_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("lux-blocked-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        assert!(load(&dir).expect("no file").is_empty());
        let records = vec![WorkerFailures {
            job: "j".into(),
            worker: "mallory".into(),
            failures: 3,
            reason: "chunk rejected: x".into(),
        }];
        save(&dir, records.clone()).expect("save");
        assert_eq!(load(&dir).expect("load"), records);
        std::fs::write(dir.join(BLOCKED_WORKERS_FILE), b"{not json").expect("write");
        let e = load(&dir).expect_err("garbage");
        assert!(e.to_string().contains(BLOCKED_WORKERS_FILE), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
