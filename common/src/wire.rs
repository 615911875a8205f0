//! The JSON bodies the coordinator and workers exchange over `/v1` (pure data).

use crate::job::Unit;
use serde::{Deserialize, Serialize};

/// `POST /v1/leases` body.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaseRequest {
    /// A name for logs and metrics (host name, pod name).
    pub worker: String,
}

/// `POST /v1/leases` answer when there is work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaseGrant {
    pub lease_id: String,
    pub job_id: String,
    pub unit: Unit,
    /// Bins per part of the EXR chunk to upload.
    pub shard_bins: u32,
    /// Seconds the lease lives without a heartbeat.
    pub ttl_seconds: f64,
}

/// `PUT /v1/jobs/{id}/units/{unit}` answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UploadStatus {
    /// The unit's samples are now in the job's volume.
    Merged,
    /// The unit was already merged; nothing changed.
    Duplicate,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UploadReply {
    pub status: UploadStatus,
}

/// Every error answer: a message a person can act on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorBody {
    pub error: String,
}
