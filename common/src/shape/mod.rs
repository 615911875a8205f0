//! Shapes: ray intersection, and sampling a shape as seen from a point (for lights).

use crate::mesh::{Mesh, TriangleRay};
use crate::ray::Ray;
use crate::sampling::{Frame, square_to_uniform_cone, uniform_cone_pdf};
use glam::{DVec2, DVec3};
use std::sync::Arc;

mod disk;
pub use disk::Disk;

/// The closed set of shapes. A mesh is one shape of many primitives (its
/// triangles); every other shape is one primitive.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Sphere(Sphere),
    Quad(Quad),
    Disk(Disk),
    /// Shared, so the aggregate and the scene hold one copy of a large mesh.
    Mesh(Arc<Mesh>),
}

/// A point sampled uniformly by area as seen from `reference`: the area pdf
/// 1/A converted to solid angle, d² / (|cos θ_light| A).
pub(crate) fn area_sample(reference: DVec3, point: DVec3, normal: DVec3, area_m2: f64) -> Option<ShapeSample> {
    let to = point - reference;
    let d2 = to.length_squared();
    let distance_m = d2.sqrt();
    if !(distance_m > 0.0) {
        return None;
    }
    let wi = to / distance_m;
    let cos_light = normal.dot(wi).abs();
    if cos_light <= 0.0 {
        return None;
    }
    Some(ShapeSample { point, normal, wi, distance_m, pdf: d2 / (cos_light * area_m2) })
}

/// The solid-angle pdf of an area-sampled point hit at distance `t_m` along `wi`.
fn area_pdf(wi: DVec3, normal: DVec3, t_m: f64, area_m2: f64) -> f64 {
    let cos_light = normal.dot(wi).abs();
    if cos_light <= 0.0 {
        return 0.0;
    }
    t_m * t_m / (cos_light * area_m2)
}

#[derive(Debug, Clone, PartialEq)]
pub struct Sphere {
    pub center: DVec3,
    /// Metres, > 0.
    pub radius: f64,
}

/// A parallelogram: `corner + a·edge_u + b·edge_v` for a, b in [0, 1]. Its
/// normal is `edge_u × edge_v` (normalised); an emitting quad emits on that side.
#[derive(Debug, Clone, PartialEq)]
pub struct Quad {
    corner: DVec3,
    edge_u: DVec3,
    edge_v: DVec3,
    normal: DVec3,
    /// `n / (n·n)` for the unnormalised normal n: maps a plane point to (a, b).
    w: DVec3,
    plane_offset: f64,
    area_m2: f64,
}

impl Quad {
    /// The unit normal n and the offset n·p of the quad's plane.
    pub(crate) fn plane(&self) -> (DVec3, f64) {
        (self.normal, self.plane_offset)
    }

    /// `None` when the edges are degenerate (parallel or zero length).
    pub fn new(corner: DVec3, edge_u: DVec3, edge_v: DVec3) -> Option<Quad> {
        let n = edge_u.cross(edge_v);
        let area_m2 = n.length();
        if !(area_m2 > 0.0) || !area_m2.is_finite() {
            return None;
        }
        let normal = n / area_m2;
        Some(Quad { corner, edge_u, edge_v, normal, w: n / n.dot(n), plane_offset: normal.dot(corner), area_m2 })
    }

    pub fn corner(&self) -> DVec3 {
        self.corner
    }
    pub fn edge_u(&self) -> DVec3 {
        self.edge_u
    }
    pub fn edge_v(&self) -> DVec3 {
        self.edge_v
    }
    pub fn normal(&self) -> DVec3 {
        self.normal
    }
    pub fn area_m2(&self) -> f64 {
        self.area_m2
    }
}

