//! Lux Aurumque's core: everything a worker needs to trace one unit of a
//! transient render, and nothing async.
//!
//! The pieces, in the order light meets them: a validated [`scene::Scene`]
//! (shapes, materials, camera), render [`settings::RenderSettings`] (time
//! bins, pulse, estimator, sampler), a deterministic [`sampler::SampleStream`] per
//! (seed, pixel, sample), the path [`integrator`], the per-tile
//! [`histogram::TileHistogram`] it deposits into, and the
//! [`chunk`] codec that carries a histogram as an OpenEXR file.
//! [`render::render_unit`] ties them together for one [`job::Unit`], on the
//! widest instruction set the CPU has ([`isa::Isa`]).

pub mod aggregate;
pub mod budget;
pub mod bvh;
pub mod camera;
pub mod chunk;
pub mod emitter_mask;
pub mod estimate;
pub mod estimator;
pub mod filter;
pub mod histogram;
pub mod integrator;
pub mod isa;
pub mod job;
pub mod light_path;
pub mod material;
pub mod mesh;
pub mod pulse;
pub mod pulse_kernel;
pub mod ray;
pub mod render;
pub mod sampler;
pub mod sampling;
pub mod scene;
pub mod scene_file;
pub mod settings;
pub mod shape;
pub mod shape_batch;
pub mod transform;

/// Speed of light in vacuum, metres per second (exact, by definition of the metre).
pub const SPEED_OF_LIGHT_M_PER_S: f64 = 299_792_458.0;
