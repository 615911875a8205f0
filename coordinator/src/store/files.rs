//! Writing files so a crash leaves the old contents or the new, never half of either.

use super::StoreError;
use std::fs;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// ENOSPC or EDQUOT.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(e.kind(), std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded)
        || matches!(e.raw_os_error(), Some(28 | 122))
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_path_buf(), source }
}

/// Writes `bytes` to `path` atomically: temporary file, fsync, rename, fsync
/// of the directory (so the new name itself survives a power failure).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    write_replacing(path, bytes, Flush::FileAndDirectory)
}

/// Like [`atomic_write`] without the directory fsync: after a power failure
/// the path holds the old or the new contents, whole. For files whose loss
/// is recovered by redoing work: an accumulator carries its own unit list,
/// so a lost rename only means those units are traced again; outputs are
/// rewritten when `render.json` is missing. The directory fsync per
/// accumulator cost a large share of the ingest time.
pub fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    write_replacing(path, bytes, Flush::File)
}

/// What a write fsyncs before it returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flush {
    /// Nothing: [`sync_outputs`] flushes the file later.
    Nothing,
    /// The file, before its rename.
    File,
    /// The file, and its directory after the rename.
    FileAndDirectory,
}

fn write_replacing(path: &Path, bytes: &[u8], flush: Flush) -> Result<(), StoreError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().expect("store and output paths have a parent");
    fs::create_dir_all(dir).map_err(io(dir))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = dir.join(format!(".{name}.tmp-{}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed)));
    let result = (|| {
        let mut f = fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        if flush != Flush::Nothing {
            f.sync_all().map_err(io(&tmp))?;
        }
        fs::rename(&tmp, path).map_err(io(path))?;
        if flush == Flush::FileAndDirectory {
            fs::File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))?;
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes an output file (a bin's EXR, a frame): temporary file and rename,
/// so a crash never leaves half of one under its name, but no fsync of its
/// own. Outputs are made durable together, by one [`sync_outputs`] before
/// `render.json` (whose presence marks them finished) is written with
/// [`atomic_write`]: one fsync per file was most of a small render's
/// finalisation (README, "Speed").
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    write_replacing(path, bytes, Flush::Nothing)
}

/// Flushes every file written so far on the filesystem holding `dir` to
/// disk (Linux `syncfs`; elsewhere `sync`): what makes the outputs of
/// [`write_output`] durable before their `render.json` is written.
pub fn sync_outputs(dir: &Path) -> Result<(), StoreError> {
    #[cfg(target_os = "linux")]
    {
        let handle = fs::File::open(dir).map_err(io(dir))?;
        rustix::fs::syncfs(&handle).map_err(|e| StoreError::Io { path: dir.to_path_buf(), source: e.into() })
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = dir;
        rustix::fs::sync();
        Ok(())
    }
}

/// The regular files under `root`, as sorted `/`-separated relative paths.
/// Symbolic links are neither listed nor followed (finalisation writes none;
/// one placed there could point anywhere), and hidden names (the temporary
/// files of atomic writes) are skipped.
pub fn list_regular_files(root: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        let Ok(entries) = fs::read_dir(dir) else { return };
        for e in entries.filter_map(|e| e.ok()) {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_dir() {
                walk(root, &p, out);
            } else if kind.is_file() {
                if let Ok(rel) = p.strip_prefix(root) {
                    out.push(rel.to_string_lossy().into_owned());
                }
            }
        }
    }
    let mut files = Vec::new();
    walk(root, root, &mut files);
    files.sort();
    files
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An output replaces what was there whole, leaves no temporary file,
    /// and a failed write (its folder is a file) leaves nothing behind.
    #[test]
    fn an_output_is_written_whole_and_a_failed_one_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("lux-output-test-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let path = dir.join("exr").join("bin_0000.exr");
        write_output(&path, b"old").expect("first write");
        write_output(&path, b"new contents").expect("second write");
        assert_eq!(fs::read(&path).expect("read"), b"new contents");
        sync_outputs(&dir).expect("syncfs");
        let names: Vec<_> =
            fs::read_dir(dir.join("exr")).expect("list").map(|e| e.expect("entry").file_name()).collect();
        assert_eq!(names, ["bin_0000.exr"], "no temporary file is left");
        let blocked = dir.join("exr").join("bin_0000.exr").join("under-a-file.exr");
        assert!(matches!(write_output(&blocked, b"x"), Err(StoreError::Io { .. })));
        assert_eq!(fs::read(&path).expect("read"), b"new contents", "the existing output is untouched");
        let _ = fs::remove_dir_all(&dir);
    }
}