/// Where a ray meets a shape.
#[derive(Debug, Clone, Copy)]
pub struct ShapeHit {
    /// Distance along the ray, metres.
    pub t_m: f64,
    pub point: DVec3,
    /// Geometric unit normal, not flipped toward the ray: outward (sphere),
    /// `edge_u × edge_v` (quad), transformed +z (disk), or the triangle's
    /// (b − a) × (c − a) (mesh).
    pub normal: DVec3,
    /// The normal shading uses: interpolated vertex normals on a mesh that
    /// has them, else the geometric normal.
    pub shading_normal: DVec3,
}

/// A point on a shape chosen as seen from a reference point, with the
/// solid-angle pdf of choosing its direction.
#[derive(Debug, Clone, Copy)]
pub struct ShapeSample {
    pub point: DVec3,
    pub normal: DVec3,
    /// Unit direction from the reference point to `point`.
    pub wi: DVec3,
    pub distance_m: f64,
    /// Per steradian.
    pub pdf: f64,
}

/// A point chosen uniformly by area on a shape (where an emitter's light
/// leaves from), with the geometric normal its emitting side faces.
#[derive(Debug, Clone, Copy)]
pub struct AreaSample {
    pub point: DVec3,
    pub normal: DVec3,
    /// Per square metre: 1 / area.
    pub pdf_area: f64,
}

impl Shape {
    /// How many primitives the aggregate holds for this shape.
    pub fn primitive_count(&self) -> usize {
        match self {
            Shape::Mesh(m) => m.triangle_count(),
            _ => 1,
        }
    }

    /// Axis-aligned bounds of primitive `index`, metres.
    pub fn primitive_bounds(&self, index: u32) -> (DVec3, DVec3) {
        match self {
            Shape::Sphere(s) => (s.center - DVec3::splat(s.radius), s.center + DVec3::splat(s.radius)),
            Shape::Quad(q) => {
                let corners = [q.corner, q.corner + q.edge_u, q.corner + q.edge_v, q.corner + q.edge_u + q.edge_v];
                bounds_of(&corners)
            }
            Shape::Disk(d) => d.bounds(),
            Shape::Mesh(m) => bounds_of(&m.corners(index)),
        }
    }

    /// Distance to primitive `index` with `t_min_m < t < t_max_m`; `tri` is
    /// `ray` prepared for triangle tests.
    /// Out of line, as the compiler had chosen for the tracer's loop (which
    /// calls it for a scanned scene's disks and meshes).
    #[inline(never)]
    pub fn hit_primitive(&self, index: u32, ray: &Ray, tri: &TriangleRay, t_min_m: f64, t_max_m: f64) -> Option<f64> {
        self.hit_primitive_inlined(index, ray, tri, t_min_m, t_max_m)
    }

    /// [`Shape::hit_primitive`], always inlined: the BVH's traversal holds it
    /// (its primitives' tests had been a call each).
    #[inline(always)]
    pub fn hit_primitive_inlined(
        &self,
        index: u32,
        ray: &Ray,
        tri: &TriangleRay,
        t_min_m: f64,
        t_max_m: f64,
    ) -> Option<f64> {
        match self {
            Shape::Sphere(s) => s.hit_distance(ray, t_min_m, t_max_m),
            Shape::Quad(q) => q.hit_distance(ray, t_min_m, t_max_m),
            Shape::Disk(d) => d.hit_distance(ray, t_min_m, t_max_m),
            Shape::Mesh(m) => m.hit_distance(index, tri, t_min_m, t_max_m),
        }
    }

    /// Nearest hit with `t_min_m < t < t_max_m` (a mesh by a scan over its
    /// triangles: for tests and single shapes; scenes use the aggregate).
    pub fn intersect(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<ShapeHit> {
        let tri = TriangleRay::new(ray);
        let mut best = None;
        let mut t_max = t_max_m;
        for i in 0..self.primitive_count() as u32 {
            if let Some(t) = self.hit_primitive(i, ray, &tri, t_min_m, t_max) {
                t_max = t;
                best = Some(i);
            }
        }
        best.map(|i| self.surface_at(ray, t_max, i))
    }

    /// The hit record of primitive `primitive` at distance `t_m` along a ray known to hit it.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn surface_at(&self, ray: &Ray, t_m: f64, primitive: u32) -> ShapeHit {
        let point = ray.at(t_m);
        let normal = match self {
            Shape::Sphere(s) => (point - s.center) * (1.0 / s.radius),
            Shape::Quad(q) => q.normal,
            Shape::Disk(d) => d.normal(),
            Shape::Mesh(m) => {
                let (normal, shading_normal) = m.normals_at(primitive, ray, t_m);
                return ShapeHit { t_m, point, normal, shading_normal };
            }
        };
        ShapeHit { t_m, point, normal, shading_normal: normal }
    }

