//! Integration tests of the transient core: physics against geometry and
//! closed forms, determinism, and the EXR chunk codec.

mod bvh;
mod chunk;
mod determinism;
mod estimators;
mod extremes;
mod gilded_digest;
mod horizon;
mod isa;
mod meshes;
mod mitsuba;
mod physics;
mod samplers;
mod support;
mod terrain;
