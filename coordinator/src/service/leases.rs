//! `/v1/leases`: workers take units and keep them alive.

use super::AppState;
use super::body::typed_body;
use super::error::ApiError;
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use lux_api::wire::{HeartbeatReply, LeaseFailure, LeaseRequest};
use std::time::Instant;

pub(super) async fn acquire(
    State(state): State<AppState>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Response, ApiError> {
    let request: LeaseRequest = typed_body(body, "LeaseRequest", "lease request")?;
    Ok(match state.coordinator.lease_within(&request.worker, request.memory_bytes, Instant::now())? {
        Some(grant) => Json(grant).into_response(),
        None => StatusCode::NO_CONTENT.into_response(),
    })
}

/// The body (`{}`) is read even though it carries nothing: a request body
/// left unread makes hyper close the connection after the answer, and a
/// client that reuses it for its next request (the upload) gets "peer
/// disconnected" (the load generator saw ~0.04 % of uploads fail so).
pub(super) async fn heartbeat(
    State(state): State<AppState>,
    Path(lease): Path<String>,
    _body: Bytes,
) -> Result<Json<HeartbeatReply>, ApiError> {
    Ok(Json(state.coordinator.heartbeat(&lease, Instant::now())?))
}

/// A worker gives its lease back because it cannot trace the unit.
pub(super) async fn fail(
    State(state): State<AppState>,
    Path(lease): Path<String>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<StatusCode, ApiError> {
    let failure: LeaseFailure = typed_body(body, "LeaseFailure", "lease failure")?;
    state.coordinator.lease_failed(&lease, &failure.reason)?;
    Ok(StatusCode::NO_CONTENT)
}
