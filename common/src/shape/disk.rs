//! The disk: the unit disk placed by an affine transform (an ellipse in general).

use super::{ShapeSample, area_sample};
use crate::ray::Ray;
use crate::transform::Transform;
use glam::{DVec2, DVec3};

/// The unit disk x² + y² ≤ 1, z = 0, placed by an affine transform (so an
/// ellipse in general). It faces the transformed +z normal.
#[derive(Debug, Clone, PartialEq)]
pub struct Disk {
    to_world: Transform,
    center: DVec3,
    normal: DVec3,
    area_m2: f64,
}

impl Disk {
    /// `None` when the transform flattens the disk.
    pub fn new(to_world: Transform) -> Option<Disk> {
        let area_m2 = std::f64::consts::PI * to_world.vector(DVec3::X).cross(to_world.vector(DVec3::Y)).length();
        let normal = to_world.normal(DVec3::Z).normalize_or_zero();
        if !(area_m2 > 0.0 && area_m2.is_finite()) || normal == DVec3::ZERO {
            return None;
        }
        Some(Disk { center: to_world.point(DVec3::ZERO), to_world, normal, area_m2 })
    }
    pub fn normal(&self) -> DVec3 {
        self.normal
    }
    pub fn center(&self) -> DVec3 {
        self.center
    }
    pub fn area_m2(&self) -> f64 {
        self.area_m2
    }

    /// The ellipse's largest distance from its centre, metres: the larger
    /// singular value of its two axes (`to_world` of x and y), whatever
    /// their lengths and angle.
    pub fn outer_radius_m(&self) -> f64 {
        let a = self.to_world.vector(DVec3::X);
        let b = self.to_world.vector(DVec3::Y);
        let (aa, bb, ab) = (a.dot(a), b.dot(b), a.dot(b));
        (0.5 * (aa + bb + ((aa - bb) * (aa - bb) + 4.0 * ab * ab).sqrt())).sqrt()
    }

    /// Axis-aligned bounds: the centre ± the ellipse's extent along each axis.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let a = self.to_world.vector(DVec3::X);
        let b = self.to_world.vector(DVec3::Y);
        let half = (a * a + b * b).map(f64::sqrt);
        (self.center - half, self.center + half)
    }

    #[inline]
    pub fn hit_distance(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<f64> {
        let denom = self.normal.dot(ray.dir);
        if denom.abs() < 1e-14 {
            return None;
        }
        let t = (self.center - ray.origin).dot(self.normal) / denom;
        if !(t > t_min_m && t < t_max_m) {
            return None;
        }
        let local = self.to_world.inverse_point(ray.at(t));
        (local.x * local.x + local.y * local.y <= 1.0).then_some(t)
    }

    /// The point `u` maps to, uniformly by area: uniform on the unit disk,
    /// and an affine map keeps it uniform.
    pub(super) fn point_at(&self, u: DVec2) -> DVec3 {
        let r = u.x.sqrt();
        let phi = std::f64::consts::TAU * u.y;
        self.to_world.point(DVec3::new(r * phi.cos(), r * phi.sin(), 0.0))
    }

    pub(super) fn sample_toward(&self, reference: DVec3, u: DVec2) -> Option<ShapeSample> {
        area_sample(reference, self.point_at(u), self.normal, self.area_m2)
    }
}
