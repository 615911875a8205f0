//! How a client finds and authenticates to its coordinator: the shared flags and the bearer token.

use std::path::{Path, PathBuf};

/// Where the coordinator is and how to authenticate; flattened into every
/// client command and the worker, so they take the same flags.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnectArgs {
    /// Coordinator base URL.
    #[arg(long, env = "LUX_COORDINATOR", default_value_t = default_coordinator())]
    pub coordinator: String,
    /// Bearer token (required by coordinators not on loopback).
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true, conflicts_with = "token_file")]
    pub token: Option<String>,
    /// Read the bearer token from this file (a Docker or Kubernetes secret); surrounding whitespace is ignored.
    #[arg(long = "token-file", env = "LUX_TOKEN_FILE")]
    pub token_file: Option<PathBuf>,
}

/// The port `lux serve` listens on by default (on loopback).
pub const DEFAULT_PORT: u16 = 7878;

/// Where `lux serve` listens by default, as a client names it.
pub fn default_coordinator() -> String {
    format!("http://127.0.0.1:{DEFAULT_PORT}")
}

impl ConnectArgs {
    /// The token these flags name.
    pub fn token(&self) -> Result<Option<String>, TokenError> {
        resolve_token(self.token.as_deref(), self.token_file.as_deref())
    }

    /// A client for the coordinator these flags name.
    pub fn client(&self) -> Result<crate::Client, TokenError> {
        Ok(crate::Client::new(&self.coordinator, self.token()?))
    }
}

/// A token file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("reading the token file {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("the token file {0} is empty")]
    Empty(PathBuf),
    #[error("the token file {0} holds more than one line or word")]
    NotOneWord(PathBuf),
}

/// The bearer token from `--token` or `--token-file` (at most one is given; clap enforces it).
/// An empty `--token` means none; an unreadable or empty token file is an error, because an
/// operator who names a secret file expects it to be used.
pub fn resolve_token(token: Option<&str>, token_file: Option<&Path>) -> Result<Option<String>, TokenError> {
    if let Some(path) = token_file {
        let text =
            std::fs::read_to_string(path).map_err(|source| TokenError::Read { path: path.to_path_buf(), source })?;
        let token = text.trim();
        if token.is_empty() {
            return Err(TokenError::Empty(path.to_path_buf()));
        }
        if token.chars().any(|c| c.is_control() || c == ' ') {
            return Err(TokenError::NotOneWord(path.to_path_buf()));
        }
        return Ok(Some(token.to_string()));
    }
    Ok(token.filter(|t| !t.is_empty()).map(str::to_string))
}

#[cfg(test)]
mod tests {
    use super::resolve_token;

    #[test]
    fn token_file_is_trimmed_and_checked() {
        let dir = std::env::temp_dir().join(format!("lux-token-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let file = dir.join("token");
        std::fs::write(&file, "s3cret\n").expect("write");
        assert_eq!(resolve_token(None, Some(&file)).expect("ok").as_deref(), Some("s3cret"));
        std::fs::write(&file, "  \n").expect("write");
        let empty = resolve_token(None, Some(&file)).expect_err("empty file");
        assert!(empty.to_string().contains("is empty"), "{empty}");
        std::fs::write(&file, "one\ntwo\n").expect("write");
        assert!(resolve_token(None, Some(&file)).is_err());
        let missing = resolve_token(None, Some(&dir.join("nope"))).expect_err("missing file");
        assert!(missing.to_string().contains("nope"), "{missing}");
        assert_eq!(resolve_token(Some(""), None).expect("ok"), None);
        assert_eq!(resolve_token(Some("t"), None).expect("ok").as_deref(), Some("t"));
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
