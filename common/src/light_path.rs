//! Light vertices: the diffuse surface a light path of one segment reaches first, and the pdf of connecting a camera vertex to it.
//!
//! A small light close to a wall lights the spot next to it hundreds of
//! times more brightly than the rest of the room. A camera path finds that
//! spot only when its BSDF sample happens to land there, so light arriving
//! by way of it is the noisiest part of the walls' volume. A light path
//! (a point on an emitter, a cosine-weighted direction out of it) lands
//! there most often. The integrator traces one such path per camera path
//! and connects each of the camera path's diffuse vertices to its vertex: a
//! third way to sample a path's last scattering vertex, weighted against
//! next-event estimation and BSDF-sampled emitter hits by the power
//! heuristic (ARCHITECTURE.md, "Light vertices").
//!
//! The pdfs of the three strategies for a path ending `… x → z → y` (x and
//! z diffuse, y on an emitter) share the factor cos θ_y / |z − y|² and,
//! for the two camera strategies, the BSDF pdf of x → z in area measure,
//! `A = pdf_x(ωxz) · |cos θz,x| / |x − z|²`. Divided by A, the connection's
//! pdf is a solid-angle pdf at z like the other two:
//! `p_emit(y) · |cos θz,y| / (π · A)` ([`connection_pdf`]).

use crate::material::{Material, Rgb};
use crate::ray::Ray;
use crate::sampler::SampleStream;
use crate::sampling::{Frame, square_to_cosine_hemisphere};
use crate::scene::Scene;
use crate::shape::ShapeHit;
use glam::{DVec2, DVec3};
use std::f64::consts::PI;

/// Where a light path's first segment ended on a diffuse surface, and what
/// it carries there.
#[derive(Debug, Clone, Copy)]
pub struct LightVertex {
    /// The lit surface point z and its object.
    pub point: DVec3,
    pub object: u32,
    /// Geometric unit normal of the surface at z (not flipped).
    pub normal: DVec3,
    /// Shading unit normal at z.
    pub shading_normal: DVec3,
    /// Unit direction from z back to the emitter point y.
    pub to_light: DVec3,
    /// |z − y|, metres (in vacuum: the light path starts outside any glass).
    pub light_distance_m: f64,
    /// The emitter point y and its emitting normal.
    pub light_point: DVec3,
    pub light_normal: DVec3,
    /// Probability density of choosing y: the light's pick probability
    /// over its area, per m².
    pub emit_pdf_area: f64,
    /// Radiance times the throughput of the segment over its pdf: π · L_e / p_emit(y).
    pub power: Rgb,
    /// Next-event estimation's solid-angle pdf at z of choosing y (the
    /// light's pick probability included), for the connection's MIS weight.
    pub nee_pdf: f64,
}

/// The random numbers of one light path: which light, where on it, which way.
#[derive(Debug, Clone, Copy)]
pub struct LightPathSample {
    pub pick: f64,
    pub area: DVec2,
    pub direction: DVec2,
}

impl LightPathSample {
    /// Draws the light path's 5 dimensions from `stream`.
    #[inline]
    pub fn draw(stream: &mut SampleStream) -> LightPathSample {
        LightPathSample { pick: stream.next_f64(), area: stream.next_2d(), direction: stream.next_2d() }
    }
}

