//! End-to-end tests of the `lux` binary: real processes, real files, real signals.

mod local_render;
