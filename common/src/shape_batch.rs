//! The spheres and quads of a small scene against one ray at once: the linear scan's fast path.
//!
//! Scanning shapes one call at a time ([`Shape::hit_primitive`]) made each
//! sphere wait on the square root and division of the one before, behind a
//! branch on the best distance so far. Here the spheres and the quads' planes
//! are columns (structure of arrays) and a ray takes two passes: the first,
//! over every shape, has no square root, division or branch and finds which
//! shapes the ray may hit; the second finishes those only, independently of
//! each other, so their latencies overlap. The arithmetic is the scalar
//! tests' operation for operation (for spheres the near root from c/q and
//! the ray's closest approach; quads call [`Quad::hit_distance`] itself), so
//! each distance is the same f64 (tests `batch_distances_equal_the_scalar_test`,
//! `quad_batch_equals_the_scalar_test`).
//!
//! Square roots are the second pass's cost, so fewer spheres reach it: the
//! first pass drops a sphere whose near root is beyond t_max by a test
//! without one, and the closest hit finishes first the sphere whose root is
//! bounded nearest, then drops those beyond it the same way (README, "Fewer
//! square roots in the sphere pass (2026-12-24)").
//!
//! The spheres' first pass runs over a fixed number of columns, 8 (the
//! gilded room's spheres) or 16, and keeps its figures as columns: the loop
//! then compiles to vector instructions, and as every column is written the
//! compiler drops the figures' clearing (README, "The sphere pass at a fixed
//! width, and an AVX2 copy of the tracer").
//!
//! [`Shape::hit_primitive`]: crate::shape::Shape::hit_primitive

use crate::ray::Ray;
use crate::shape::{Quad, Sphere};

/// At most this many spheres, and as many quads: the aggregate scans only small scenes.
pub const MAX_SPHERES: usize = crate::aggregate::LINEAR_MAX_PRIMITIVES;
pub const MAX_QUADS: usize = crate::aggregate::LINEAR_MAX_PRIMITIVES;
/// Scenes of at most this many spheres take a first pass of this width.
const HALF_SPHERES: usize = MAX_SPHERES / 2;

/// The first pass drops a sphere whose near root is beyond t_max only when
/// (b − t_max)² exceeds disc by this fraction of r² + b²: a million times the
/// relative rounding of those squares, so a sphere at the limit (to a
/// micrometre at 1 km) is left to the exact root.
const BEYOND_MARGIN: f64 = 1e-9;

/// From outside a sphere (c > 0) its near root is b − √disc: at or beyond
/// `t_m` when b − t ≥ 0 and (b − t)² ≥ disc, a test with no square root. It
/// is kept conservative by [`BEYOND_MARGIN`], so a sphere it keeps is decided
/// by its exact root and it drops only spheres that root would reject. It
/// takes most walls out of a shadow ray's second pass.
#[inline(always)]
fn near_root_is_beyond(b: f64, disc: f64, r2: f64, t_m: f64) -> bool {
    let beyond = b - t_m;
    (beyond >= 0.0) & (beyond * beyond > disc + BEYOND_MARGIN * (r2 + b * b))
}

/// Columns of up to [`MAX_SPHERES`] spheres, each tagged with its object index.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereBatch {
    len: usize,
    cx: [f64; MAX_SPHERES],
    cy: [f64; MAX_SPHERES],
    cz: [f64; MAX_SPHERES],
    radius: [f64; MAX_SPHERES],
    object: [u32; MAX_SPHERES],
}

/// The nearest shape of a batch along a ray: its object index and distance, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchHit {
    pub object: u32,
    pub t_m: f64,
}

impl Default for SphereBatch {
    fn default() -> SphereBatch {
        SphereBatch {
            len: 0,
            cx: [0.0; MAX_SPHERES],
            cy: [0.0; MAX_SPHERES],
            cz: [0.0; MAX_SPHERES],
            radius: [0.0; MAX_SPHERES],
            object: [u32::MAX; MAX_SPHERES],
        }
    }
}

