//! End-to-end tests of the `lux` binary: real processes, real files, real signals.

mod cluster;
mod hostile;
mod http;
mod local_render;
mod support;
