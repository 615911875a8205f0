//! Rays, and spawning a ray off a surface without hitting that surface again.

use glam::DVec3;

/// A ray with a unit-length direction. Distances along it are metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    /// Unit length.
    pub dir: DVec3,
}

impl Ray {
    pub fn at(&self, t_m: f64) -> DVec3 {
        self.origin + self.dir * t_m
    }

    /// A ray leaving the surface point `point` (geometric normal `normal`) in
    /// direction `dir`. The origin is pushed off the surface, to the side `dir`
    /// goes, by a distance relative to the point's magnitude: a fixed epsilon
    /// is either too small for a 10 km scene or too large for a millimetre one.
    pub fn spawn(point: DVec3, normal: DVec3, dir: DVec3) -> Ray {
        let scale = 1.0 + point.abs().max_element();
        let offset = normal * (SPAWN_OFFSET_RELATIVE * scale);
        let origin = if dir.dot(normal) >= 0.0 { point + offset } else { point - offset };
        Ray { origin, dir }
    }
}

/// Relative spawn offset. Hit points computed in f64 carry an error of a few
/// ulps of their magnitude (~1e-16 relative); 1e-9 is far above that and far
/// below any length the time bins resolve (1 fs of light is 3e-7 m).
pub const SPAWN_OFFSET_RELATIVE: f64 = 1e-9;