/// The first pass's figures of up to `N` spheres (`Sphere::hit_distance`'s
/// names), as columns so the pass over them is the same operation per lane.
#[derive(Debug, Clone, Copy)]
struct Figures<const N: usize> {
    b: [f64; N],
    c: [f64; N],
    disc: [f64; N],
}

impl<const N: usize> Figures<N> {
    /// The second pass for sphere `i`: the root that counts, as
    /// `Sphere::hit_distance` picks it, or infinity.
    #[inline(always)]
    fn root(&self, i: usize, t_max_m: f64) -> f64 {
        let (b, c, disc) = (self.b[i], self.c[i], self.disc[i]);
        let q = b + disc.sqrt().copysign(b);
        if c > 0.0 {
            let near = c / q;
            if near > 0.0 {
                return if near < t_max_m { near } else { f64::INFINITY };
            }
        }
        let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q) };
        let (near, far) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        if near > 0.0 && near < t_max_m {
            near
        } else if far > 0.0 && far < t_max_m {
            far
        } else {
            f64::INFINITY
        }
    }
}

/// The distance limit for `object`'s tests given the best hit so far
/// (`best_object`, `best_t_m`): a hit replaces the best when it is strictly
/// nearer, or equally near and of an earlier object (the oracle's order,
/// which tests objects by index and keeps the first of equal hits).
#[inline]
pub(crate) fn limit_after(best: Option<(u32, f64)>, object: u32, t_max_m: f64) -> f64 {
    match best {
        None => t_max_m,
        // The next f64 above the distance (`f64::next_up`, newer than this
        // crate's minimum Rust) lets a hit at exactly that distance through.
        Some((best_object, t_m)) if best_object > object => f64::from_bits(t_m.to_bits() + 1),
        Some((_, t_m)) => t_m,
    }
}

impl SphereBatch {
    /// The spheres in the order given (ties go to the earlier one), or
    /// `None` when there are more than [`MAX_SPHERES`].
    pub fn new(spheres: impl IntoIterator<Item = (u32, Sphere)>) -> Option<SphereBatch> {
        let mut batch = SphereBatch::default();
        for (i, (object, sphere)) in spheres.into_iter().enumerate() {
            if i >= MAX_SPHERES {
                return None;
            }
            batch.cx[i] = sphere.center.x;
            batch.cy[i] = sphere.center.y;
            batch.cz[i] = sphere.center.z;
            batch.radius[i] = sphere.radius;
            batch.object[i] = object;
            batch.len = i + 1;
        }
        Some(batch)
    }

    /// The first pass over the first `N` columns (at least `len`): no square
    /// root, no division, no branch, the same operations in every lane so
    /// they run as vector instructions. Returns the figures and a bit per
    /// sphere the ray may hit within t_max (the others are behind it, beyond
    /// t_max or missed); the columns past `len` are masked out.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // the columns are indexed together
    fn candidates<const N: usize>(&self, ray: &Ray, t_max_m: f64) -> (u32, Figures<N>) {
        debug_assert!(self.len <= N && N <= MAX_SPHERES);
        let (o, d) = (ray.origin, ray.dir);
        let mut figures = Figures { b: [0.0; N], c: [0.0; N], disc: [0.0; N] };
        let mut may_hit = [false; N];
        for i in 0..N {
            let (fx, fy, fz) = (o.x - self.cx[i], o.y - self.cy[i], o.z - self.cz[i]);
            let radius = self.radius[i];
            let b = -(fx * d.x + fy * d.y + fz * d.z);
            let r2 = radius * radius;
            let c = (fx * fx + fy * fy + fz * fz) - r2;
            let (px, py, pz) = (fx + b * d.x, fy + b * d.y, fz + b * d.z);
            let disc = r2 - (px * px + py * py + pz * pz);
            // `&` and `|`, not `&&` and `||`: no branch in the lanes.
            let away = (c > 0.0) & ((b <= 0.0) | (b - radius >= t_max_m) | near_root_is_beyond(b, disc, r2, t_max_m));
            (figures.b[i], figures.c[i], figures.disc[i]) = (b, c, disc);
            may_hit[i] = !away & (disc >= 0.0);
        }
        let mut mask = 0u32;
        for (i, &m) in may_hit.iter().enumerate() {
            mask |= u32::from(m) << i;
        }
        (mask & ((1u32 << self.len) - 1), figures)
    }

