//! The HTTP API's one error type: 4xx say what was wrong, 5xx stay generic and are logged.

use crate::store::StoreError;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use lux_common::wire::ErrorBody;

#[derive(Debug)]
pub enum ApiError {
    BadRequest(String),
    Unauthorized,
    NotFound(String),
    Conflict(String),
    Unprocessable(String),
    PayloadTooLarge(String),
    /// 507: the data disk is full (the message says so; no paths or details).
    InsufficientStorage(String),
    Internal(String),
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, message) = match self {
            ApiError::BadRequest(m) => (StatusCode::BAD_REQUEST, m),
            ApiError::Unauthorized => (StatusCode::UNAUTHORIZED, "missing or wrong bearer token".to_string()),
            ApiError::NotFound(m) => (StatusCode::NOT_FOUND, m),
            ApiError::Conflict(m) => (StatusCode::CONFLICT, m),
            ApiError::Unprocessable(m) => (StatusCode::UNPROCESSABLE_ENTITY, m),
            ApiError::PayloadTooLarge(m) => (StatusCode::PAYLOAD_TOO_LARGE, m),
            ApiError::InsufficientStorage(m) => (StatusCode::INSUFFICIENT_STORAGE, m),
            ApiError::Internal(detail) => {
                tracing::error!(error = %detail, "internal error");
                (StatusCode::INTERNAL_SERVER_ERROR, "internal error; the coordinator's log has the details".to_string())
            }
        };
        (status, Json(ErrorBody { error: message })).into_response()
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        match e {
            StoreError::InvalidJob(_) | StoreError::Chunk(_) => ApiError::Unprocessable(e.to_string()),
            StoreError::UnknownJob(_) | StoreError::UnknownUnit { .. } => ApiError::NotFound(e.to_string()),
            StoreError::Cancelled(_) => ApiError::Conflict(e.to_string()),
            ref other if other.is_disk_full() => {
                tracing::error!(error = %other, "data disk full");
                ApiError::InsufficientStorage(
                    "the coordinator's data disk is full; retry once space is freed".to_string(),
                )
            }
            other => ApiError::Internal(other.to_string()),
        }
    }
}
