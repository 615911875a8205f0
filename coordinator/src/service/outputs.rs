//! `/v1/jobs/{id}/outputs`: a done job's files, served without leaving its output directory.

use super::error::ApiError;
use super::{AppState, blocking};
use axum::Json;
use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use lux_api::wire::OutputList;

pub(super) async fn list(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<OutputList>, ApiError> {
    let coordinator = state.coordinator.clone();
    Ok(Json(blocking(move || Ok(coordinator.outputs(&id)?)).await?))
}

pub(super) async fn get(
    State(state): State<AppState>,
    Path((id, path)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let root = state.coordinator.output_dir(&id)?;
    let rel = safe_relative(&path)
        .ok_or_else(|| ApiError::BadRequest(format!("{path:?} is not a plain relative output path")))?;
    let missing = || ApiError::NotFound(format!("job {id} has no output {path}"));
    let file = regular_file_under(&root, &rel).await.ok_or_else(missing)?;
    let bytes = tokio::fs::read(&file).await.map_err(|_| missing())?;
    let content_type = match rel.extension().and_then(|e| e.to_str()) {
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("mp4") => "video/mp4",
        _ => "application/octet-stream",
    };
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}

/// `root/rel` if every part of `rel` below `root` is a plain directory and
/// the last a regular file: no symbolic link is followed out of `root`.
async fn regular_file_under(root: &std::path::Path, rel: &std::path::Path) -> Option<std::path::PathBuf> {
    let mut path = root.to_path_buf();
    let parts: Vec<_> = rel.components().collect();
    for (i, part) in parts.iter().enumerate() {
        path.push(part);
        let kind = tokio::fs::symlink_metadata(&path).await.ok()?.file_type();
        let last = i + 1 == parts.len();
        if !(if last { kind.is_file() } else { kind.is_dir() }) {
            return None;
        }
    }
    Some(path)
}

/// A download path is a relative path of plain names: no `..`, no absolute
/// or hidden parts, so it cannot leave the job's output directory.
fn safe_relative(path: &str) -> Option<std::path::PathBuf> {
    let mut out = std::path::PathBuf::new();
    for part in path.split('/') {
        if part.is_empty()
            || part == "."
            || part == ".."
            || part.starts_with('.')
            || part.contains('\\')
            || part.contains('\0')
        {
            return None;
        }
        out.push(part);
    }
    (!out.as_os_str().is_empty()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::safe_relative;

    #[test]
    fn output_paths_cannot_escape() {
        assert!(safe_relative("frames/frame_0001.png").is_some());
        for bad in ["../job.json", "frames/../../x", "/etc/passwd", "", ".lux-store/jobs", "a//b", "a\\..\\b", "exr/."]
        {
            assert!(safe_relative(bad).is_none(), "{bad:?}");
        }
    }
}
