//! The path integrator: one camera path, its contributions and their optical path lengths.
//!
//! A path is traced from the camera pinhole. Each time it delivers light it
//! calls `deposit(optical_length_m, radiance)`, where the length runs from the
//! pinhole to the emitter surface (the camera segment included, each segment
//! times the refractive index it travels through). The caller turns lengths
//! into arrival times and bins; the integrator knows nothing about time bins.

use crate::estimator::PathSettings;
use crate::material::{Lobe, Material, Rgb, ShadingPoint};
use crate::ray::Ray;
use crate::sampler::SampleStream;
use crate::sampling::power_heuristic;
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

/// Traces one camera path starting with `primary`.
#[inline]
pub fn trace_path(
    scene: &Scene,
    primary: Ray,
    stream: &mut SampleStream,
    settings: &PathSettings,
    mut deposit: impl FnMut(f64, Rgb),
) -> PathOutcome {
    let mut outcome = PathOutcome::default();
    let mut emit = |length_m: f64, radiance: Rgb| {
        if radiance.is_finite() && length_m.is_finite() {
            if radiance != DVec3::ZERO {
                deposit(length_m, radiance);
            }
        } else {
            outcome.dropped += 1;
        }
    };
    let estimator = settings.estimator;
    let has_lights = !scene.lights().is_empty();

    let mut ray = primary;
    let mut beta = DVec3::ONE;
    let mut length_m = 0.0_f64;
    let mut medium_ior = 1.0_f64;
    // State of the previous vertex, for MIS on emitter hits.
    let mut prev_lobe = Lobe::Specular; // the camera is a delta "lobe"
    let mut prev_pdf = 0.0_f64;
    let mut prev_point = ray.origin;

    for depth in 1..=settings.max_depth {
        let Some(hit) = scene.intersect(&ray, f64::INFINITY) else {
            break; // no environment light
        };
        length_m += hit.hit.t_m * medium_ior;
        let object = &scene.objects()[hit.object as usize];

        if let Material::Emitter { radiance } = object.material {
            if hit.hit.normal.dot(ray.dir) < 0.0 {
                let weight = estimator.emitter_hit_weight(prev_lobe == Lobe::Specular, prev_pdf, || {
                    object.shape.pdf_toward(prev_point, ray.dir, &hit.hit) * scene.light_pick_pdf(hit.object)
                });
                emit(length_m, beta * radiance * weight);
            }
            break; // emitters absorb
        }
        if depth == settings.max_depth {
            break;
        }

        let sp = ShadingPoint { wo: -ray.dir, normal: hit.hit.shading_normal };
        let point = hit.hit.point;

        if estimator.samples_lights() && has_lights && object.material.has_diffuse_lobe() {
            let choice = scene.pick_light(stream.next_f64());
            let u = stream.next_2d();
            let Some(choice) = choice else { unreachable!("the scene has lights") };
            let light_index = choice.object;
            let light = &scene.objects()[light_index as usize];
            if let (Material::Emitter { radiance }, Some(ls)) = (&light.material, light.shape.sample_toward(point, u)) {
                let eval = object.material.eval(&sp, ls.wi);
                if eval.pdf > 0.0 && ls.normal.dot(ls.wi) < 0.0 {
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
                        let weight = power_heuristic(pdf_light, eval.pdf) / pdf_light;
                        emit(length_m + ls.distance_m * medium_ior, beta * eval.f_cos * *radiance * weight);
                    }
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
        prev_lobe = bs.lobe;
        prev_pdf = bs.pdf;
        prev_point = point;
        medium_ior = bs.medium_ior;
        ray = Ray::spawn(point, hit.hit.normal, bs.wi);
    }
    outcome
}
