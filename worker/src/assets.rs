//! Mesh files for the jobs a worker traces: fetched from the coordinator by hash, verified, cached on disk.

use lux_api::Client;
use lux_common::scene::{AssetError, AssetResolver, MeshRef};
use std::path::PathBuf;

/// Resolves a job's meshes through the coordinator (`GET /v1/assets/{sha256}`),
/// keeping each verified file in `cache` under its hash. A cache that cannot
/// be written (a read-only file system) only costs a refetch.
#[derive(Debug)]
pub struct CoordinatorAssets<'a> {
    pub client: &'a Client,
    pub cache: PathBuf,
}

impl AssetResolver for CoordinatorAssets<'_> {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError> {
        mesh.check()?;
        let cached = self.cache.join(&mesh.sha256);
        if let Ok(bytes) = std::fs::read(&cached) {
            if let Ok(bytes) = mesh.verify(bytes) {
                return Ok(bytes);
            }
        }
        let bytes = self.client.asset(&mesh.sha256).map_err(|e| AssetError::Unreadable {
            file: mesh.file.clone(),
            reason: format!("fetching it from the coordinator: {e}"),
        })?;
        let bytes = mesh.verify(bytes)?;
        let tmp = self.cache.join(format!(".{}.tmp-{}", mesh.sha256, std::process::id()));
        let written = std::fs::create_dir_all(&self.cache)
            .and_then(|()| std::fs::write(&tmp, &bytes))
            .and_then(|()| std::fs::rename(&tmp, &cached));
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            tracing::debug!(error = %e, cache = %self.cache.display(), "mesh cache not written");
        }
        Ok(bytes)
    }
}
