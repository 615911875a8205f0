//! The aggregate between a scene and its primitives: closest hit and any hit over every shape.
//!
//! Today a linear scan over the shapes packed by kind; an acceleration
//! structure replaces the body of these two methods without the scene or
//! the integrator noticing.

use crate::ray::Ray;
use crate::shape::{Quad, Shape, Sphere};

/// The nearest primitive along a ray: which object, and how far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrimitiveHit {
    /// Index of the object in the scene.
    pub object: u32,
    /// Distance along the (unit) ray direction, metres.
    pub t_m: f64,
}

/// Every primitive of a scene, in the layout the hit loops want.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Aggregate {
    spheres: Vec<(Sphere, u32)>,
    quads: Vec<(Quad, u32)>,
}

impl Aggregate {
    /// Packs the shapes, each tagged with its object index.
    pub fn new<'a>(shapes: impl IntoIterator<Item = &'a Shape>) -> Aggregate {
        let mut aggregate = Aggregate::default();
        for (i, shape) in shapes.into_iter().enumerate() {
            match shape {
                Shape::Sphere(s) => aggregate.spheres.push((s.clone(), i as u32)),
                Shape::Quad(q) => aggregate.quads.push((q.clone(), i as u32)),
            }
        }
        aggregate
    }

    /// Nearest hit with distance in (0, t_max_m).
    #[inline]
    pub fn closest_hit(&self, ray: &Ray, t_max_m: f64) -> Option<PrimitiveHit> {
        let mut best: Option<u32> = None;
        let mut t_max = t_max_m;
        for (sphere, i) in &self.spheres {
            if let Some(t) = sphere.hit_distance(ray, 0.0, t_max) {
                t_max = t;
                best = Some(*i);
            }
        }
        for (quad, i) in &self.quads {
            if let Some(t) = quad.hit_distance(ray, 0.0, t_max) {
                t_max = t;
                best = Some(*i);
            }
        }
        best.map(|object| PrimitiveHit { object, t_m: t_max })
    }

    /// Whether any primitive but those of object `skip` lies along the ray
    /// within (0, t_max_m); stops at the first one found.
    #[inline]
    pub fn any_hit(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        self.spheres.iter().any(|(s, i)| *i != skip && s.hit_distance(ray, 0.0, t_max_m).is_some())
            || self.quads.iter().any(|(q, i)| *i != skip && q.hit_distance(ray, 0.0, t_max_m).is_some())
    }
}
