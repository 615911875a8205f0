//! Mesh assets: how a scene names a mesh file (a relative path and its
//! SHA-256), and the resolver seam that turns that name into bytes.
//!
//! Validation asks a resolver, so a local render reads files under a root
//! directory while a cluster node can answer from a cache keyed by hash.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Component, Path, PathBuf};

/// A mesh file as a scene names it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshRef {
    /// Relative to the scene file, `/`-separated, never leaving its directory.
    pub file: String,
    /// Lowercase hex SHA-256 of the file's bytes.
    pub sha256: String,
}

/// Why a mesh's bytes could not be had.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssetError {
    #[error("file {file:?}: {reason}")]
    BadName { file: String, reason: &'static str },
    #[error("sha256 {0:?}: must be 64 lowercase hex digits")]
    BadHash(String),
    #[error("file {file:?}: {reason}")]
    Unreadable { file: String, reason: String },
    #[error("file {file:?}: its SHA-256 is {actual}, the scene says {expected}")]
    HashMismatch { file: String, expected: String, actual: String },
    #[error("file {file:?}: this scene was given no way to read mesh files")]
    NoResolver { file: String },
}

impl MeshRef {
    /// Checks the name and the hash's form (not the bytes).
    pub fn check(&self) -> Result<(), AssetError> {
        let bad = |reason| Err(AssetError::BadName { file: self.file.clone(), reason });
        if self.file.is_empty() || self.file.len() > 1024 {
            return bad("must be 1 to 1024 bytes long");
        }
        if self.file.contains('\\') || self.file.contains('\0') {
            return bad("must use / as the separator and hold no NUL");
        }
        let segments_ok = self.file.split('/').all(|seg| !seg.is_empty() && seg != "." && seg != "..");
        if !segments_ok || !Path::new(&self.file).components().all(|c| matches!(c, Component::Normal(_))) {
            return bad("must be a relative path without . or .. components");
        }
        if self.sha256.len() != 64 || !self.sha256.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
            return Err(AssetError::BadHash(self.sha256.clone()));
        }
        Ok(())
    }

    /// The bytes, if their hash is the one named.
    pub fn verify(&self, bytes: Vec<u8>) -> Result<Vec<u8>, AssetError> {
        let actual = sha256_hex(&bytes);
        if actual != self.sha256 {
            return Err(AssetError::HashMismatch { file: self.file.clone(), expected: self.sha256.clone(), actual });
        }
        Ok(bytes)
    }
}

/// Lowercase hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Gives a mesh's bytes, verified against its hash.
pub trait AssetResolver {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError>;
}

/// Resolves nothing: for scenes that have no meshes (a mesh is an error
/// naming its file).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoAssets;

impl AssetResolver for NoAssets {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError> {
        Err(AssetError::NoResolver { file: mesh.file.clone() })
    }
}

/// Reads mesh files under a root directory (the scene file's own).
#[derive(Debug, Clone)]
pub struct FsAssets {
    pub root: PathBuf,
}

impl FsAssets {
    /// Names `file` (relative to the root) by its current bytes' hash.
    pub fn hash_file(&self, file: &str) -> Result<MeshRef, AssetError> {
        let mut mesh = MeshRef { file: file.to_string(), sha256: "0".repeat(64) };
        mesh.check()?;
        let bytes = std::fs::read(self.root.join(file))
            .map_err(|e| AssetError::Unreadable { file: file.to_string(), reason: e.to_string() })?;
        mesh.sha256 = sha256_hex(&bytes);
        Ok(mesh)
    }
}

impl AssetResolver for FsAssets {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError> {
        mesh.check()?;
        let bytes = std::fs::read(self.root.join(&mesh.file))
            .map_err(|e| AssetError::Unreadable { file: mesh.file.clone(), reason: e.to_string() })?;
        mesh.verify(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_hashes_are_checked() {
        let hash = sha256_hex(b"abc");
        assert_eq!(hash, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        for file in ["../x.ply", "/etc/passwd", "a/./b.obj", "", "a\\b.obj"] {
            assert!(MeshRef { file: file.into(), sha256: hash.clone() }.check().is_err(), "{file}");
        }
        assert!(MeshRef { file: "m/a.ply".into(), sha256: "ABC".into() }.check().is_err());
        let good = MeshRef { file: "meshes/a.ply".into(), sha256: hash };
        assert!(good.check().is_ok());
        assert_eq!(good.verify(b"abc".to_vec()), Ok(b"abc".to_vec()));
        assert!(matches!(good.verify(b"abd".to_vec()), Err(AssetError::HashMismatch { .. })));
    }
}
