//! `/v1/jobs`: submit, list, status, spec, cancel, restart, priority, delete, the early preview (steady or one bin) and the live energy curve.

use super::body::typed_body;
use super::error::ApiError;
use super::{AppState, blocking};
use crate::job::JobSpec;
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use lux_api::wire::{Deleted, JobStatus, LiveEnergy, PriorityRequest};

/// `POST /v1/jobs?priority=N`: the priority is not part of the spec, so it
/// changes neither the job's id nor what a re-submission finds.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SubmitQuery {
    priority: Option<i64>,
}

pub(super) async fn create(
    State(state): State<AppState>,
    query: Result<Query<SubmitQuery>, axum::extract::rejection::QueryRejection>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Response, ApiError> {
    let Query(query) = query.map_err(|e| ApiError::BadRequest(e.body_text()))?;
    let spec: JobSpec = typed_body(body, "JobSpec", "job")?;
    let coordinator = state.coordinator.clone();
    let submitted = blocking(move || Ok(coordinator.submit_with(&spec, query.priority)?)).await?;
    let (entry, created) = (submitted.entry, submitted.created);
    if let Some(job) = submitted.finalize {
        super::spawn_finalize(job, state.coordinator.config().exr_precision);
    }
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

pub(super) async fn restart(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobStatus>, ApiError> {
    let coordinator = state.coordinator.clone();
    let (status, finalize) = blocking(move || Ok(coordinator.restart(&id)?)).await?;
    if let Some(job) = finalize {
        super::spawn_finalize(job, state.coordinator.config().exr_precision);
    }
    Ok(Json(status))
}

pub(super) async fn priority(
    State(state): State<AppState>,
    Path(id): Path<String>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Json<JobStatus>, ApiError> {
    let PriorityRequest { priority } = typed_body(body, "PriorityRequest", "priority")?;
    let coordinator = state.coordinator.clone();
    Ok(Json(blocking(move || Ok(coordinator.set_priority(&id, priority)?)).await?))
}

pub(super) async fn delete(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<Deleted>, ApiError> {
    let coordinator = state.coordinator.clone();
    Ok(Json(blocking(move || Ok(coordinator.delete(&id)?)).await?))
}

/// `GET /v1/jobs/{id}/preview.png?bin=N&max_width=W`: without `bin` the
/// steady image, with it that time bin at the job's one exposure. Other
/// parameters are ignored (the dashboard adds one to defeat caching as units merge).
#[derive(Debug, serde::Deserialize)]
pub(super) struct PreviewQuery {
    bin: Option<u32>,
    max_width: Option<u32>,
}

pub(super) async fn preview(
    State(state): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<PreviewQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(query) = query.map_err(|e| ApiError::BadRequest(e.body_text()))?;
    let coordinator = state.coordinator.clone();
    let png = {
        let id = id.clone();
        blocking(move || match query.bin {
            Some(bin) => Ok(coordinator.bin_preview(&id, bin, query.max_width)?),
            None => Ok(coordinator.preview(&id)?),
        })
        .await?
    };
    match png {
        Some(bytes) => Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response()),
        None => Err(ApiError::Conflict(format!("job {id} has no merged unit yet; its preview does not exist"))),
    }
}

pub(super) async fn energy(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<LiveEnergy>, ApiError> {
    let coordinator = state.coordinator.clone();
    Ok(Json(blocking(move || Ok(coordinator.energy(&id)?)).await?))
}