    /// Surface area, m² (for choosing lights by power).
    pub fn area_m2(&self) -> f64 {
        match self {
            Shape::Sphere(s) => 4.0 * std::f64::consts::PI * s.radius * s.radius,
            Shape::Quad(q) => q.area_m2,
            Shape::Disk(d) => d.area_m2(),
            Shape::Mesh(m) => m.area_m2(),
        }
    }

    /// Samples a direction from `reference` toward the shape. Spheres are
    /// sampled uniformly in the cone they subtend; quads, disks and meshes
    /// uniformly by area.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn sample_toward(&self, reference: DVec3, u: DVec2) -> Option<ShapeSample> {
        match self {
            Shape::Sphere(s) => s.sample_toward(reference, u),
            Shape::Quad(q) => q.sample_toward(reference, u),
            Shape::Disk(d) => d.sample_toward(reference, u),
            Shape::Mesh(m) => {
                let (point, normal) = m.sample_point(u);
                area_sample(reference, point, normal, m.area_m2())
            }
        }
    }

    /// A point uniformly by area over the whole shape (a light path's start).
    pub fn sample_area(&self, u: DVec2) -> AreaSample {
        let (point, normal) = match self {
            Shape::Sphere(s) => {
                let n = crate::sampling::square_to_uniform_sphere(u);
                (s.center + n * s.radius, n)
            }
            Shape::Quad(q) => (q.point_at(u), q.normal),
            Shape::Disk(d) => (d.point_at(u), d.normal()),
            Shape::Mesh(m) => m.sample_point(u),
        };
        AreaSample { point, normal, pdf_area: 1.0 / self.area_m2() }
    }

    /// Solid-angle pdf of [`Shape::sample_toward`] choosing the point `hit`
    /// (reached from `reference` along unit direction `wi`).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn pdf_toward(&self, reference: DVec3, wi: DVec3, hit: &ShapeHit) -> f64 {
        match self {
            Shape::Sphere(s) => s.pdf_toward(reference),
            Shape::Quad(q) => q.pdf_toward(wi, hit),
            Shape::Disk(d) => area_pdf(wi, d.normal(), hit.t_m, d.area_m2()),
            Shape::Mesh(m) => area_pdf(wi, hit.normal, hit.t_m, m.area_m2()),
        }
    }

    /// A sphere holding the whole shape: what the tracer's loop tests each
    /// vertex against ([`crate::scene::Scene::emitters_beyond`]), without a
    /// square root. [`Shape::distance_lower_bound_m`] is not used there: for
    /// a quad or disk it is the distance to the plane, zero all over the
    /// ceiling around a ceiling light.
    pub fn bounding_sphere(&self) -> BoundingSphere {
        let of_box =
            |(lo, hi): (DVec3, DVec3)| BoundingSphere { center: 0.5 * (lo + hi), radius_m: 0.5 * (hi - lo).length() };
        match self {
            Shape::Sphere(s) => BoundingSphere { center: s.center, radius_m: s.radius },
            Shape::Quad(q) => BoundingSphere {
                center: q.corner + 0.5 * (q.edge_u + q.edge_v),
                radius_m: 0.5 * (q.edge_u + q.edge_v).length().max((q.edge_u - q.edge_v).length()),
            },
            Shape::Disk(d) => BoundingSphere { center: d.center(), radius_m: d.outer_radius_m() },
            Shape::Mesh(m) => of_box(m.bounds()),
        }
    }

    /// A lower bound on the distance from `p` to any point of the shape, metres.
    pub fn distance_lower_bound_m(&self, p: DVec3) -> f64 {
        match self {
            Shape::Sphere(s) => ((p - s.center).length() - s.radius).max(0.0),
            Shape::Quad(q) => (p - q.corner()).dot(q.normal()).abs(),
            Shape::Disk(d) => (p - d.center()).dot(d.normal()).abs(),
            Shape::Mesh(m) => {
                let (lo, hi) = m.bounds();
                (lo - p).max(p - hi).max(DVec3::ZERO).length()
            }
        }
    }
}

