//! Mesh files in the data directory, content-addressed: `DATA/assets/<sha256>`, written once, read by hash.
//!
//! A job's spec names each mesh by its SHA-256, so the bytes a job renders
//! are fixed by its id; the store keeps one copy per hash, whichever job
//! or upload brought it.

use super::StoreError;
use super::files::{atomic_write, io};
use lux_common::scene::{AssetError, AssetResolver, MeshRef, sha256_hex};
use std::path::{Path, PathBuf};

/// Reads mesh files from a store's asset directory, verifying each hash.
#[derive(Debug, Clone)]
pub struct StoreAssets {
    dir: PathBuf,
}

impl StoreAssets {
    /// The asset directory of the data directory `root`.
    pub fn of_root(root: &Path) -> StoreAssets {
        StoreAssets { dir: root.join("assets") }
    }

    /// The file holding the asset with this hash (which must be well formed).
    fn path(&self, sha256: &str) -> PathBuf {
        self.dir.join(sha256)
    }

    /// Whether the asset with this hash is stored.
    pub fn contains(&self, sha256: &str) -> bool {
        is_hash(sha256) && self.path(sha256).is_file()
    }

    /// Stores `bytes` under their hash unless already there; returns the hash
    /// and whether this call wrote it.
    pub fn put(&self, bytes: &[u8]) -> Result<(String, bool), StoreError> {
        let sha256 = sha256_hex(bytes);
        if self.contains(&sha256) {
            return Ok((sha256, false));
        }
        std::fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        atomic_write(&self.path(&sha256), bytes)?;
        Ok((sha256, true))
    }

    /// The stored bytes with this hash, if any.
    pub fn get(&self, sha256: &str) -> Option<Vec<u8>> {
        if !is_hash(sha256) {
            return None;
        }
        std::fs::read(self.path(sha256)).ok()
    }
}

/// 64 lowercase hex digits: the only names an asset can have (so a name
/// cannot leave the directory).
pub fn is_hash(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

impl AssetResolver for StoreAssets {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError> {
        mesh.check()?;
        let bytes = self.get(&mesh.sha256).ok_or_else(|| AssetError::Unreadable {
            file: mesh.file.clone(),
            reason: format!("not uploaded (PUT /v1/assets/{} first)", mesh.sha256),
        })?;
        mesh.verify(bytes)
    }
}
