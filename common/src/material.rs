//! Materials: how a surface scatters (BSDF sampling and evaluation) or emits.

use crate::sampler::SampleStream;
use crate::sampling::{Frame, cosine_hemisphere_pdf, cube_to_uniform_ball, square_to_cosine_hemisphere};
use glam::DVec3;
use std::f64::consts::FRAC_1_PI;

/// RGB, linear. Reflectances in [0, 1]; radiance in W·sr⁻¹·m⁻² per channel.
pub type Rgb = DVec3;

/// Which sides of a surface scatter light.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sides {
    /// Both, each about the normal flipped toward the viewer.
    #[default]
    Both,
    /// Only the side the shading normal points to; seen from behind the
    /// surface is black (Mitsuba's one-sided BSDFs).
    Front,
}

/// The closed set of materials.
#[derive(Debug, Clone, PartialEq)]
pub enum Material {
    /// Ideal diffuse reflector.
    Lambertian { albedo: Rgb, sides: Sides },
    /// Mirror reflection perturbed by a uniform offset in a ball of radius
    /// `fuzz` (fuzz 0 is a perfect mirror). Has no closed-form pdf, so it is
    /// treated as a specular lobe: no light sampling at its vertices.
    Metal { albedo: Rgb, fuzz: f64, sides: Sides },
    /// Clear glass with refractive index `ior` relative to the outside
    /// (interior over exterior index); light inside travels `ior` times its
    /// geometric length of optical path, as every path starts outside.
    Dielectric { ior: f64 },
    /// Area light, emitting `radiance` from the front side (sphere: outward;
    /// quad: along edge_u × edge_v). Absorbs everything it is hit by.
    Emitter { radiance: Rgb },
}

/// Whether a scattering lobe can be connected to a light by next-event estimation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lobe {
    /// Has a pdf: light sampling applies and MIS weights emitter hits after it.
    Diffuse,
    /// Delta-like: emitter hits after it count fully.
    Specular,
}

/// A sampled scattering direction.
#[derive(Debug, Clone, Copy)]
pub struct BsdfSample {
    pub wi: DVec3,
    /// f · |cos θi| / pdf: the factor by which path throughput changes.
    pub weight: Rgb,
    /// Solid-angle pdf (meaningful for `Lobe::Diffuse` only).
    pub pdf: f64,
    pub lobe: Lobe,
    /// Refractive index of the medium `wi` travels in (1 = vacuum).
    pub medium_ior: f64,
}

/// The local geometry a material needs.
#[derive(Debug, Clone, Copy)]
pub struct ShadingPoint {
    /// Unit direction toward where the path came from.
    pub wo: DVec3,
    /// Shading unit normal, outward (not flipped).
    pub normal: DVec3,
}

impl ShadingPoint {
    /// Normal flipped to the side `wo` is on.
    #[inline]
    pub fn facing_normal(&self) -> DVec3 {
        if self.wo.dot(self.normal) >= 0.0 { self.normal } else { -self.normal }
    }

    /// Whether a surface with these sides scatters toward `wo`.
    #[inline]
    fn scatters(&self, sides: Sides) -> bool {
        sides == Sides::Both || self.wo.dot(self.normal) > 0.0
    }
}

impl Material {
    /// Whether light sampling is worthwhile here (a lobe with a pdf).
    pub fn has_diffuse_lobe(&self) -> bool {
        matches!(self, Material::Lambertian { .. })
    }

    /// Samples wi. `None` means the path is absorbed.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn sample(&self, sp: &ShadingPoint, stream: &mut SampleStream) -> Option<BsdfSample> {
        match *self {
            Material::Lambertian { albedo, sides } => {
                if !sp.scatters(sides) {
                    return None;
                }
                let n = sp.facing_normal();
                let local = square_to_cosine_hemisphere(stream.next_2d());
                let wi = Frame::from_normal(n).to_world(local);
                let pdf = cosine_hemisphere_pdf(local.z);
                if pdf <= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi, weight: albedo, pdf, lobe: Lobe::Diffuse, medium_ior: 1.0 })
            }
            Material::Metal { albedo, fuzz, sides } => {
                if !sp.scatters(sides) {
                    return None;
                }
                let n = sp.facing_normal();
                let mirror = reflect(sp.wo, n);
                // Always draw the ball point so a fuzz-0 mirror uses the same
                // number of random dimensions as a fuzzy one.
                let offset = cube_to_uniform_ball(stream.next_3d()) * fuzz;
                let wi = (mirror + offset).normalize();
                if !(wi.dot(n) > 0.0) {
                    return None;
                }
                Some(BsdfSample { wi, weight: albedo, pdf: 0.0, lobe: Lobe::Specular, medium_ior: 1.0 })
            }
            Material::Dielectric { ior } => {
                let entering = sp.wo.dot(sp.normal) > 0.0;
                let n = sp.facing_normal();
                let (eta_i, eta_t) = if entering { (1.0, ior) } else { (ior, 1.0) };
                let cos_i = sp.wo.dot(n).min(1.0);
                let eta = eta_i / eta_t;
                let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
                let choose = stream.next_f64();
                if sin2_t >= 1.0 {
                    // Total internal reflection.
                    return Some(specular(reflect(sp.wo, n), DVec3::ONE, eta_i));
                }
                let cos_t = (1.0 - sin2_t).sqrt();
                let fresnel = fresnel_dielectric(cos_i, cos_t, eta_i, eta_t);
                if choose < fresnel {
                    Some(specular(reflect(sp.wo, n), DVec3::ONE, eta_i))
                } else {
                    let wi = (-sp.wo * eta + n * (eta * cos_i - cos_t)).normalize();
                    // Radiance is scaled by (η_t/η_i)⁻² crossing the boundary
                    // (pbrt's "non-symmetric scattering due to refraction").
                    Some(specular(wi, DVec3::splat(eta * eta), eta_t))
                }
            }
            Material::Emitter { .. } => None,
        }
    }

    /// BSDF value f(wo, wi) times |cos θi| and the solid-angle pdf of
    /// sampling wi, for lobes that have a pdf. Zero elsewhere.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn eval(&self, sp: &ShadingPoint, wi: DVec3) -> BsdfEval {
        match *self {
            Material::Lambertian { albedo, sides } => {
                let cos = sp.facing_normal().dot(wi);
                if cos <= 0.0 || !sp.scatters(sides) {
                    return BsdfEval { f_cos: DVec3::ZERO, pdf: 0.0 };
                }
                BsdfEval { f_cos: albedo * (FRAC_1_PI * cos), pdf: cosine_hemisphere_pdf(cos) }
            }
            _ => BsdfEval { f_cos: DVec3::ZERO, pdf: 0.0 },
        }
    }
}

