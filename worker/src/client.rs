//! The blocking HTTP client workers and the `lux` CLI use to talk to a coordinator.

use lux_common::wire::ErrorBody;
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

/// The `error` message of an error answer, or its raw text.
pub fn error_text(answer: &Answer) -> String {
    serde_json::from_slice::<ErrorBody>(&answer.body)
        .map(|e| e.error)
        .unwrap_or_else(|_| String::from_utf8_lossy(&answer.body).into_owned())
}
