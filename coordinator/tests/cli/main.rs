//! End-to-end tests of the `lux` binary: real processes, real files, real signals.

mod assets;
mod browser;
mod cluster;
mod dashboard;
mod deploy;
mod faults;
mod feedback;
mod hostile;
mod http;
mod jobs;
mod kept_uploads;
mod load;
mod local_render;
mod movie;
mod openapi_schema;
mod robust;
mod support;
