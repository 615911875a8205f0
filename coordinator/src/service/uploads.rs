//! `PUT /v1/jobs/{id}/units/{unit}`: a worker's traced unit, merged into the job.

use super::error::ApiError;
use super::{AppState, WORKER_HEADER, blocking, spawn_finalize};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use lux_api::wire::UploadReply;

pub(super) async fn upload(
    State(state): State<AppState>,
    Path((id, unit)): Path<(String, String)>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<UploadReply>, ApiError> {
    state.coordinator.job(&id)?; // an unknown job is named before a malformed unit
    let unit: u32 = unit.parse().map_err(|_| ApiError::NotFound(format!("unit {unit:?} is not a unit index")))?;
    let worker = headers.get(WORKER_HEADER).and_then(|v| v.to_str().ok()).map(str::to_string);
    let coordinator = state.coordinator.clone();
    let uploaded = blocking(move || {
        let uploaded = coordinator.upload(&id, unit, &body, worker.as_deref())?;
        // Finalisation starts here, in the task that merged, not after the
        // await: a client that hangs up mid-merge (a worker killed while
        // uploading) drops this handler, but not the merge, and the job's
        // last unit must still start its finalisation.
        if let Some(entry) = &uploaded.completed {
            spawn_finalize(entry.clone(), coordinator.config().exr_precision);
        }
        Ok(uploaded)
    })
    .await?;
    Ok(Json(UploadReply { status: uploaded.status }))
}