/// A sphere that holds a shape: centre and radius in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingSphere {
    pub center: DVec3,
    pub radius_m: f64,
}

impl BoundingSphere {
    /// Whether every point of the sphere lies farther than `reach_m` from
    /// `p`, with a relative margin of 1e-9 for rounding. False for NaN.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn farther_than(&self, p: DVec3, reach_m: f64) -> bool {
        let r = reach_m + self.radius_m;
        r < 0.0 || (p - self.center).length_squared() > r * r * (1.0 + 1e-9)
    }
}

fn bounds_of(points: &[DVec3]) -> (DVec3, DVec3) {
    points
        .iter()
        .fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(lo, hi), &p| (lo.min(p), hi.max(p)))
}

impl Sphere {
    /// Numerically stable ray/sphere intersection (Haines et al., "Precision
    /// improvements for ray/sphere intersection", Ray Tracing Gems ch. 7):
    /// the discriminant is formed from the distance between the centre and
    /// the ray's closest approach, and the near root from c/q, so neither
    /// suffers cancellation with a 1 km wall seen from a metre away.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn hit_distance(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<f64> {
        let f = ray.origin - self.center;
        let b = -f.dot(ray.dir);
        let r2 = self.radius * self.radius;
        let c = f.length_squared() - r2;
        if c > 0.0 && (b <= 0.0 || b - self.radius >= t_max_m) {
            return None; // outside, and heading away or farther than the best hit so far
        }
        let closest = f + b * ray.dir;
        let disc = r2 - closest.length_squared();
        if disc < 0.0 {
            return None;
        }
        let q = b + disc.sqrt().copysign(b);
        if c > 0.0 {
            // Outside and heading in (b > 0, so q ≥ b > 0): c/q ≤ b² / q ≤ q is
            // the near root and positive; the far root only counts when the
            // near one is at or below t_min.
            let near = c / q;
            if near > t_min_m {
                return (near < t_max_m).then_some(near);
            }
        }
        let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q) };
        let (near, far) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        if near > t_min_m && near < t_max_m {
            Some(near)
        } else if far > t_min_m && far < t_max_m {
            Some(far)
        } else {
            None
        }
    }

    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<ShapeHit> {
        self.hit_distance(ray, t_min_m, t_max_m).map(|t| {
            let point = ray.at(t);
            let normal = (point - self.center) / self.radius;
            ShapeHit { t_m: t, point, normal, shading_normal: normal }
        })
    }

    fn cone_from(&self, reference: DVec3) -> Option<(DVec3, f64, f64)> {
        let to_center = self.center - reference;
        let dc2 = to_center.length_squared();
        let r2 = self.radius * self.radius;
        if dc2 <= r2 {
            return None; // inside: no cone (callers then rely on BSDF sampling alone)
        }
        let sin2_max = r2 / dc2;
        let cos_max = (1.0 - sin2_max).max(0.0).sqrt();
        let one_minus_cos_max = sin2_max / (1.0 + cos_max);
        Some((to_center, dc2, one_minus_cos_max))
    }

    fn sample_toward(&self, reference: DVec3, u: DVec2) -> Option<ShapeSample> {
        let (to_center, dc2, omc) = self.cone_from(reference)?;
        let dc = dc2.sqrt();
        let frame = Frame::from_normal(to_center * (1.0 / dc));
        let local = square_to_uniform_cone(u, omc);
        // Unit to rounding: a unit vector in an orthonormal frame.
        let wi = frame.to_world(local);
        // Distance to the near intersection along wi: dc·cosθ − sqrt(r² − dc²·sin²θ).
        let cos_theta = local.z;
        let sin2_theta = local.x * local.x + local.y * local.y;
        let disc = (self.radius * self.radius - dc2 * sin2_theta).max(0.0);
        let distance_m = (dc * cos_theta - disc.sqrt()).max(0.0);
        let point = reference + wi * distance_m;
        let normal = (point - self.center) * (1.0 / self.radius);
        Some(ShapeSample { point, normal, wi, distance_m, pdf: uniform_cone_pdf(omc) })
    }

    fn pdf_toward(&self, reference: DVec3) -> f64 {
        self.cone_from(reference).map_or(0.0, |(_, _, omc)| uniform_cone_pdf(omc))
    }
}