/// Traces one light path of one segment from `u`: picks an emitter by
/// power, a point on it uniformly by area and a direction cosine-weighted
/// about its emitting normal, and returns the vertex where that ray first
/// scatters diffusely.
#[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
pub fn trace_light_vertex(scene: &Scene, u: LightPathSample) -> Option<LightVertex> {
    let (u_area, u_dir) = (u.area, u.direction);
    let choice = scene.pick_light(u.pick)?;
    let light = &scene.objects()[choice.object as usize];
    let Material::Emitter { radiance } = light.material else {
        return None;
    };
    let start = light.shape.sample_area(u_area);
    let local = square_to_cosine_hemisphere(u_dir);
    if !(local.z > 0.0) {
        return None;
    }
    let dir = Frame::from_normal(start.normal).to_world(local);
    let hit = scene.intersect(&Ray::spawn(start.point, start.normal, dir), f64::INFINITY)?;
    let surface = &scene.objects()[hit.object as usize];
    if !surface.material.has_diffuse_lobe() {
        return None; // emitters absorb; specular surfaces have no vertex to connect to
    }
    let emit_pdf_area = choice.pdf * start.pdf_area;
    let at_light =
        ShapeHit { t_m: hit.hit.t_m, point: start.point, normal: start.normal, shading_normal: start.normal };
    let nee_pdf = light.shape.pdf_toward(hit.hit.point, -dir, &at_light) * choice.pdf;
    Some(LightVertex {
        point: hit.hit.point,
        object: hit.object,
        normal: hit.hit.normal,
        shading_normal: hit.hit.shading_normal,
        to_light: -dir,
        light_distance_m: hit.hit.t_m,
        light_point: start.point,
        light_normal: start.normal,
        emit_pdf_area,
        power: radiance * (PI / emit_pdf_area),
        nee_pdf,
    })
}

/// A, the camera strategies' shared factor: the BSDF's pdf at x of the
/// direction to z (`bsdf_pdf_x`, per steradian) in area measure at z, given
/// the cosine at z toward x and |x − z|. Per m².
#[inline]
pub fn area_pdf(bsdf_pdf_x: f64, cos_z_x: f64, distance_xz_m: f64) -> f64 {
    bsdf_pdf_x * cos_z_x.abs() / (distance_xz_m * distance_xz_m)
}

/// The connection strategy's pdf for the path `… x → z → y`, as a
/// solid-angle pdf at z comparable with next-event estimation's and the
/// BSDF's there (see the module's note): `emit_pdf_area` is p_emit(y),
/// `cos_z_light` the cosine at z toward y and `area_pdf_z` is A
/// ([`area_pdf`]). The camera strategies pass A = 0 where the previous
/// vertex made no connection, and get 0. Every strategy's weight takes
/// this pdf from here, so the three always agree.
#[inline]
pub fn connection_pdf(emit_pdf_area: f64, cos_z_light: f64, area_pdf_z: f64) -> f64 {
    if area_pdf_z > 0.0 { emit_pdf_area * cos_z_light.abs() / (PI * area_pdf_z) } else { 0.0 }
}

