//! `/v1/workers`: who holds which lease, how long since its heartbeat, and which jobs block whom.

use super::AppState;
use axum::Json;
use axum::extract::State;
use lux_api::wire::WorkerView;

pub(super) async fn list(State(state): State<AppState>) -> Json<Vec<WorkerView>> {
    Json(state.coordinator.workers())
}
