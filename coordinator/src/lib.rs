//! Lux Aurumque's coordinator: the store of jobs, the operations on them, the HTTP service, finalisation, the local render, and the `lux` CLI.
//!
//! Data flows one way: a [`job`] is planned into units; workers (or the
//! [`local`] render) trace them and hand their chunks to the [`state`]'s
//! operations, which merge them into the [`store`]; a complete job is
//! written out by [`finalize`]. The [`service`] serves those operations over
//! HTTP; [`cli`] is the `lux` command line.

pub mod cli;
pub mod finalize;
pub mod job;
pub mod local;
pub mod service;
pub mod state;
pub mod store;
