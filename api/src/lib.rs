//! The `/v1` protocol in one place: typed wire bodies, the blocking client, and how a client finds its coordinator.
//!
//! The coordinator serves these types, the worker and the `lux` client
//! commands read them, so both ends are typed by the same definitions.

pub mod client;
pub mod connect;
pub mod wire;

pub use client::{Answer, Client, ClientError, error_text};
pub use connect::{ConnectArgs, DEFAULT_PORT, TokenError, default_coordinator, resolve_token};
/// The error of a request that got no HTTP answer (connection refused, reset, timed out).
pub use ureq::Error as TransportError;
