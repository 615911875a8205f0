//! The path integrator: one camera path, its contributions and their optical path lengths.
//!
//! A path is traced from the camera pinhole. Each time it delivers light it
//! calls `deposit(optical_length_m, radiance)`, where the length runs from the
//! pinhole to the emitter surface (the camera segment included, each segment
//! times the refractive index it travels through). The caller turns lengths
//! into arrival times and bins; the integrator knows nothing about time bins
//! but their horizon (`PathSettings::horizon_m`): the optical length past
//! which nothing it could deposit reaches the window, where the path ends.

use crate::estimator::PathSettings;
use crate::light_path::{LightPathSample, LightVertex, area_pdf, connection_pdf, power_heuristic3, trace_light_vertex};
use crate::material::{Lobe, Material, Rgb, ShadingPoint};
use crate::ray::Ray;
use crate::sampler::SampleStream;
use crate::scene::Scene;
use crate::shape::Shape;
use glam::DVec3;

/// A shadow ray toward a point on a mesh light stops this far short of it
/// (relative to the coordinates' magnitude, like the spawn offset it must
/// exceed: the shadow ray's origin is pushed off the surface by up to
/// `SPAWN_OFFSET_RELATIVE` of it, toward the light), so the triangle holding
/// the point never counts as its own occluder.
const SHADOW_CLIP_RELATIVE: f64 = 4.0 * crate::ray::SPAWN_OFFSET_RELATIVE;

/// What one path did, beyond its deposits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PathOutcome {
    /// Contributions that were NaN or infinite and were dropped.
    pub dropped: u32,
}

/// Where a path's contributions go: finite, non-zero ones to the deposit,
/// the count of NaN or infinite ones kept.
struct Contributions<D> {
    deposit: D,
    dropped: u32,
}

impl<D: FnMut(f64, Rgb)> Contributions<D> {
    #[inline(always)]
    fn emit(&mut self, length_m: f64, radiance: Rgb) {
        if radiance.is_finite() && length_m.is_finite() {
            if radiance != DVec3::ZERO {
                (self.deposit)(length_m, radiance);
            }
        } else {
            self.dropped += 1;
        }
    }
}

