//! The watertight ray/triangle test (Woop, Benthin and Wald, "Watertight
//! Ray/Triangle Intersection", JCGT 2013): rays never slip between triangles
//! that share an edge.

use crate::ray::Ray;
use glam::DVec3;

/// A ray prepared once for many triangle tests: the axis permutation that
/// makes the largest direction component z, and the shear to the ray's frame.
#[derive(Debug, Clone, Copy)]
pub struct TriangleRay {
    origin: DVec3,
    kx: usize,
    ky: usize,
    kz: usize,
    shear_x: f64,
    shear_y: f64,
    shear_z: f64,
}

/// A triangle hit: distance along the ray (metres) and barycentrics of the
/// second and third corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleHit {
    pub t_m: f64,
    pub b1: f64,
    pub b2: f64,
}

impl TriangleRay {
    /// A stand-in for scenes without triangles (never used for a test).
    pub const UNUSED: TriangleRay =
        TriangleRay { origin: DVec3::ZERO, kx: 0, ky: 1, kz: 2, shear_x: 0.0, shear_y: 0.0, shear_z: 0.0 };

    pub fn new(ray: &Ray) -> TriangleRay {
        let d = ray.dir;
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keep the winding: a negative z component mirrors the frame.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        TriangleRay {
            origin: ray.origin,
            kx,
            ky,
            kz,
            shear_x: d[kx] / d[kz],
            shear_y: d[ky] / d[kz],
            shear_z: 1.0 / d[kz],
        }
    }

    /// The hit of triangle (a, b, c) with t in (t_min_m, t_max_m), either side.
    #[inline(always)] // in the BVH's traversal (crate::isa::Isa::run_apart)
    pub fn hit(&self, a: DVec3, b: DVec3, c: DVec3, t_min_m: f64, t_max_m: f64) -> Option<TriangleHit> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let a = a - self.origin;
        let b = b - self.origin;
        let c = c - self.origin;
        let ax = a[kx] - self.shear_x * a[kz];
        let ay = a[ky] - self.shear_y * a[kz];
        let bx = b[kx] - self.shear_x * b[kz];
        let by = b[ky] - self.shear_y * b[kz];
        let cx = c[kx] - self.shear_x * c[kz];
        let cy = c[ky] - self.shear_y * c[kz];
        // Scaled barycentrics: edge functions in the ray's sheared frame.
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let az = self.shear_z * a[kz];
        let bz = self.shear_z * b[kz];
        let cz = self.shear_z * c[kz];
        let t_scaled = u * az + v * bz + w * cz;
        let inv_det = 1.0 / det;
        let t_m = t_scaled * inv_det;
        if !(t_m > t_min_m && t_m < t_max_m) {
            return None;
        }
        Some(TriangleHit { t_m, b1: v * inv_det, b2: w * inv_det })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(origin: DVec3, dir: DVec3) -> TriangleRay {
        TriangleRay::new(&Ray { origin, dir: dir.normalize() })
    }

    #[test]
    fn hits_and_misses() {
        let (a, b, c) = (DVec3::new(-1.0, -1.0, -2.0), DVec3::new(1.0, -1.0, -2.0), DVec3::new(0.0, 1.0, -2.0));
        let hit = ray(DVec3::ZERO, -DVec3::Z).hit(a, b, c, 0.0, f64::INFINITY).expect("hit");
        assert!((hit.t_m - 2.0).abs() < 1e-12);
        // Barycentrics reproduce the point (0, 0, -2).
        let p = a + (b - a) * hit.b1 + (c - a) * hit.b2;
        assert!((p - DVec3::new(0.0, 0.0, -2.0)).length() < 1e-12);
        // From behind too (the test is two-sided), and misses outside.
        assert!(ray(DVec3::new(0.0, 0.0, -4.0), DVec3::Z).hit(a, b, c, 0.0, f64::INFINITY).is_some());
        assert!(ray(DVec3::ZERO, DVec3::new(2.0, 0.0, -1.0)).hit(a, b, c, 0.0, f64::INFINITY).is_none());
        assert!(ray(DVec3::ZERO, -DVec3::Z).hit(a, b, c, 0.0, 1.9).is_none());
    }

    /// Rays aimed exactly at a shared edge, and at the shared vertex of a
    /// fan, hit at least one of the triangles: nothing slips through.
    #[test]
    fn shared_edges_are_watertight() {
        let centre = DVec3::new(0.1, 0.2, -3.0);
        let ring: Vec<DVec3> = (0..7)
            .map(|k| {
                let phi = k as f64 * std::f64::consts::TAU / 7.0;
                centre + DVec3::new(phi.cos(), phi.sin(), 0.3 * (3.0 * phi).sin())
            })
            .collect();
        let origin = DVec3::new(0.3, -0.1, 0.5);
        let mut targets = vec![centre];
        for corner in &ring {
            for s in 1..50 {
                targets.push(centre + (*corner - centre) * (s as f64 / 50.0));
            }
        }
        for target in targets {
            let r = ray(origin, target - origin);
            let hits = (0..7).filter(|&k| r.hit(centre, ring[k], ring[(k + 1) % 7], 0.0, f64::INFINITY).is_some());
            assert!(hits.count() >= 1, "a ray toward {target:?} slipped through");
        }
    }
}