    /// Distance to sphere `i` within (0, t_max_m), infinity on a miss (tests).
    #[cfg(test)]
    fn distance(&self, i: usize, ray: &Ray, t_max_m: f64) -> f64 {
        let (mask, figures) = self.candidates::<MAX_SPHERES>(ray, t_max_m);
        if mask & (1 << i) == 0 { f64::INFINITY } else { figures.root(i, t_max_m) }
    }

    /// The nearest sphere hit within (0, t_max_m); ties go to the earlier sphere.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn closest_hit(&self, ray: &Ray, t_max_m: f64) -> Option<BatchHit> {
        // A pass as wide as the scene's spheres: the gilded room has 8.
        if self.len <= HALF_SPHERES {
            self.closest_hit_n::<HALF_SPHERES>(ray, t_max_m)
        } else {
            self.closest_hit_n::<MAX_SPHERES>(ray, t_max_m)
        }
    }

    #[inline(always)]
    fn closest_hit_n<const N: usize>(&self, ray: &Ray, t_max_m: f64) -> Option<BatchHit> {
        let (mut mask, figures) = self.candidates::<N>(ray, t_max_m);
        let mut best = BatchHit { object: u32::MAX, t_m: t_max_m };
        let mut best_lane = usize::MAX;
        if mask & mask.wrapping_sub(1) != 0 {
            // Several candidates. From outside, q lies in [b, 2b], so the near
            // root c/q is at most c/b: finish first the sphere of the smallest
            // c/b (compared by cross products, no division), then drop those
            // whose root is beyond its distance, without their square roots.
            let mut first = usize::MAX;
            let mut rest = mask;
            while rest != 0 {
                let i = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                let (b, c) = (figures.b[i], figures.c[i]);
                if c > 0.0 && (first == usize::MAX || c * figures.b[first] < figures.c[first] * b) {
                    first = i;
                }
            }
            if first != usize::MAX {
                mask &= !(1 << first);
                let t = figures.root(first, t_max_m);
                if t < best.t_m {
                    (best, best_lane) = (BatchHit { object: self.object[first], t_m: t }, first);
                    let mut rest = mask;
                    while rest != 0 {
                        let i = rest.trailing_zeros() as usize;
                        rest &= rest - 1;
                        let r2 = self.radius[i] * self.radius[i];
                        if figures.c[i] > 0.0 && near_root_is_beyond(figures.b[i], figures.disc[i], r2, t) {
                            mask &= !(1 << i);
                        }
                    }
                }
            }
        }
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let t = figures.root(i, t_max_m);
            // Ties with a hit go to the earlier sphere, whichever was finished first.
            if t < best.t_m || (best_lane != usize::MAX && t == best.t_m && i < best_lane) {
                (best, best_lane) = (BatchHit { object: self.object[i], t_m: t }, i);
            }
        }
        (best.object != u32::MAX).then_some(best)
    }

    /// Whether a sphere other than object `skip` lies along the ray within (0, t_max_m).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn any_hit(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        if self.len <= HALF_SPHERES {
            self.any_hit_n::<HALF_SPHERES>(ray, t_max_m, skip)
        } else {
            self.any_hit_n::<MAX_SPHERES>(ray, t_max_m, skip)
        }
    }

    #[inline(always)]
    fn any_hit_n<const N: usize>(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        let (mut mask, figures) = self.candidates::<N>(ray, t_max_m);
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if self.object[i] != skip && figures.root(i, t_max_m) < t_max_m {
                return true;
            }
        }
        false
    }
}