impl Quad {
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<ShapeHit> {
        self.hit_distance(ray, t_min_m, t_max_m).map(|t| ShapeHit {
            t_m: t,
            point: ray.at(t),
            normal: self.normal,
            shading_normal: self.normal,
        })
    }

    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn hit_distance(&self, ray: &Ray, t_min_m: f64, t_max_m: f64) -> Option<f64> {
        let denom = self.normal.dot(ray.dir);
        if denom.abs() < 1e-14 {
            return None;
        }
        let t = (self.plane_offset - self.normal.dot(ray.origin)) / denom;
        if !(t > t_min_m && t < t_max_m) {
            return None;
        }
        let point = ray.at(t);
        let h = point - self.corner;
        let a = self.w.dot(h.cross(self.edge_v));
        let b = self.w.dot(self.edge_u.cross(h));
        if !(0.0..=1.0).contains(&a) || !(0.0..=1.0).contains(&b) {
            return None;
        }
        Some(t)
    }

    /// The point `u` maps to, uniformly by area.
    fn point_at(&self, u: DVec2) -> DVec3 {
        self.corner + self.edge_u * u.x + self.edge_v * u.y
    }

    fn sample_toward(&self, reference: DVec3, u: DVec2) -> Option<ShapeSample> {
        area_sample(reference, self.point_at(u), self.normal, self.area_m2)
    }

