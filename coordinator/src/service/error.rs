//! The HTTP API's one error type: 4xx say what was wrong, 5xx stay generic and are logged.

use crate::state::OpError;
use crate::store::StoreError;
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use lux_api::wire::ErrorBody;

#[derive(Debug)]
pub enum ApiError {
    BadRequest(String),
    Unauthorized,
    /// 403: a cookie-authenticated request without its CSRF token, or from another origin.
    Forbidden(String),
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
            ApiError::Forbidden(m) => (StatusCode::FORBIDDEN, m),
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

impl From<OpError> for ApiError {
    fn from(e: OpError) -> ApiError {
        match e {
            OpError::NotFound(m) => ApiError::NotFound(m),
            OpError::Conflict(m) => ApiError::Conflict(m),
            OpError::Unprocessable(m) | OpError::Refused(m) => ApiError::Unprocessable(m),
            OpError::DiskFull(m) => ApiError::InsufficientStorage(m),
            OpError::Store(e) => e.into(),
            OpError::Finalize(e) => ApiError::Internal(e.to_string()),
        }
    }
}

/// A JSON body, or the 4xx that says what is wrong with it.
pub(super) fn json_body<T>(body: Result<axum::Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|axum::Json(v)| v).map_err(|e| match e {
        JsonRejection::JsonDataError(e) => ApiError::Unprocessable(format!("invalid job: {}", e.body_text())),
        // A body without a Content-Length that runs past the limit is cut
        // off while buffering: that is a 413, not malformed JSON.
        other if other.status() == StatusCode::PAYLOAD_TOO_LARGE => ApiError::PayloadTooLarge(other.body_text()),
        other => ApiError::BadRequest(other.body_text()),
    })
}