/// Up to [`MAX_QUADS`] quads, each tagged with its object index: their
/// planes as columns for the first pass, the quads themselves for the second.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct QuadBatch {
    nx: [f64; MAX_QUADS],
    ny: [f64; MAX_QUADS],
    nz: [f64; MAX_QUADS],
    offset: [f64; MAX_QUADS],
    quads: Vec<(u32, Quad)>,
}

impl QuadBatch {
    /// The quads in the order given, or `None` when there are more than [`MAX_QUADS`].
    pub fn new(quads: impl IntoIterator<Item = (u32, Quad)>) -> Option<QuadBatch> {
        let mut batch = QuadBatch::default();
        for (i, (object, quad)) in quads.into_iter().enumerate() {
            if i >= MAX_QUADS {
                return None;
            }
            let (n, offset) = quad.plane();
            (batch.nx[i], batch.ny[i], batch.nz[i], batch.offset[i]) = (n.x, n.y, n.z, offset);
            batch.quads.push((object, quad));
        }
        Some(batch)
    }

    /// The first pass: a bit per quad whose plane the ray crosses ahead of
    /// it, not beyond t_max. The test is looser than the quad's own (which
    /// the second pass applies), so it never drops a quad that test keeps.
    #[inline(always)]
    fn candidates(&self, ray: &Ray, t_max_m: f64) -> u32 {
        let (o, d) = (ray.origin, ray.dir);
        let mut mask = 0u32;
        for i in 0..self.quads.len() {
            let denom = self.nx[i] * d.x + self.ny[i] * d.y + self.nz[i] * d.z;
            let num = self.offset[i] - (self.nx[i] * o.x + self.ny[i] * o.y + self.nz[i] * o.z);
            // t = num / denom > 0 without the division, and |t| ≤ t_max with
            // slack for rounding (the exact test is the second pass's).
            let ahead = (num > 0.0) == (denom > 0.0) && num != 0.0 && denom.abs() >= 1e-14;
            let near = num.abs() <= t_max_m * denom.abs() * (1.0 + 1e-9);
            mask |= u32::from(ahead & near) << i;
        }
        mask
    }

