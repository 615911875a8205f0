//! The blocking HTTP client of the `/v1` API: raw answers for the worker's retry logic, typed calls for everything else.

use crate::wire::{
    Deleted, ErrorBody, HeartbeatReply, JobStatus, LeaseGrant, LeaseRequest, OutputList, PriorityRequest,
};
use lux_common::job::JobSpec;
use std::time::Duration;

/// A blocking HTTP client for the coordinator's API: bearer token, status
/// codes as values (not errors), bodies up to 1 GiB.
#[derive(Debug)]
pub struct Client {
    agent: ureq::Agent,
    base: String,
    token: Option<String>,
}

/// An HTTP answer, status and body.
#[derive(Debug)]
pub struct Answer {
    pub status: u16,
    pub body: Vec<u8>,
}

impl Client {
    pub fn new(base: &str, token: Option<String>) -> Client {
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs(5)))
            .timeout_global(Some(Duration::from_secs(300)))
            .build()
            .new_agent();
        Client { agent, base: base.trim_end_matches('/').to_string(), token }
    }

    fn auth<B>(&self, req: ureq::RequestBuilder<B>) -> ureq::RequestBuilder<B> {
        match &self.token {
            Some(t) => req.header("Authorization", format!("Bearer {t}")),
            None => req,
        }
    }

    fn answer(resp: Result<ureq::http::Response<ureq::Body>, ureq::Error>) -> Result<Answer, ureq::Error> {
        let mut resp = resp?;
        let status = resp.status().as_u16();
        let body = resp.body_mut().with_config().limit(1 << 30).read_to_vec()?;
        Ok(Answer { status, body })
    }

    pub fn post_json(&self, path: &str, body: &impl serde::Serialize) -> Result<Answer, ureq::Error> {
        Self::answer(self.auth(self.agent.post(format!("{}{path}", self.base))).send_json(body))
    }

    pub fn get(&self, path: &str) -> Result<Answer, ureq::Error> {
        Self::answer(self.auth(self.agent.get(format!("{}{path}", self.base))).call())
    }

    pub fn delete(&self, path: &str) -> Result<Answer, ureq::Error> {
        Self::answer(self.auth(self.agent.delete(format!("{}{path}", self.base))).call())
    }

    pub fn put_bytes(&self, path: &str, bytes: &[u8]) -> Result<Answer, ureq::Error> {
        self.put_bytes_as(path, bytes, None)
    }

    /// A PUT naming the uploading worker (`X-Lux-Worker`), so the coordinator
    /// can tell whose chunks it keeps rejecting.
    pub fn put_bytes_as(&self, path: &str, bytes: &[u8], worker: Option<&str>) -> Result<Answer, ureq::Error> {
        let mut req = self
            .auth(self.agent.put(format!("{}{path}", self.base)))
            .header("Content-Type", "application/octet-stream");
        if let Some(w) = worker {
            req = req.header("X-Lux-Worker", w);
        }
        Self::answer(req.send(bytes))
    }
}