/// Traces one camera path starting with `primary`. Always inlined, so the
/// AVX2 and AVX-512 copies of the tracer's loop ([`crate::isa`]) hold it.
#[inline(always)]
pub fn trace_path(
    scene: &Scene,
    primary: Ray,
    stream: &mut SampleStream,
    settings: &PathSettings,
    deposit: impl FnMut(f64, Rgb),
) -> PathOutcome {
    let mut sink = Contributions { deposit, dropped: 0 };
    let estimator = settings.estimator;
    let has_lights = !scene.lights().is_empty();
    let single_light = scene.lights().len() == 1;
    let connects = estimator.connects_light_vertices() && has_lights;
    // Drawn first, in the stream's best-stratified dimensions after the
    // pixel's; traced when the first vertex that can connect to it is reached.
    let light_sample = connects.then(|| LightPathSample::draw(stream));
    let mut light_vertex: Option<Option<LightVertex>> = None;

    let mut ray = primary;
    let mut beta = DVec3::ONE;
    let mut length_m = 0.0_f64;
    let mut medium_ior = 1.0_f64;
    // State of the previous vertex, for MIS on emitter hits.
    let mut prev_lobe = Lobe::Specular; // the camera is a delta "lobe"
    let mut prev_pdf = 0.0_f64;
    let mut prev_point = ray.origin;
    // Whether the previous vertex connected to the light vertex (so the
    // connection could have made the path through this hit); and, for a
    // BSDF-sampled emitter hit from the previous vertex, A there and the
    // cosine there toward the emitter (see `light_path.rs`).
    let mut prev_connected = false;
    let mut prev_arrival_area_pdf = 0.0_f64;
    let mut prev_cos_toward_light = 0.0_f64;

    for depth in 1..=settings.max_depth {
        let Some(hit) = scene.intersect(&ray, f64::INFINITY) else {
            break; // no environment light
        };
        length_m += hit.hit.t_m * medium_ior;
        if length_m > settings.horizon_m {
            break; // all its later light would arrive after the window
        }
        let object = &scene.objects()[hit.object as usize];

        if let Material::Emitter { radiance } = object.material {
            if hit.hit.normal.dot(ray.dir) < 0.0 {
                let pdf_connection =
                    connection_pdf(emit_pdf_area(scene, hit.object), prev_cos_toward_light, prev_arrival_area_pdf);
                let weight = estimator.emitter_hit_weight(
                    prev_lobe == Lobe::Specular,
                    prev_pdf,
                    || object.shape.pdf_toward(prev_point, ray.dir, &hit.hit) * scene.light_pick_pdf(hit.object),
                    pdf_connection,
                );
                sink.emit(length_m, beta * radiance * weight);
            }
            break; // emitters absorb
        }
        // The BSDF pdf of reaching this point from the previous vertex, in
        // area measure, when the connection is a third way to sample it.
        let arrival_area_pdf = if prev_connected && prev_lobe == Lobe::Diffuse {
            area_pdf(prev_pdf, hit.hit.normal.dot(ray.dir), hit.hit.t_m)
        } else {
            0.0
        };
        if depth == settings.max_depth {
            break;
        }
        let point = hit.hit.point;
        if scene.emitters_beyond(point, settings.horizon_m - length_m) {
            break; // no light from here can arrive before the horizon
        }

        let sp = ShadingPoint { wo: -ray.dir, normal: hit.hit.shading_normal };

        if estimator.samples_lights() && has_lights && object.material.has_diffuse_lobe() {
            // One light is picked without a draw (a dimension's hashes saved).
            let pick_u = if single_light { 0.5 } else { stream.next_f64() };
            let choice = scene.pick_light(pick_u);
            let u = stream.next_2d();
            let Some(choice) = choice else { unreachable!("the scene has lights") };
            let light_index = choice.object;
            let light = &scene.objects()[light_index as usize];
            if let (Material::Emitter { radiance }, Some(ls)) = (&light.material, light.shape.sample_toward(point, u)) {
                let eval = object.material.eval(&sp, ls.wi);
                let nee_length_m = length_m + ls.distance_m * medium_ior;
                if eval.pdf > 0.0 && ls.normal.dot(ls.wi) < 0.0 && !(nee_length_m > settings.horizon_m) {
                    let shadow = Ray::spawn(point, hit.hit.normal, ls.wi);
                    // A mesh light may hide its own sampled point: test it
                    // too, stopping just short of that point.
                    let unoccluded = match light.shape {
                        Shape::Mesh(_) => {
                            let scale = 1.0 + point.abs().max_element().max(ls.point.abs().max_element());
                            !scene.occluded(&shadow, ls.distance_m - SHADOW_CLIP_RELATIVE * scale, u32::MAX)
                        }
                        _ => !scene.occluded(&shadow, ls.distance_m, light_index),
                    };
                    if unoccluded {
                        let pdf_light = ls.pdf * choice.pdf;
                        let pdf_connection = connection_pdf(
                            emit_pdf_area(scene, light_index),
                            hit.hit.normal.dot(ls.wi),
                            arrival_area_pdf,
                        );
                        let weight = power_heuristic3(pdf_light, eval.pdf, pdf_connection) / pdf_light;
                        sink.emit(nee_length_m, beta * eval.f_cos * *radiance * weight);
                    }
                }
            }
        }

        // The connection makes paths of depth + 2 segments.
        let connected =
            connects && medium_ior == 1.0 && depth + 2 <= settings.max_depth && object.material.has_diffuse_lobe();
        if connected {
            let lv = light_sample.and_then(|u| *light_vertex.get_or_insert_with(|| trace_light_vertex(scene, u)));
            if let Some(lv) = lv {
                let reach_m = settings.horizon_m - length_m - lv.light_distance_m;
                if let Some(c) = connect(scene, &sp, &object.material, point, hit.hit.normal, &lv, reach_m) {
                    sink.emit(length_m + c.distance_m + lv.light_distance_m, beta * c.contribution);
                }
            }
        }

        let Some(bs) = object.material.sample(&sp, stream) else {
            break;
        };
        beta *= bs.weight;
        if depth > settings.russian_roulette_after {
            let q = beta.max_element().min(0.95);
            if !(stream.next_f64() < q) {
                break;
            }
            beta /= q;
        }
        if beta == DVec3::ZERO {
            break;
        }
        // Zero unless this vertex is diffuse: a specular one cannot be a light vertex.
        prev_arrival_area_pdf = if bs.lobe == Lobe::Diffuse { arrival_area_pdf } else { 0.0 };
        prev_cos_toward_light = hit.hit.normal.dot(bs.wi);
        prev_connected = connected;
        prev_lobe = bs.lobe;
        prev_pdf = bs.pdf;
        prev_point = point;
        medium_ior = bs.medium_ior;
        ray = Ray::spawn(point, hit.hit.normal, bs.wi);
    }
    PathOutcome { dropped: sink.dropped }
}