    /// Folds the quads' hits into `best` (the nearest so far, or `None`
    /// within t_max_m): a nearer hit replaces it, and so does an equal one of
    /// an earlier object.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn closest_hit(&self, ray: &Ray, t_max_m: f64, mut best: Option<BatchHit>) -> Option<BatchHit> {
        let mut mask = self.candidates(ray, best.map_or(t_max_m, |b| b.t_m));
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let (object, quad) = &self.quads[i];
            let limit = limit_after(best.map(|b| (b.object, b.t_m)), *object, t_max_m);
            if let Some(t) = quad.hit_distance(ray, 0.0, limit) {
                best = Some(BatchHit { object: *object, t_m: t });
            }
        }
        best
    }

    /// Whether a quad other than object `skip` lies along the ray within (0, t_max_m).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn any_hit(&self, ray: &Ray, t_max_m: f64, skip: u32) -> bool {
        let mut mask = self.candidates(ray, t_max_m);
        while mask != 0 {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let (object, quad) = &self.quads[i];
            if *object != skip && quad.hit_distance(ray, 0.0, t_max_m).is_some() {
                return true;
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::SampleStream;
    use crate::sampling::square_to_uniform_sphere;
    use glam::DVec3;

    /// The gilded room's sizes: 1 km walls a metre away and centimetre spheres.
    fn spheres() -> Vec<Sphere> {
        vec![
            Sphere { center: DVec3::new(0.0, -1000.0, 0.0), radius: 1000.0 },
            Sphere { center: DVec3::new(0.0, 1002.5, 0.0), radius: 1000.0 },
            Sphere { center: DVec3::new(-1001.5, 0.0, 0.0), radius: 1000.0 },
            Sphere { center: DVec3::new(0.0, 0.0, -1003.0), radius: 1000.0 },
            Sphere { center: DVec3::new(0.3, 0.4, -1.0), radius: 0.4 },
            Sphere { center: DVec3::new(-0.5, 0.3, -1.5), radius: 0.3 },
            Sphere { center: DVec3::new(0.0, 2.3, -1.0), radius: 0.04 },
        ]
    }

    /// Regression guard for the fast path: for rays from inside, outside and
    /// on the spheres, every distance is bit-identical to the scalar test's
    /// (the same operations in the same order), with and without a t_max cut.
    #[test]
    fn batch_distances_equal_the_scalar_test() {
        assert_batch_equals_the_scalar_test(&spheres());
    }

    /// The same with more spheres than the narrow first pass holds, so the
    /// wide one runs (and with exactly as many as the narrow one holds).
    #[test]
    fn wide_and_full_batches_equal_the_scalar_test() {
        let mut more = spheres();
        more.extend([
            Sphere { center: DVec3::new(0.6, 0.2, -0.4), radius: 0.2 },
            Sphere { center: DVec3::new(-0.3, 1.5, -2.0), radius: 0.5 },
            Sphere { center: DVec3::new(0.1, 0.1, 0.1), radius: 0.05 },
            Sphere { center: DVec3::new(1.0, 2.0, -2.5), radius: 0.3 },
        ]);
        assert!(more.len() > HALF_SPHERES);
        assert_batch_equals_the_scalar_test(&more);
        assert_batch_equals_the_scalar_test(&more[..HALF_SPHERES]);
    }

    fn assert_batch_equals_the_scalar_test(spheres: &[Sphere]) {
        let batch = SphereBatch::new(spheres.iter().enumerate().map(|(i, s)| (i as u32, s.clone()))).expect("fits");
        let mut stream = SampleStream::new(7, 0, 0);
        let mut hits = 0;
        for i in 0..20_000 {
            let origin = match i % 3 {
                0 => (stream.next_3d() - DVec3::splat(0.5)) * DVec3::new(3.0, 2.5, 3.0) + DVec3::new(0.0, 1.2, -1.5),
                1 => (stream.next_3d() - DVec3::splat(0.5)) * 3000.0,
                _ => {
                    // On a sphere's surface, as a bounce leaves it.
                    let s = &spheres[i % spheres.len()];
                    s.center + square_to_uniform_sphere(stream.next_2d()) * s.radius
                }
            };
            let ray = Ray { origin, dir: square_to_uniform_sphere(stream.next_2d()) };
            let t_max = if i % 2 == 0 { f64::INFINITY } else { 2.0 * stream.next_f64() };
            for (k, s) in spheres.iter().enumerate() {
                let got = batch.distance(k, &ray, t_max);
                let want = s.hit_distance(&ray, 0.0, t_max).unwrap_or(f64::INFINITY);
                assert_eq!(got.to_bits(), want.to_bits(), "ray {i}, sphere {k}: {got} vs {want}");
                hits += usize::from(want.is_finite());
            }
            let nearest = spheres
                .iter()
                .enumerate()
                .filter_map(|(k, s)| s.hit_distance(&ray, 0.0, t_max).map(|t| (k as u32, t)))
                .fold(None::<(u32, f64)>, |best, (k, t)| match best {
                    Some((_, bt)) if bt <= t => best,
                    _ => Some((k, t)),
                });
            assert_eq!(batch.closest_hit(&ray, t_max).map(|h| (h.object, h.t_m)), nearest, "ray {i}");
            for skip in [u32::MAX, 0, 6] {
                let any = spheres
                    .iter()
                    .enumerate()
                    .any(|(k, s)| k as u32 != skip && s.hit_distance(&ray, 0.0, t_max).is_some());
                assert_eq!(batch.any_hit(&ray, t_max, skip), any, "ray {i}, skip {skip}");
            }
        }
        // The rays must exercise hits, not only misses.
        assert!(hits > 10_000, "{hits} hits");
    }

    /// The first pass's test for spheres beyond t_max (no square root) must
    /// drop none that the scalar test hits: with t_max at each hit's own
    /// distance and a few ulps either side, every distance is still the
    /// scalar test's, bit for bit.
    #[test]
    fn spheres_at_the_distance_limit_are_left_to_the_exact_root() {
        let spheres = spheres();
        let batch = SphereBatch::new(spheres.iter().enumerate().map(|(i, s)| (i as u32, s.clone()))).expect("fits");
        let mut stream = SampleStream::new(13, 0, 0);
        let mut limits_at_a_hit = 0;
        for i in 0..20_000 {
            let origin = if i % 2 == 0 {
                (stream.next_3d() - DVec3::splat(0.5)) * DVec3::new(3.0, 2.5, 3.0) + DVec3::new(0.0, 1.2, -1.5)
            } else {
                (stream.next_3d() - DVec3::splat(0.5)) * 3000.0
            };
            let ray = Ray { origin, dir: square_to_uniform_sphere(stream.next_2d()) };
            for (k, s) in spheres.iter().enumerate() {
                let Some(t) = s.hit_distance(&ray, 0.0, f64::INFINITY) else { continue };
                limits_at_a_hit += 1;
                for ulps in [-2i64, -1, 0, 1, 2] {
                    let t_max = f64::from_bits((t.to_bits() as i64 + ulps) as u64);
                    let got = batch.distance(k, &ray, t_max);
                    let want = s.hit_distance(&ray, 0.0, t_max).unwrap_or(f64::INFINITY);
                    assert_eq!(got.to_bits(), want.to_bits(), "ray {i}, sphere {k}, t_max {ulps} ulps from {t}");
                    let any = batch.any_hit(&ray, t_max, u32::MAX);
                    assert!(any || want.is_infinite(), "ray {i}: sphere {k} at {want} < {t_max} not found");
                }
            }
        }
        assert!(limits_at_a_hit > 10_000, "{limits_at_a_hit} hits");
    }

    /// The quads' two passes keep every hit the scalar test finds (and find
    /// no other), including rays along and nearly along a plane.
    #[test]
    fn quad_batch_equals_the_scalar_test() {
        let room = [
            Quad::new(DVec3::new(-1.0, 0.0, 1.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 0.0, -3.0)),
            Quad::new(DVec3::new(-1.0, 2.5, -2.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 3.0)),
            Quad::new(DVec3::new(-1.0, 0.0, -2.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.0, 2.5, 0.0)),
            Quad::new(DVec3::new(-1.0, 0.0, 1.0), DVec3::new(0.0, 0.0, -3.0), DVec3::new(0.0, 2.5, 0.0)),
            Quad::new(DVec3::new(0.2, 0.3, -0.5), DVec3::new(0.1, 0.0, 0.0), DVec3::new(0.0, 0.1, 0.05)),
        ]
        .map(|q| q.expect("valid quad"));
        assert_quad_batch_equals_the_scalar_test(&room);
        // Ten quads, overlapping: the room's again, shifted half a metre.
        let shifted = room
            .clone()
            .map(|q| Quad::new(q.corner() + DVec3::new(0.5, 0.0, 0.0), q.edge_u(), q.edge_v()).expect("valid quad"));
        let twice: Vec<Quad> = room.iter().chain(&shifted).cloned().collect();
        assert_quad_batch_equals_the_scalar_test(&twice);
    }

    fn assert_quad_batch_equals_the_scalar_test(room: &[Quad]) {
        let batch = QuadBatch::new(room.iter().enumerate().map(|(i, q)| (2 * i as u32 + 1, q.clone()))).expect("fits");
        let mut stream = SampleStream::new(11, 0, 0);
        let mut hits = 0;
        for i in 0..20_000 {
            let origin =
                (stream.next_3d() - DVec3::splat(0.5)) * DVec3::new(2.2, 2.7, 3.2) + DVec3::new(0.0, 1.25, -0.5);
            let mut dir = square_to_uniform_sphere(stream.next_2d());
            if i % 5 == 0 {
                dir.y *= 1e-12; // grazing the floor and ceiling
                dir = dir.normalize();
            }
            let ray = Ray { origin, dir };
            let t_max = if i % 2 == 0 { f64::INFINITY } else { 3.0 * stream.next_f64() };
            let want = room
                .iter()
                .enumerate()
                .filter_map(|(k, q)| {
                    q.hit_distance(&ray, 0.0, t_max).map(|t| BatchHit { object: 2 * k as u32 + 1, t_m: t })
                })
                .fold(None::<BatchHit>, |best, h| match best {
                    Some(b) if b.t_m <= h.t_m => best,
                    _ => Some(h),
                });
            hits += usize::from(want.is_some());
            assert_eq!(batch.closest_hit(&ray, t_max, None), want, "ray {i}");
            for skip in [u32::MAX, 1, 9] {
                let any = room
                    .iter()
                    .enumerate()
                    .any(|(k, q)| 2 * k as u32 + 1 != skip && q.hit_distance(&ray, 0.0, t_max).is_some());
                assert_eq!(batch.any_hit(&ray, t_max, skip), any, "ray {i}, skip {skip}");
            }
        }
        // About half the rays hit (origins spread past the walls, short t_max):
        // enough that agreement means something.
        assert!(hits > 5_000, "{hits} hits");
    }

    /// Regression guard: the columns past the batch's spheres hold a
    /// zero-radius sphere at the origin, which a ray exactly through the
    /// origin "hits"; the first pass must mask those columns out.
    #[test]
    fn a_ray_through_the_unused_columns_hits_nothing() {
        // Beyond the origin along the ray, so a column's hit would come first.
        let below = Sphere { center: DVec3::new(0.0, -3.0, 0.0), radius: 1.0 };
        let batch = SphereBatch::new([(0, below)]).expect("fits");
        let ray = Ray { origin: DVec3::new(0.0, 1.0, 0.0), dir: DVec3::new(0.0, -1.0, 0.0) };
        assert_eq!(batch.closest_hit(&ray, f64::INFINITY), Some(BatchHit { object: 0, t_m: 3.0 }));
        assert!(!batch.any_hit(&ray, f64::INFINITY, 0), "only the skipped sphere is on the ray");
    }

    /// Two spheres touching along the ray at t = 1 exactly: the later one
    /// has the smaller bound c/b and is finished first, but the hit is the
    /// earlier one's, as in the scalar scan.
    #[test]
    fn a_tie_goes_to_the_earlier_sphere_whichever_is_finished_first() {
        let large = Sphere { center: DVec3::new(0.0, 0.0, -3.0), radius: 2.0 };
        let small = Sphere { center: DVec3::new(0.0, 0.0, -2.0), radius: 1.0 };
        let batch = SphereBatch::new([(4, large), (7, small)]).expect("fits");
        let ray = Ray { origin: DVec3::ZERO, dir: DVec3::new(0.0, 0.0, -1.0) };
        for t_max in [f64::INFINITY, 1.5] {
            assert_eq!(batch.closest_hit(&ray, t_max), Some(BatchHit { object: 4, t_m: 1.0 }), "t_max {t_max}");
        }
    }

    #[test]
    fn more_spheres_than_the_batch_holds_are_refused() {
        let s = Sphere { center: DVec3::ZERO, radius: 1.0 };
        assert!(SphereBatch::new((0..MAX_SPHERES as u32).map(|i| (i, s.clone()))).is_some());
        assert!(SphereBatch::new((0..=MAX_SPHERES as u32).map(|i| (i, s.clone()))).is_none());
    }
}