    fn pdf_toward(&self, wi: DVec3, hit: &ShapeHit) -> f64 {
        area_pdf(wi, self.normal, hit.t_m, self.area_m2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::SampleStream;
    use crate::sampling::{Frame, UNIFORM_SPHERE_PDF, chi2, square_to_uniform_sphere};

    fn ray(origin: DVec3, dir: DVec3) -> Ray {
        Ray { origin, dir: dir.normalize() }
    }

    /// `sample_area` puts its points on the shape, with the emitting normal
    /// and a pdf of one over the area; a ray back along the normal from just
    /// outside finds the surface there; and the shape's bounding sphere holds
    /// them, some of them within 10 % of its surface (200 samples come that close to
    /// a corner or the rim; a bound twice too large would fail).
    #[test]
    fn area_samples_lie_on_the_shape() {
        let sphere = Shape::Sphere(Sphere { center: DVec3::new(0.3, -0.2, 1.0), radius: 0.4 });
        let quad = Shape::Quad(
            Quad::new(DVec3::new(-1.0, 0.5, 0.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 1.5)).expect("quad"),
        );
        let disk = Shape::Disk(
            disk::Disk::new(
                crate::transform::Transform::from_rows([
                    [0.5, 0.0, 0.0, 1.0],
                    [0.0, 0.0, 0.25, 2.0],
                    [0.0, 1.0, 0.0, 3.0],
                    [0.0, 0.0, 0.0, 1.0],
                ])
                .expect("affine"),
            )
            .expect("disk"),
        );
        for shape in [sphere, quad, disk] {
            let mut stream = SampleStream::new(7, 0, 0);
            let bound = shape.bounding_sphere();
            let mut farthest = 0.0_f64;
            for _ in 0..200 {
                let s = shape.sample_area(stream.next_2d());
                let from_centre = (s.point - bound.center).length();
                assert!(from_centre <= bound.radius_m * (1.0 + 1e-12), "{shape:?}: {} outside {bound:?}", s.point);
                farthest = farthest.max(from_centre);
                assert!((s.pdf_area * shape.area_m2() - 1.0).abs() < 1e-12, "{shape:?}");
                assert!((s.normal.length() - 1.0).abs() < 1e-12, "{shape:?}");
                let back = ray(s.point + s.normal * 1e-3, -s.normal);
                let hit =
                    shape.intersect(&back, 0.0, 1.0).unwrap_or_else(|| panic!("{shape:?}: nothing at {}", s.point));
                assert!((hit.point - s.point).length() < 1e-9, "{shape:?}: {} vs {}", hit.point, s.point);
                assert!((hit.normal - s.normal).length() < 1e-9, "{shape:?}: normal {} vs {}", hit.normal, s.normal);
            }
            assert!(farthest > 0.9 * bound.radius_m, "{shape:?}: {bound:?} is loose ({farthest} m)");
        }
    }

    #[test]
    fn sphere_hit_distance() {
        let s = Sphere { center: DVec3::new(0.0, 0.0, -5.0), radius: 1.0 };
        let hit = s.intersect(&ray(DVec3::ZERO, -DVec3::Z), 0.0, f64::INFINITY).expect("hit");
        assert!((hit.t_m - 4.0).abs() < 1e-12);
        assert!((hit.normal - DVec3::Z).length() < 1e-12);
        // From inside, the far side.
        let inside = s.intersect(&ray(DVec3::new(0.0, 0.0, -5.0), DVec3::X), 0.0, f64::INFINITY).expect("hit");
        assert!((inside.t_m - 1.0).abs() < 1e-12);
        assert!(s.intersect(&ray(DVec3::ZERO, DVec3::Z), 0.0, f64::INFINITY).is_none());
    }

    /// A huge sphere wall seen from close by: the distance to a 1e5 m sphere
    /// whose surface is 1 m away must be 1 m to well under a femtosecond of
    /// light (3e-7 m).
    #[test]
    fn huge_sphere_is_precise() {
        for radius in [1e3, 1e5, 1e7] {
            let s = Sphere { center: DVec3::new(0.0, -radius, 0.0), radius };
            let origin = DVec3::new(0.0, 1.0, 0.0);
            let hit = s.intersect(&ray(origin, -DVec3::Y), 0.0, f64::INFINITY).expect("hit");
            assert!((hit.t_m - 1.0).abs() < 1e-9 * radius.max(1.0).sqrt(), "radius {radius}: {}", hit.t_m);
            let slanted = ray(origin, DVec3::new(1.0, -1.0, 0.0));
            let hit = s.intersect(&slanted, 0.0, f64::INFINITY).expect("hit");
            // Exact for a plane is sqrt(2); the sphere's curvature adds ~1/(2R).
            assert!((hit.t_m - 2f64.sqrt()).abs() < 2.0 / radius + 1e-7, "radius {radius}: {}", hit.t_m);
        }
    }

    #[test]
    fn quad_hit_and_miss() {
        let q = Quad::new(DVec3::new(-1.0, -1.0, -2.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 2.0, 0.0))
            .expect("quad");
        assert!((q.area_m2() - 4.0).abs() < 1e-12);
        let hit = q.intersect(&ray(DVec3::ZERO, -DVec3::Z), 0.0, f64::INFINITY).expect("hit");
        assert!((hit.t_m - 2.0).abs() < 1e-12);
        assert!(q.intersect(&ray(DVec3::ZERO, DVec3::new(0.7, 0.0, -1.0)), 0.0, f64::INFINITY).is_none());
        assert!(q.intersect(&ray(DVec3::ZERO, DVec3::X), 0.0, f64::INFINITY).is_none());
        assert!(Quad::new(DVec3::ZERO, DVec3::X, DVec3::X * 2.0).is_none());
    }

    fn light_sphere() -> Shape {
        Shape::Sphere(Sphere { center: DVec3::new(0.3, 0.2, 1.0), radius: 0.4 })
    }

    /// Sampled points lie on the sphere, are visible along wi from the
    /// reference, wi and the normal are unit, and the pdf agrees with `pdf_toward`.
    #[test]
    fn sphere_samples_lie_on_sphere() {
        let shape = light_sphere();
        let Shape::Sphere(s) = &shape else { unreachable!() };
        for i in 0..10_000 {
            let smp = shape.sample_toward(DVec3::ZERO, SampleStream::new(5, i, 0).next_2d()).expect("outside");
            assert!(((smp.point - s.center).length() - s.radius).abs() < 1e-9);
            // wi and the normal are built unit, not normalised: a few ulps.
            assert!((smp.wi.length() - 1.0).abs() < 1e-14, "|wi| = {}", smp.wi.length());
            assert!((smp.normal.length() - 1.0).abs() < 1e-12, "|n| = {}", smp.normal.length());
            let hit = shape.intersect(&ray(DVec3::ZERO, smp.wi), 0.0, f64::INFINITY).expect("visible");
            assert!((hit.t_m - smp.distance_m).abs() < 1e-6, "{} vs {}", hit.t_m, smp.distance_m);
            assert!((shape.pdf_toward(DVec3::ZERO, smp.wi, &hit) - smp.pdf).abs() < 1e-9 * smp.pdf);
        }
    }

    /// The sphere-light sampler's directions follow its pdf (χ² at 1e-3
    /// significance). The test runs in the frame of the sphere's axis, with
    /// the sphere subtending exactly 36° (a χ²-cell edge), so the expected
    /// cell probabilities are integrated exactly.
    #[test]
    fn sphere_light_sampler_chi2() {
        let axis = DVec3::new(0.3, 0.2, 1.0).normalize();
        let distance = 1.3;
        let shape = Shape::Sphere(Sphere { center: axis * distance, radius: distance * 36f64.to_radians().sin() });
        let frame = Frame::from_normal(axis);
        let reference = DVec3::ZERO;
        let (stat, critical) = chi2::test(
            1_000_000,
            &|i| {
                shape
                    .sample_toward(reference, SampleStream::new(9, i as u64, 0).next_2d())
                    .map(|s| frame.to_local(s.wi))
            },
            &|local| {
                let w = frame.to_world(local);
                match shape.intersect(&ray(reference, w), 0.0, f64::INFINITY) {
                    Some(hit) => shape.pdf_toward(reference, w, &hit),
                    None => 0.0,
                }
            },
        );
        assert!(stat < critical, "χ² = {stat} ≥ {critical}");
    }

    /// ∫ pdf dω = 1 for both light samplers (Monte Carlo over uniform
    /// directions, 5 standard errors).
    #[test]
    fn light_pdfs_integrate_to_one() {
        let quad = Shape::Quad(
            Quad::new(DVec3::new(-0.5, 1.0, -0.5), DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 1.0)).expect("quad"),
        );
        for shape in [light_sphere(), quad] {
            let n = 2_000_000;
            let (mut sum, mut sum_sq) = (0.0, 0.0);
            for i in 0..n {
                let w = square_to_uniform_sphere(SampleStream::new(3, i, 0).next_2d());
                let v = match shape.intersect(&ray(DVec3::ZERO, w), 0.0, f64::INFINITY) {
                    Some(hit) => shape.pdf_toward(DVec3::ZERO, w, &hit) / UNIFORM_SPHERE_PDF,
                    None => 0.0,
                };
                sum += v;
                sum_sq += v * v;
            }
            let mean = sum / n as f64;
            let err = ((sum_sq / n as f64 - mean * mean) / n as f64).sqrt();
            assert!((mean - 1.0).abs() < 5.0 * err, "{shape:?}: {mean} ± {err}");
        }
    }
}