/// An emitter's area pdf of a light path starting at one of its points: its pick probability over its area.
#[inline]
fn emit_pdf_area(scene: &Scene, light: u32) -> f64 {
    scene.light_pick_pdf(light) / scene.objects()[light as usize].shape.area_m2()
}

/// What connecting a camera vertex to a light vertex delivers.
#[derive(Debug, Clone, Copy)]
struct Connection {
    /// Radiance per unit camera-path throughput, MIS weight included.
    contribution: Rgb,
    /// Camera vertex to light vertex, metres (in vacuum).
    distance_m: f64,
}

/// Connects the camera vertex at `point` (geometric normal `normal`,
/// shading `sp`, material `material`) to the light vertex `lv`: both BSDFs,
/// the geometry between them, visibility, and the weight of the connection
/// against next-event estimation and the BSDF sample at the light vertex.
/// `None` as well when the vertices are farther apart than `reach_m` (the
/// connection's light would arrive after the window).
#[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
fn connect(
    scene: &Scene,
    sp: &ShadingPoint,
    material: &Material,
    point: DVec3,
    normal: DVec3,
    lv: &LightVertex,
    reach_m: f64,
) -> Option<Connection> {
    let to_z = lv.point - point;
    let distance_m = to_z.length();
    if !(distance_m > 0.0) || distance_m > reach_m {
        return None;
    }
    let wi = to_z / distance_m;
    let at_x = material.eval(sp, wi);
    if !(at_x.pdf > 0.0) {
        return None;
    }
    // The camera vertex and the light must lie on one side of the surface at z.
    let cos_z_x = -lv.normal.dot(wi);
    let cos_z_light = lv.normal.dot(lv.to_light);
    if !(cos_z_x * cos_z_light > 0.0) {
        return None;
    }
    let surface = &scene.objects()[lv.object as usize];
    let at_z = surface.material.eval(&ShadingPoint { wo: -wi, normal: lv.shading_normal }, lv.to_light);
    if !(at_z.pdf > 0.0) {
        return None;
    }
    let pdf_connection = connection_pdf(lv.emit_pdf_area, cos_z_light, area_pdf(at_x.pdf, cos_z_x, distance_m));
    let weight = power_heuristic3(pdf_connection, lv.nee_pdf, at_z.pdf);
    if !(weight > 0.0) {
        return None;
    }
    let scale = 1.0 + point.abs().max_element().max(lv.point.abs().max_element());
    let shadow = Ray::spawn(point, normal, wi);
    if scene.occluded(&shadow, distance_m - SHADOW_CLIP_RELATIVE * scale, u32::MAX) {
        return None;
    }
    // f_x·cos_x · G's remaining |cos_z,x| / d² · f_z·cos_z,y · (π L / p_emit) / |cos_z,y|:
    // the light path's pdf in area measure at z has the cosine toward y in it.
    let geometry = cos_z_x.abs() / (distance_m * distance_m) / cos_z_light.abs();
    Some(Connection { contribution: at_x.f_cos * at_z.f_cos * lv.power * (geometry * weight), distance_m })
}
