//! `/v1/assets/{sha256}`: mesh files by hash, uploaded by `lux submit`, fetched by workers.

use super::error::ApiError;
use super::{AppState, blocking};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

pub(super) async fn put(
    State(state): State<AppState>,
    Path(sha256): Path<String>,
    body: Bytes,
) -> Result<Response, ApiError> {
    let coordinator = state.coordinator.clone();
    let stored = blocking(move || Ok(coordinator.put_asset(&sha256, &body)?)).await?;
    let status = if stored.created { StatusCode::CREATED } else { StatusCode::OK };
    Ok((status, Json(stored)).into_response())
}

pub(super) async fn get(State(state): State<AppState>, Path(sha256): Path<String>) -> Result<Response, ApiError> {
    let coordinator = state.coordinator.clone();
    let bytes = blocking(move || Ok(coordinator.asset(&sha256)?)).await?;
    Ok(([(header::CONTENT_TYPE, "application/octet-stream")], bytes).into_response())
}
