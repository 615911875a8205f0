//! The aggregate between a scene and its primitives: closest hit and any hit over every shape.
//!
//! A BVH over every primitive (spheres, quads, disks and each mesh
//! triangle) answers both queries; the linear scan it replaced is kept as
//! the test oracle ([`Aggregate::closest_hit_linear`], [`Aggregate::any_hit_linear`]).
//! Scenes of at most [`LINEAR_MAX_PRIMITIVES`] primitives are scanned
//! instead, where a scan is faster (the gilded room's 8 spheres: 2.2–2.8×
//! the BVH's closest hits per second on one thread, `scene_bench`, before
//! the scan batched its spheres and quads in [`crate::shape_batch`]).

use crate::bvh::{Bvh, PrimitiveRef};
use crate::isa::Isa;
use crate::mesh::TriangleRay;
use crate::ray::Ray;
use crate::shape::Shape;
use crate::shape_batch::{QuadBatch, SphereBatch, limit_after};
use rayon::prelude::*;

/// The nearest primitive along a ray: which object, which of its
/// primitives (a mesh's triangle; 0 otherwise), and how far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrimitiveHit {
    /// Index of the object in the scene.
    pub object: u32,
    pub primitive: u32,
    /// Distance along the (unit) ray direction, metres.
    pub t_m: f64,
}

/// Scenes with at most this many primitives are scanned, not traversed.
pub const LINEAR_MAX_PRIMITIVES: usize = 16;

/// Every primitive of a scene, and the hierarchy over them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Aggregate {
    shapes: Vec<Shape>,
    bvh: Bvh,
    /// Few enough primitives that the scan beats the hierarchy.
    linear: bool,
    /// Whether any shape is a mesh (else no ray is prepared for triangles).
    has_triangles: bool,
    /// Scanned scenes: their spheres and their quads, each kind tested together ...
    spheres: SphereBatch,
    quads: QuadBatch,
    /// ... and the other objects (disks, meshes), tested one by one.
    others: Vec<u32>,
    /// What the BVH's traversal runs as: the widest instruction set the CPU has.
    isa: Isa,
}