/// A typed call that did not give the answer it asked for.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No HTTP answer: connection refused, reset, timed out.
    #[error("{0}")]
    Transport(#[from] ureq::Error),
    /// The coordinator answered with an error status and its message.
    #[error("coordinator answered {status}: {message}")]
    Status { status: u16, message: String },
    /// A 2xx answer whose body is not what the API documents.
    #[error("the coordinator's answer is not the documented JSON: {0}")]
    Decode(#[from] serde_json::Error),
}

impl Answer {
    /// Whether the status is 2xx.
    pub fn is_success(&self) -> bool {
        (200..300).contains(&self.status)
    }

    /// The JSON of a 2xx answer, or the error it carries.
    pub fn json<T: serde::de::DeserializeOwned>(&self) -> Result<T, ClientError> {
        if self.is_success() {
            Ok(serde_json::from_slice(&self.body)?)
        } else {
            Err(ClientError::Status { status: self.status, message: error_text(self) })
        }
    }
}

/// Typed calls, one per API operation a client makes.
impl Client {
    /// `POST /v1/jobs`: submits (or finds the same) job.
    pub fn submit(&self, spec: &JobSpec) -> Result<JobStatus, ClientError> {
        self.post_json("/v1/jobs", spec)?.json()
    }

    /// `POST /v1/jobs?priority=N`: submits (or finds the same) job; an
    /// existing job takes the priority, and a cancelled or failed one restarts.
    pub fn submit_at(&self, spec: &JobSpec, priority: i64) -> Result<JobStatus, ClientError> {
        self.post_json(&format!("/v1/jobs?priority={priority}"), spec)?.json()
    }

    /// `POST /v1/jobs/{id}/restart`: a cancelled or failed job renders again.
    pub fn restart(&self, id: &str) -> Result<JobStatus, ClientError> {
        self.post_json(&format!("/v1/jobs/{id}/restart"), &serde_json::json!({}))?.json()
    }

    /// `POST /v1/jobs/{id}/priority`.
    pub fn set_priority(&self, id: &str, priority: i64) -> Result<JobStatus, ClientError> {
        self.post_json(&format!("/v1/jobs/{id}/priority"), &PriorityRequest { priority })?.json()
    }

    /// `DELETE /v1/jobs/{id}`: the job and its store are gone.
    pub fn delete_job(&self, id: &str) -> Result<Deleted, ClientError> {
        self.delete(&format!("/v1/jobs/{id}"))?.json()
    }

    /// `GET /v1/jobs/{id}`.
    pub fn job(&self, id: &str) -> Result<JobStatus, ClientError> {
        self.get(&format!("/v1/jobs/{id}"))?.json()
    }

    /// `GET /v1/jobs`, in queue order.
    pub fn jobs(&self) -> Result<Vec<JobStatus>, ClientError> {
        self.get("/v1/jobs")?.json()
    }

    /// `GET /v1/jobs/{id}/spec`.
    pub fn spec(&self, id: &str) -> Result<JobSpec, ClientError> {
        self.get(&format!("/v1/jobs/{id}/spec"))?.json()
    }

    /// `POST /v1/jobs/{id}/cancel`.
    pub fn cancel(&self, id: &str) -> Result<JobStatus, ClientError> {
        self.post_json(&format!("/v1/jobs/{id}/cancel"), &serde_json::json!({}))?.json()
    }

    /// `GET /v1/jobs/{id}/outputs`.
    pub fn outputs(&self, id: &str) -> Result<OutputList, ClientError> {
        self.get(&format!("/v1/jobs/{id}/outputs"))?.json()
    }

    /// `GET /v1/jobs/{id}/outputs/{path}`: one output file's bytes.
    pub fn download(&self, id: &str, path: &str) -> Result<Vec<u8>, ClientError> {
        let answer = self.get(&format!("/v1/jobs/{id}/outputs/{path}"))?;
        if answer.status == 200 {
            Ok(answer.body)
        } else {
            Err(ClientError::Status { status: answer.status, message: error_text(&answer) })
        }
    }

    /// `POST /v1/leases`: a unit to trace, or `None` when there is no work (204).
    pub fn lease(&self, request: &LeaseRequest) -> Result<Option<LeaseGrant>, ClientError> {
        let answer = self.post_json("/v1/leases", request)?;
        if answer.status == 204 { Ok(None) } else { answer.json().map(Some) }
    }

    /// `POST /v1/leases/{lease}/heartbeat`.
    pub fn heartbeat(&self, lease_id: &str) -> Result<HeartbeatReply, ClientError> {
        self.post_json(&format!("/v1/leases/{lease_id}/heartbeat"), &serde_json::json!({}))?.json()
    }

    /// `PUT /v1/assets/{sha256}`: a mesh file the coordinator keeps by hash.
    pub fn put_asset(&self, sha256: &str, bytes: &[u8]) -> Result<(), ClientError> {
        let answer = self.put_bytes(&format!("/v1/assets/{sha256}"), bytes)?;
        if answer.is_success() {
            Ok(())
        } else {
            Err(ClientError::Status { status: answer.status, message: error_text(&answer) })
        }
    }

    /// `GET /v1/assets/{sha256}`: a mesh file's bytes (not yet verified).
    pub fn asset(&self, sha256: &str) -> Result<Vec<u8>, ClientError> {
        let answer = self.get(&format!("/v1/assets/{sha256}"))?;
        if answer.status == 200 {
            Ok(answer.body)
        } else {
            Err(ClientError::Status { status: answer.status, message: error_text(&answer) })
        }
    }

    /// `GET /healthz`: Ok when the coordinator answers 200.
    pub fn health(&self) -> Result<(), ClientError> {
        let answer = self.get("/healthz")?;
        if answer.status == 200 {
            Ok(())
        } else {
            Err(ClientError::Status { status: answer.status, message: error_text(&answer) })
        }
    }
}

/// The `error` message of an error answer, or its raw text.
pub fn error_text(answer: &Answer) -> String {
    serde_json::from_slice::<ErrorBody>(&answer.body)
        .map(|e| e.error)
        .unwrap_or_else(|_| String::from_utf8_lossy(&answer.body).into_owned())
}
