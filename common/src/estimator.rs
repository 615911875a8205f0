//! How a path finds light: the estimator strategy and the path-length limits the integrator obeys.

use serde::{Deserialize, Serialize};

/// How light is found. The integrator asks the estimator two questions
/// (sample a light here? how much does an emitter hit count?) instead of
/// branching on a flag, so a new strategy is one new variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Estimator {
    /// Only paths that hit an emitter by BSDF sampling count (the original
    /// toy's estimator; a baseline).
    Brute,
    /// Next-event estimation: at every diffuse vertex a shadow ray to a point
    /// sampled on an emitter, combined with BSDF-sampled emitter hits by
    /// multiple importance sampling (power heuristic).
    #[default]
    Nee,
    /// Next-event estimation, and each diffuse camera vertex also connected
    /// to the vertex of one light path per camera path (a point on an
    /// emitter and the diffuse surface its cosine-weighted ray lights
    /// first); the three strategies weighted by the power heuristic
    /// (`light_path.rs`). Costs one ray more per path and one shadow ray
    /// more per diffuse vertex than `nee`, and finds light that reaches the
    /// walls by way of a brightly lit spot, such as the ceiling above a
    /// small light, far more often.
    Connect,
}

impl Estimator {
    /// Whether a shadow ray to a sampled light point is traced at a vertex
    /// with a diffuse lobe.
    #[inline]
    pub fn samples_lights(self) -> bool {
        matches!(self, Estimator::Nee | Estimator::Connect)
    }

    /// Whether diffuse camera vertices are connected to a light path's vertex.
    #[inline]
    pub fn connects_light_vertices(self) -> bool {
        self == Estimator::Connect
    }

    /// The MIS weight of an emitter found by BSDF sampling, given the
    /// previous vertex's lobe was specular (`after_specular`), the BSDF's pdf
    /// of the direction and the light sampler's pdf of the same point
    /// (solid angle, light choice included). `pdf_light` is only called when
    /// the light sampler could have produced the point. `pdf_connection` is
    /// the light-vertex connection's pdf of the same path in the same
    /// measure ([`crate::light_path::connection_pdf`]; 0 where it could not
    /// have produced it).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn emitter_hit_weight(
        self,
        after_specular: bool,
        pdf_bsdf: f64,
        pdf_light: impl FnOnce() -> f64,
        pdf_connection: f64,
    ) -> f64 {
        match self {
            Estimator::Brute => 1.0,
            Estimator::Nee | Estimator::Connect if after_specular => 1.0,
            Estimator::Nee | Estimator::Connect => {
                crate::light_path::power_heuristic3(pdf_bsdf, pdf_light(), pdf_connection)
            }
        }
    }
}

/// What bounds a path: the estimator and the depth limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSettings {
    pub estimator: Estimator,
    /// Maximum number of segments from the camera; light is collected from
    /// paths of up to `max_depth − 1` bounces.
    pub max_depth: u32,
    /// Russian roulette applies to continuations after bounce k for k greater than this.
    pub russian_roulette_after: u32,
    /// Optical length, metres, past which no light reaches the time window:
    /// a path that has travelled farther is ended, since every later
    /// contribution would arrive after the window's end (and the pulse's
    /// tail). Infinite where time does not matter (the steady-state reference).
    pub horizon_m: f64,
}
