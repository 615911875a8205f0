//! The pinhole camera: image coordinates to primary rays.

use crate::ray::Ray;
use glam::DVec3;

/// A pinhole camera. Image coordinates (s, t) in [0, 1)² run left to right
/// and top to bottom; pixel (x, y) of a W × H image covers
/// ((x + u) / W, (y + v) / H) for u, v in [0, 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    origin: DVec3,
    /// Image-plane point at (s, t) = (0, 0), one metre in front of the pinhole.
    top_left: DVec3,
    /// Full image width and height vectors on that plane.
    horizontal: DVec3,
    vertical: DVec3,
    forward: DVec3,
    /// Distance of the near clip plane from the pinhole, metres.
    near_clip_m: f64,
}

impl Camera {
    /// `vfov_deg`: vertical field of view, degrees. `aspect`: width / height.
    /// The caller guarantees look_from ≠ look_at, up not parallel to the view
    /// direction, 0 < vfov < 180 and aspect > 0 (the scene validator checks).
    pub fn new(look_from: DVec3, look_at: DVec3, up: DVec3, vfov_deg: f64, aspect: f64) -> Camera {
        let forward = (look_at - look_from).normalize();
        let right = forward.cross(up).normalize();
        let true_up = right.cross(forward);
        let half_h = (vfov_deg.to_radians() * 0.5).tan();
        let half_w = half_h * aspect;
        let top_left = look_from + forward - right * half_w + true_up * half_h;
        Camera {
            origin: look_from,
            top_left,
            horizontal: right * (2.0 * half_w),
            vertical: -true_up * (2.0 * half_h),
            forward,
            near_clip_m: 0.0,
        }
    }

    /// The same camera with primary rays starting on the plane `near_clip_m`
    /// in front of the pinhole (Mitsuba's near clip: nothing nearer is seen,
    /// and the path's length counts from the plane).
    pub fn with_near_clip(mut self, near_clip_m: f64) -> Camera {
        self.near_clip_m = near_clip_m;
        self
    }

    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// The primary ray through image coordinates (s, t).
    #[inline]
    pub fn ray(&self, s: f64, t: f64) -> Ray {
        let target = self.top_left + self.horizontal * s + self.vertical * t;
        let dir = (target - self.origin).normalize();
        if self.near_clip_m > 0.0 {
            return Ray { origin: self.origin + dir * (self.near_clip_m / dir.dot(self.forward)), dir };
        }
        Ray { origin: self.origin, dir }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera::new(DVec3::new(0.0, 0.27, 0.85), DVec3::new(0.0, 0.27, 0.0), DVec3::Y, 40.0, 4.0 / 3.0)
    }

    #[test]
    fn centre_ray_looks_at_target() {
        let r = camera().ray(0.5, 0.5);
        assert!((r.dir - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
    }

    #[test]
    fn top_edge_is_half_fov_up() {
        let r = camera().ray(0.5, 0.0);
        let angle = r.dir.y.atan2(-r.dir.z).to_degrees();
        assert!((angle - 20.0).abs() < 1e-9, "{angle}");
        // Left of the image is −x.
        assert!(camera().ray(0.0, 0.5).dir.x < 0.0);
    }
}
