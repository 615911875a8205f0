//! Lux Aurumque's coordinator: jobs, the durable store and reducer, finalisation, and the local render driver.

pub mod accumulator;
pub mod finalize;
pub mod job;
pub mod local;
pub mod store;
pub mod tonemap;