/// The power heuristic's weight for the strategy of pdf `a` among three
/// (β = 2), with [`crate::sampling::power_heuristic`]'s conventions for
/// infinite and zero pdfs.
#[inline]
pub fn power_heuristic3(a: f64, b: f64, c: f64) -> f64 {
    let (a2, b2, c2) = (a * a, b * b, c * c);
    let sum = a2 + b2 + c2;
    if sum > 0.0 && sum.is_finite() {
        a2 / sum
    } else if a2.is_infinite() {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneSpec;

    /// A sphere light of radius r at height h over a wide floor: a light
    /// path starting uniformly on its area with a cosine-weighted direction
    /// is, seen from outside, an isotropic point source at its centre (the
    /// sphere's projected area is the same from every side), so the
    /// vertices' density on the floor is h / (4π d³), d the distance to the
    /// centre, and half of all light paths land on the floor. Vertices per
    /// ring of the floor against that, |z| < 4.5 each over 200 000 paths;
    /// each vertex carries π·L / p_emit and knows the way back to its light
    /// point.
    #[test]
    fn light_vertices_land_where_a_point_source_would_put_them() {
        let (h, r, radiance) = (1.0, 0.1, 3.0);
        let json = format!(
            r#"{{"camera": {{"look_from": [0, 1, 5], "look_at": [0, 0, 0], "up": [0, 1, 0], "vfov_deg": 40}},
               "objects": [
                 {{"shape": {{"type": "quad", "corner": [-1000, 0, -1000], "edge_u": [0, 0, 2000], "edge_v": [2000, 0, 0]}}, "material": {{"type": "lambertian", "albedo": [0.5, 0.5, 0.5]}}}},
                 {{"shape": {{"type": "sphere", "center": [0, {h}, 0], "radius": {r}}}, "material": {{"type": "emitter", "radiance": [{radiance}, {radiance}, {radiance}]}}}}
               ]}}"#
        );
        let scene = SceneSpec::parse(&json).expect("valid");
        let rings = [0.0, 0.25, 0.5, 1.0, 2.0, 4.0];
        let mut counts = [0u64; 5];
        let n = 200_000u64;
        let mut landed = 0u64;
        for i in 0..n {
            let mut stream = SampleStream::new(11, 0, i);
            let Some(v) = trace_light_vertex(&scene, LightPathSample::draw(&mut stream)) else { continue };
            landed += 1;
            assert_eq!(v.object, 0);
            assert!(v.point.y.abs() < 1e-9);
            let expected_power = PI * radiance * 4.0 * PI * r * r;
            assert!((v.power.x / expected_power - 1.0).abs() < 1e-12, "power {}", v.power.x);
            // The ray starts SPAWN_OFFSET_RELATIVE · (1 + |y|), ~2e-9 m, off the light.
            assert!((v.point + v.to_light * v.light_distance_m - v.light_point).length() < 1e-8);
            assert!(((v.light_point - DVec3::new(0.0, h, 0.0)).length() - r).abs() < 1e-12);
            assert!(v.light_normal.dot(-v.to_light) > 0.0, "the light leaves its emitting side");
            let rho = (v.point.x * v.point.x + v.point.z * v.point.z).sqrt();
            if let Some(k) = rings.windows(2).position(|w| rho >= w[0] && rho < w[1]) {
                counts[k] += 1;
            }
        }
        let cdf = |rho: f64| 0.5 - 0.5 * h / (h * h + rho * rho).sqrt();
        let check = |count: u64, p: f64, what: &str| {
            let expected = n as f64 * p;
            let z = (count as f64 - expected) / (expected * (1.0 - p)).sqrt();
            assert!(z.abs() < 4.5, "{what}: {count} vertices, expected {expected:.0} (z = {z:.2})");
        };
        // The floor's far edge, 1000 m away, loses h/2000 of the half.
        check(landed, cdf(1000.0), "on the floor");
        for (k, w) in rings.windows(2).enumerate() {
            check(counts[k], cdf(w[1]) - cdf(w[0]), &format!("ring {}–{} m", w[0], w[1]));
        }
    }

    /// The connection's pdf, times the BSDF's area pdf at z, is the light
    /// path's density of choosing y and z over their shared factor
    /// cos θ_y / |z − y|²: p_emit(y) · (cos θ_y / π) · |cos θ_z,y| / |z − y|².
    #[test]
    fn connection_pdf_is_the_light_paths_density_over_the_shared_factor() {
        let (emit_pdf_area, cos_y, cos_z_light, d_zy) = (2.5, 0.6, 0.8, 0.7);
        let (bsdf_pdf_x, cos_z_x, d_xz) = (0.3, 0.4, 1.3);
        let area_pdf_z = area_pdf(bsdf_pdf_x, cos_z_x, d_xz);
        assert!((area_pdf_z - bsdf_pdf_x * cos_z_x / (d_xz * d_xz)).abs() < 1e-15);
        let light_density = emit_pdf_area * (cos_y / PI) * cos_z_light / (d_zy * d_zy);
        let shared = cos_y / (d_zy * d_zy);
        let c = connection_pdf(emit_pdf_area, cos_z_light, area_pdf_z);
        assert!((c * area_pdf_z - light_density / shared).abs() < 1e-12);
        assert_eq!(connection_pdf(emit_pdf_area, cos_z_light, 0.0), 0.0);
    }

    #[test]
    fn power_heuristic3_weights_sum_to_one() {
        let (a, b, c) = (0.2, 1.5, 0.7);
        let sum = power_heuristic3(a, b, c) + power_heuristic3(b, a, c) + power_heuristic3(c, a, b);
        assert!((sum - 1.0).abs() < 1e-15);
        assert_eq!(power_heuristic3(f64::INFINITY, 1.0, 1.0), 1.0);
        assert_eq!(power_heuristic3(0.0, 0.0, 0.0), 0.0);
        assert_eq!(power_heuristic3(1.0, 0.0, 0.0), 1.0);
    }
}
