//! Lux Aurumque's coordinator: jobs, the durable store and reducer, finalisation, and the local render driver.

pub mod accumulator;
pub mod api_error;
pub mod bench;
pub mod finalize;
pub mod job;
pub mod leases;
pub mod local;
pub mod registry;
pub mod server;
pub mod store;
pub mod tonemap;