impl Aggregate {
    /// Builds the hierarchy over the shapes, each tagged with its object index.
    pub fn new<'a>(shapes: impl IntoIterator<Item = &'a Shape>) -> Aggregate {
        let shapes: Vec<Shape> = shapes.into_iter().cloned().collect();
        let mut primitives = Vec::with_capacity(shapes.iter().map(Shape::primitive_count).sum());
        for (object, shape) in shapes.iter().enumerate() {
            let count = shape.primitive_count() as u32;
            primitives.par_extend(
                (0..count)
                    .into_par_iter()
                    .map(|index| (PrimitiveRef { object: object as u32, index }, shape.primitive_bounds(index))),
            );
        }
        let linear = primitives.len() <= LINEAR_MAX_PRIMITIVES;
        let has_triangles = shapes.iter().any(|s| matches!(s, Shape::Mesh(_)));
        let sphere_of = |object: usize| match &shapes[object] {
            Shape::Sphere(s) => Some((object as u32, s.clone())),
            _ => None,
        };
        let quad_of = |object: usize| match &shapes[object] {
            Shape::Quad(q) => Some((object as u32, q.clone())),
            _ => None,
        };
        let scanned = if linear { 0..shapes.len() } else { 0..0 };
        let spheres = SphereBatch::new(scanned.clone().filter_map(sphere_of)).expect("a scanned scene has few spheres");
        let quads = QuadBatch::new(scanned.clone().filter_map(quad_of)).expect("a scanned scene has few quads");
        let others =
            scanned.filter(|&o| !matches!(shapes[o], Shape::Sphere(_) | Shape::Quad(_))).map(|o| o as u32).collect();
        let isa = Isa::best();
        Aggregate { bvh: Bvh::build(primitives), shapes, linear, has_triangles, spheres, quads, others, isa }
    }

    /// The same aggregate with its BVH traversed as `isa` (tests compare the copies).
    pub fn with_traversal_isa(mut self, isa: Isa) -> Aggregate {
        self.isa = isa;
        self
    }

    /// Whether [`Aggregate::closest_hit`] scans (few primitives) rather than traverses.
    pub fn scans(&self) -> bool {
        self.linear
    }

    /// The hierarchy (node count and memory, for the benchmark).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Nearest hit with distance in (0, t_max_m). Ties go to the primitive
    /// tested first; only a strictly nearer one replaces it.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn closest_hit(&self, ray: &Ray, t_max_m: f64) -> Option<PrimitiveHit> {
        if self.linear { self.closest_hit_scan(ray, t_max_m) } else { self.closest_hit_bvh(ray, t_max_m) }
    }

    /// Whether any primitive but those of object `skip` lies along the ray
    /// within (0, t_max_m); stops at the first one found.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn any_hit(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        if self.linear { self.any_hit_scan(ray, t_max_m, skip) } else { self.any_hit_bvh(ray, t_max_m, skip) }
    }

    #[inline]
    fn triangle_ray(&self, ray: &Ray) -> TriangleRay {
        if self.has_triangles { TriangleRay::new(ray) } else { TriangleRay::UNUSED }
    }

    /// The BVH's answer, whatever the scene's size (for tests and benchmarks).
    pub fn closest_hit_bvh(&self, ray: &Ray, t_max_m: f64) -> Option<PrimitiveHit> {
        self.traverse(ray, t_max_m, false, u32::MAX).map(|(p, t_m)| PrimitiveHit {
            object: p.object,
            primitive: p.index,
            t_m,
        })
    }

    /// The BVH's any-hit answer, whatever the scene's size.
    pub fn any_hit_bvh(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        self.traverse(ray, t_max_m, true, skip).is_some()
    }

    /// The BVH's traversal, object `skip`'s primitives left out, as one
    /// function compiled for the widest instruction set with the primitives'
    /// tests inlined ([`Isa::run_apart`]). The tracer's loop calls it out of
    /// line, as it did when it ran as the baseline with a call per primitive.
    fn traverse(&self, ray: &Ray, t_max_m: f64, any: bool, skip: u32) -> Option<(PrimitiveRef, f64)> {
        self.isa.run_apart(
            #[inline(always)]
            || {
                let tri = self.triangle_ray(ray);
                self.bvh.traverse(
                    ray,
                    t_max_m,
                    any,
                    #[inline(always)]
                    |p, t_max| {
                        if p.object == skip {
                            return None;
                        }
                        self.shapes[p.object as usize].hit_primitive_inlined(p.index, ray, &tri, 0.0, t_max)
                    },
                )
            },
        )
    }

    /// A small scene's closest hit: the spheres at once, the quads at once,
    /// then the other shapes one by one. Ties go to the lower object index,
    /// as in the oracle.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    fn closest_hit_scan(&self, ray: &Ray, t_max_m: f64) -> Option<PrimitiveHit> {
        let best = self.quads.closest_hit(ray, t_max_m, self.spheres.closest_hit(ray, t_max_m));
        let mut best = best.map(|h| PrimitiveHit { object: h.object, primitive: 0, t_m: h.t_m });
        if self.others.is_empty() {
            return best;
        }
        let tri = self.triangle_ray(ray);
        for &object in &self.others {
            let shape = &self.shapes[object as usize];
            for primitive in 0..shape.primitive_count() as u32 {
                let limit = limit_after(best.map(|b| (b.object, b.t_m)), object, t_max_m);
                if let Some(t) = shape.hit_primitive(primitive, ray, &tri, 0.0, limit) {
                    best = Some(PrimitiveHit { object, primitive, t_m: t });
                }
            }
        }
        best
    }

    /// A small scene's any hit: the spheres, the quads, then the other shapes.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    fn any_hit_scan(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        if self.spheres.any_hit(ray, t_max_m, skip) || self.quads.any_hit(ray, t_max_m, skip) {
            return true;
        }
        if self.others.is_empty() {
            return false;
        }
        let tri = self.triangle_ray(ray);
        self.others.iter().any(|&object| {
            let shape = &self.shapes[object as usize];
            object != skip
                && (0..shape.primitive_count() as u32)
                    .any(|i| shape.hit_primitive(i, ray, &tri, 0.0, t_max_m).is_some())
        })
    }

    /// [`Aggregate::closest_hit`] by a scan over every primitive: the oracle.
    pub fn closest_hit_linear(&self, ray: &Ray, t_max_m: f64) -> Option<PrimitiveHit> {
        let tri = self.triangle_ray(ray);
        let mut best = None;
        let mut t_max = t_max_m;
        for (object, shape) in self.shapes.iter().enumerate() {
            for primitive in 0..shape.primitive_count() as u32 {
                if let Some(t) = shape.hit_primitive(primitive, ray, &tri, 0.0, t_max) {
                    t_max = t;
                    best = Some(PrimitiveHit { object: object as u32, primitive, t_m: t });
                }
            }
        }
        best
    }

    /// [`Aggregate::any_hit`] by a scan over every primitive: the oracle.
    pub fn any_hit_linear(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        let tri = self.triangle_ray(ray);
        self.shapes.iter().enumerate().any(|(object, shape)| {
            object as u32 != skip
                && (0..shape.primitive_count() as u32)
                    .any(|i| shape.hit_primitive(i, ray, &tri, 0.0, t_max_m).is_some())
        })
    }
}
