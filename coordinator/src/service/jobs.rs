//! `/v1/jobs`: submit, list, status, spec, cancel and the early preview.

use super::body::typed_body;
use super::error::ApiError;
use super::{AppState, blocking};
use crate::job::JobSpec;
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use lux_api::wire::JobStatus;

pub(super) async fn create(
    State(state): State<AppState>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Response, ApiError> {
    let spec: JobSpec = typed_body(body, "JobSpec", "job")?;
    let coordinator = state.coordinator.clone();
    let (entry, created) = blocking(move || Ok(coordinator.submit(&spec)?)).await?;
    let status = if created { StatusCode::CREATED } else { StatusCode::OK };
    let location = format!("/v1/jobs/{}", entry.store.job.id);
    Ok((status, [(header::LOCATION, location)], Json(state.coordinator.status_of(&entry))).into_response())
}

pub(super) async fn list(State(state): State<AppState>) -> Json<Vec<JobStatus>> {
    Json(state.coordinator.jobs())
}

pub(super) async fn status(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobStatus>, ApiError> {
    Ok(Json(state.coordinator.job(&id)?))
}

pub(super) async fn spec(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobSpec>, ApiError> {
    Ok(Json(state.coordinator.spec(&id)?))
}

pub(super) async fn cancel(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobStatus>, ApiError> {
    Ok(Json(state.coordinator.cancel(&id)?))
}

pub(super) async fn preview(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let coordinator = state.coordinator.clone();
    let png = {
        let id = id.clone();
        blocking(move || Ok(coordinator.preview(&id)?)).await?
    };
    match png {
        Some(bytes) => Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response()),
        None => Err(ApiError::Conflict(format!("job {id} has no merged unit yet; its preview does not exist"))),
    }
}