/// A BSDF evaluated at one direction pair.
#[derive(Debug, Clone, Copy)]
pub struct BsdfEval {
    pub f_cos: Rgb,
    pub pdf: f64,
}

fn specular(wi: DVec3, weight: Rgb, medium_ior: f64) -> BsdfSample {
    BsdfSample { wi, weight, pdf: 0.0, lobe: Lobe::Specular, medium_ior }
}

/// Mirror of `wo` (pointing away from the surface) about `n`.
#[inline]
pub fn reflect(wo: DVec3, n: DVec3) -> DVec3 {
    2.0 * wo.dot(n) * n - wo
}

/// Unpolarised Fresnel reflectance of a dielectric interface.
fn fresnel_dielectric(cos_i: f64, cos_t: f64, eta_i: f64, eta_t: f64) -> f64 {
    let r_par = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t);
    let r_perp = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t);
    0.5 * (r_par * r_par + r_perp * r_perp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_at_normal_incidence() {
        // ((n−1)/(n+1))² = 0.04 for n = 1.5.
        assert!((fresnel_dielectric(1.0, 1.0, 1.0, 1.5) - 0.04).abs() < 1e-12);
    }

    #[test]
    fn lambertian_eval_matches_sample() {
        let m = Material::Lambertian { albedo: DVec3::new(0.5, 0.6, 0.7), sides: Sides::Both };
        let sp = ShadingPoint { wo: DVec3::new(0.0, 0.6, 0.8), normal: DVec3::Z };
        let mut stream = SampleStream::new(1, 2, 3);
        for _ in 0..100 {
            let s = m.sample(&sp, &mut stream).expect("sample");
            let e = m.eval(&sp, s.wi);
            assert!((e.pdf - s.pdf).abs() < 1e-12);
            assert!((e.f_cos / e.pdf - s.weight).length() < 1e-12);
        }
    }

    #[test]
    fn perfect_mirror_reflects_exactly() {
        let m = Material::Metal { albedo: DVec3::ONE, fuzz: 0.0, sides: Sides::Both };
        let wo = DVec3::new(0.6, 0.0, 0.8);
        let s = m.sample(&ShadingPoint { wo, normal: DVec3::Z }, &mut SampleStream::new(0, 0, 0)).expect("sample");
        assert!((s.wi - DVec3::new(-0.6, 0.0, 0.8)).length() < 1e-12);
    }

    /// A one-sided surface is black from behind: no sample, no value.
    #[test]
    fn one_sided_is_black_from_behind() {
        let m = Material::Lambertian { albedo: DVec3::ONE, sides: Sides::Front };
        let behind = ShadingPoint { wo: DVec3::new(0.0, 0.6, -0.8), normal: DVec3::Z };
        assert!(m.sample(&behind, &mut SampleStream::new(0, 0, 0)).is_none());
        assert_eq!(m.eval(&behind, -DVec3::Z).f_cos, DVec3::ZERO);
        let front = ShadingPoint { wo: DVec3::new(0.0, 0.6, 0.8), normal: DVec3::Z };
        assert!(m.sample(&front, &mut SampleStream::new(0, 0, 0)).is_some());
        let mirror = Material::Metal { albedo: DVec3::ONE, fuzz: 0.0, sides: Sides::Front };
        assert!(mirror.sample(&behind, &mut SampleStream::new(0, 0, 0)).is_none());
    }

    /// Refraction obeys Snell's law and energy is split by Fresnel.
    #[test]
    fn dielectric_snell() {
        let m = Material::Dielectric { ior: 1.5 };
        let wo = DVec3::new(0.5, 0.0, 0.75f64.sqrt());
        let sp = ShadingPoint { wo, normal: DVec3::Z };
        let (mut reflected, n) = (0, 10_000);
        for i in 0..n {
            let s = m.sample(&sp, &mut SampleStream::new(0, i, 0)).expect("sample");
            if s.wi.z > 0.0 {
                reflected += 1;
            } else {
                let sin_t = (s.wi.x * s.wi.x + s.wi.y * s.wi.y).sqrt();
                assert!((sin_t * 1.5 - 0.5).abs() < 1e-12, "Snell: sin_t {sin_t}");
                assert_eq!(s.medium_ior, 1.5);
            }
        }
        let cos_t = (1.0 - (0.5f64 / 1.5).powi(2)).sqrt();
        let f = fresnel_dielectric(0.75f64.sqrt(), cos_t, 1.0, 1.5);
        // Binomial: sd = sqrt(f(1−f)/n) ≈ 0.002; allow 5 sd.
        let frac = reflected as f64 / n as f64;
        assert!((frac - f).abs() < 5.0 * (f * (1.0 - f) / n as f64).sqrt(), "{frac} vs {f}");
    }
}
