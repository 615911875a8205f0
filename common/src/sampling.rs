//! Warping functions from the unit square to directions and points, with their pdfs.
//!
//! Every warp is a direct inverse-CDF map (no rejection loops), so each
//! sample uses a fixed number of random dimensions and stays deterministic.

use glam::{DVec2, DVec3};
use std::f64::consts::{FRAC_PI_4, PI};

/// An orthonormal frame around a unit normal `n` (Duff et al. 2017, branchless).
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub s: DVec3,
    pub t: DVec3,
    pub n: DVec3,
}

impl Frame {
    pub fn from_normal(n: DVec3) -> Frame {
        let sign = 1.0_f64.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let s = DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let t = DVec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { s, t, n }
    }

    #[inline]
    pub fn to_world(&self, local: DVec3) -> DVec3 {
        self.s * local.x + self.t * local.y + self.n * local.z
    }

    #[inline]
    pub fn to_local(&self, world: DVec3) -> DVec3 {
        DVec3::new(world.dot(self.s), world.dot(self.t), world.dot(self.n))
    }
}

/// Shirley–Chiu concentric map of [0,1)² onto the unit disk (area preserving).
#[inline]
pub fn square_to_concentric_disk(u: DVec2) -> DVec2 {
    let o = 2.0 * u - DVec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return DVec2::ZERO;
    }
    // The map's angle is π/4·ratio with |ratio| ≤ 1; the second wedge is a
    // quarter turn away, where cos and sin swap. The wedges share one
    // evaluation, chosen by selects: a branch between them went either way
    // at random, so it was mispredicted half the time.
    let x_major = o.x.abs() > o.y.abs();
    let (major, minor) = if x_major { (o.x, o.y) } else { (o.y, o.x) };
    let (sin, cos) = sin_cos_quarter(FRAC_PI_4 * (minor / major));
    let (along, across) = (major * cos, major * sin);
    if x_major { DVec2::new(along, across) } else { DVec2::new(across, along) }
}

/// sin and cos of |x| ≤ π/4 by their Taylor series to x¹⁷ and x¹⁶: the
/// first omitted terms (x¹⁹/19! ≈ 1e-19, x¹⁸/18! ≈ 3e-18) are below half an
/// ulp of results near 0.7. Evaluated in Estrin's scheme (short dependency
/// chains): the camera-path hot loop calls this once per diffuse bounce,
/// where libm's general-range sincos cost several times more.
#[inline]
pub fn sin_cos_quarter(x: f64) -> (f64, f64) {
    debug_assert!(x.abs() <= FRAC_PI_4 * (1.0 + 1e-12));
    let z = x * x;
    (x * estrin9(&SIN_COEFFICIENTS, z), estrin9(&COS_COEFFICIENTS, z))
}

/// sin and cos of 2π·u for u in [0, 1]: the turn reduced to the nearest
/// quarter (exact: u − q/4 has no rounding for u in [0, 1]) and finished by
/// [`sin_cos_quarter`], which is several times cheaper than libm's sincos
/// and is what light sampling of spheres pays per shadow ray.
#[inline]
pub fn sin_cos_turn(u: f64) -> (f64, f64) {
    let quarter = (4.0 * u + 0.5) as i64; // round(4u) for u ≥ 0
    let x = 2.0 * PI * (u - quarter as f64 * 0.25);
    let (sin, cos) = sin_cos_quarter(x.clamp(-FRAC_PI_4, FRAC_PI_4));
    match quarter & 3 {
        0 => (sin, cos),
        1 => (cos, -sin),
        2 => (-sin, -cos),
        _ => (-cos, sin),
    }
}

/// Σ c[k]·z^k for k = 0..9.
#[inline(always)]
fn estrin9(c: &[f64; 9], z: f64) -> f64 {
    let z2 = z * z;
    let z4 = z2 * z2;
    // Plain products, not mul_add: without a guaranteed FMA unit (baseline
    // x86-64) mul_add is a slow library call.
    let p01 = c[1] * z + c[0];
    let p23 = c[3] * z + c[2];
    let p45 = c[5] * z + c[4];
    let p67 = c[7] * z + c[6];
    let p03 = p23 * z2 + p01;
    let p47 = p67 * z2 + p45;
    (c[8] * z4) * z4 + (p47 * z4 + p03)
}

/// (−1)^k / (2k+1)! and (−1)^k / (2k)!, k = 0..9.
const SIN_COEFFICIENTS: [f64; 9] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];
const COS_COEFFICIENTS: [f64; 9] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
];

/// Cosine-weighted direction on the hemisphere around +z.
#[inline]
pub fn square_to_cosine_hemisphere(u: DVec2) -> DVec3 {
    let d = square_to_concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    DVec3::new(d.x, d.y, z)
}

/// Solid-angle pdf of [`square_to_cosine_hemisphere`] at a direction with this cosine to +z.
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f64) -> f64 {
    if cos_theta > 0.0 { cos_theta / PI } else { 0.0 }
}

/// Uniform direction on the unit sphere; pdf 1 / 4π.
pub fn square_to_uniform_sphere(u: DVec2) -> DVec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turn(u.y);
    DVec3::new(r * cos_phi, r * sin_phi, z)
}

pub const UNIFORM_SPHERE_PDF: f64 = 1.0 / (4.0 * PI);

/// Uniform direction in the cone of half-angle θmax around +z, given
/// `one_minus_cos_max` = 1 − cos θmax. Taking 1 − cos θmax rather than
/// cos θmax keeps tiny cones (a 4 cm light seen from 10 km) from rounding to
/// an empty cone.
pub fn square_to_uniform_cone(u: DVec2, one_minus_cos_max: f64) -> DVec3 {
    let x = u.x * one_minus_cos_max; // 1 − cos θ
    let cos_theta = 1.0 - x;
    let sin_theta = (x * (2.0 - x)).max(0.0).sqrt();
    let (sin_phi, cos_phi) = sin_cos_turn(u.y);
    DVec3::new(sin_theta * cos_phi, sin_theta * sin_phi, cos_theta)
}

/// Solid-angle pdf of [`square_to_uniform_cone`] inside the cone.
#[inline]
pub fn uniform_cone_pdf(one_minus_cos_max: f64) -> f64 {
    1.0 / (2.0 * PI * one_minus_cos_max)
}

/// Uniform point in the unit ball.
pub fn cube_to_uniform_ball(u: DVec3) -> DVec3 {
    square_to_uniform_sphere(DVec2::new(u.x, u.y)) * u.z.cbrt()
}

/// Veach's power heuristic (β = 2) weight for the strategy with pdf `pdf_a`.
#[inline]
pub fn power_heuristic(pdf_a: f64, pdf_b: f64) -> f64 {
    let a2 = pdf_a * pdf_a;
    let b2 = pdf_b * pdf_b;
    if a2 + b2 > 0.0 && a2.is_finite() {
        a2 / (a2 + b2)
    } else if a2.is_infinite() {
        1.0
    } else {
        0.0
    }
}

/// Pearson's χ² goodness-of-fit over cells of the sphere, for tests of samplers.
#[cfg(test)]
pub(crate) mod chi2 {
    use glam::DVec3;
    use std::f64::consts::PI;

    pub const THETA_CELLS: usize = 20;
    pub const PHI_CELLS: usize = 40;

    fn cell_of(w: DVec3) -> usize {
        let theta = w.z.clamp(-1.0, 1.0).acos();
        let phi = w.y.atan2(w.x).rem_euclid(2.0 * PI);
        let i = ((theta / PI) * THETA_CELLS as f64).min(THETA_CELLS as f64 - 1.0) as usize;
        let j = ((phi / (2.0 * PI)) * PHI_CELLS as f64).min(PHI_CELLS as f64 - 1.0) as usize;
        i * PHI_CELLS + j
    }

    /// Expected probability of each (θ, φ) cell, integrating `pdf` (solid
    /// angle) with a 16×16 midpoint rule per cell.
    fn expected(pdf: &dyn Fn(DVec3) -> f64) -> Vec<f64> {
        let n = 16;
        let dtheta = PI / THETA_CELLS as f64;
        let dphi = 2.0 * PI / PHI_CELLS as f64;
        let mut out = vec![0.0; THETA_CELLS * PHI_CELLS];
        for i in 0..THETA_CELLS {
            for j in 0..PHI_CELLS {
                let mut acc = 0.0;
                for a in 0..n {
                    let theta = (i as f64 + (a as f64 + 0.5) / n as f64) * dtheta;
                    for b in 0..n {
                        let phi = (j as f64 + (b as f64 + 0.5) / n as f64) * dphi;
                        let w = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                        acc += pdf(w) * theta.sin();
                    }
                }
                out[i * PHI_CELLS + j] = acc * dtheta * dphi / (n * n) as f64;
            }
        }
        out
    }

    /// Runs the test: `sample(i)` draws the i-th direction. Cells with an
    /// expected count below 5 are pooled, as Pearson's test requires.
    /// Returns (statistic, critical value at significance 1e-3).
    pub fn test(samples: usize, sample: &dyn Fn(usize) -> Option<DVec3>, pdf: &dyn Fn(DVec3) -> f64) -> (f64, f64) {
        let mut observed = vec![0.0; THETA_CELLS * PHI_CELLS];
        for i in 0..samples {
            if let Some(w) = sample(i) {
                observed[cell_of(w)] += 1.0;
            }
        }
        let expected: Vec<f64> = expected(pdf).into_iter().map(|p| p * samples as f64).collect();
        let mut order: Vec<usize> = (0..expected.len()).collect();
        order.sort_by(|&a, &b| expected[a].total_cmp(&expected[b]));
        let (mut stat, mut dof) = (0.0, 0usize);
        let (mut pool_obs, mut pool_exp) = (0.0, 0.0);
        for &c in &order {
            if expected[c] < 5.0 {
                pool_obs += observed[c];
                pool_exp += expected[c];
                continue;
            }
            stat += (observed[c] - expected[c]).powi(2) / expected[c];
            dof += 1;
        }
        if pool_exp >= 5.0 {
            stat += (pool_obs - pool_exp).powi(2) / pool_exp;
            dof += 1;
        } else {
            // Too little pooled mass to test; it must still be (nearly) empty.
            assert!(pool_obs <= pool_exp + 5.0, "{pool_obs} samples where {pool_exp} expected");
        }
        let k = (dof - 1) as f64;
        let z = 3.090_232; // standard normal quantile at 1 − 1e-3
        let critical = k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
        (stat, critical)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::SampleStream;

    fn stream(i: usize) -> SampleStream {
        SampleStream::new(2024, i as u64, 0)
    }

    #[test]
    fn frame_is_orthonormal() {
        for i in 0..1000 {
            let n = square_to_uniform_sphere(stream(i).next_2d());
            let f = Frame::from_normal(n);
            for (a, b) in [(f.s, f.t), (f.s, f.n), (f.t, f.n)] {
                assert!(a.dot(b).abs() < 1e-12);
            }
            for v in [f.s, f.t, f.n] {
                assert!((v.length() - 1.0).abs() < 1e-12);
            }
            let w = DVec3::new(0.3, -0.4, 0.5);
            assert!((f.to_local(f.to_world(w)) - w).length() < 1e-12);
        }
    }

    /// Integrates a solid-angle pdf over the sphere by Monte Carlo with
    /// uniform directions: the estimate of ∫pdf dω has a standard error of
    /// sd(pdf)/(p_uniform·sqrt(n)); the callers' tolerances are 5 of those.
    fn integral_over_sphere(pdf: impl Fn(DVec3) -> f64, n: usize) -> (f64, f64) {
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for i in 0..n {
            let w = square_to_uniform_sphere(stream(i).next_2d());
            let v = pdf(w) / UNIFORM_SPHERE_PDF;
            sum += v;
            sum_sq += v * v;
        }
        let mean = sum / n as f64;
        let std_err = ((sum_sq / n as f64 - mean * mean) / n as f64).sqrt();
        (mean, std_err)
    }

    #[test]
    fn cosine_pdf_integrates_to_one() {
        let (integral, err) = integral_over_sphere(|w| cosine_hemisphere_pdf(w.z), 400_000);
        assert!((integral - 1.0).abs() < 5.0 * err, "{integral} ± {err}");
    }

    #[test]
    fn cone_pdf_integrates_to_one() {
        for cos_max in [0.0, 0.5, 0.9] {
            let omc = 1.0 - cos_max;
            let pdf = |w: DVec3| {
                if w.z >= cos_max { uniform_cone_pdf(omc) } else { 0.0 }
            };
            let (integral, err) = integral_over_sphere(pdf, 400_000);
            assert!((integral - 1.0).abs() < 5.0 * err, "cos_max {cos_max}: {integral} ± {err}");
        }
    }

    #[test]
    fn cosine_sampler_chi2() {
        let (stat, critical) =
            chi2::test(1_000_000, &|i| Some(square_to_cosine_hemisphere(stream(i).next_2d())), &|w| {
                cosine_hemisphere_pdf(w.z)
            });
        assert!(stat < critical, "χ² = {stat} ≥ {critical}");
    }

    #[test]
    fn cone_sampler_chi2() {
        // θmax = 36° lies on a cell edge (cells are 9° tall), so the
        // midpoint rule integrates the discontinuous pdf exactly.
        let cos_max: f64 = 36f64.to_radians().cos();
        let omc = 1.0 - cos_max;
        let (stat, critical) =
            chi2::test(1_000_000, &|i| Some(square_to_uniform_cone(stream(i).next_2d(), omc)), &|w| {
                if w.z >= cos_max { uniform_cone_pdf(omc) } else { 0.0 }
            });
        assert!(stat < critical, "χ² = {stat} ≥ {critical}");
    }

    /// The χ² test must be able to fail: a uniform-hemisphere sampler judged
    /// against the cosine pdf is rejected.
    #[test]
    fn chi2_rejects_wrong_sampler() {
        let (stat, critical) = chi2::test(
            1_000_000,
            &|i| {
                let w = square_to_uniform_sphere(stream(i).next_2d());
                Some(DVec3::new(w.x, w.y, w.z.abs()))
            },
            &|w| cosine_hemisphere_pdf(w.z),
        );
        assert!(stat > critical, "χ² = {stat} < {critical}");
    }

    #[test]
    fn quarter_sin_cos_matches_libm() {
        for i in 0..=10_000 {
            let x = FRAC_PI_4 * (i as f64 / 5_000.0 - 1.0);
            let (s, c) = sin_cos_quarter(x);
            assert!(
                (s - x.sin()).abs() <= 2.0 * f64::EPSILON * x.sin().abs().max(1e-300),
                "sin {x}: {s} vs {}",
                x.sin()
            );
            assert!((c - x.cos()).abs() <= 2.0 * f64::EPSILON, "cos {x}: {c} vs {}", x.cos());
        }
    }

    #[test]
    fn turn_sin_cos_matches_libm() {
        for i in 0..=40_000 {
            let u = i as f64 / 40_000.0;
            let (s, c) = sin_cos_turn(u);
            let phi = 2.0 * PI * u;
            // A few ulps of 1: the reduction's product 2π·(u − q/4) rounds once.
            assert!((s - phi.sin()).abs() <= 4.0 * f64::EPSILON, "sin {u}: {s} vs {}", phi.sin());
            assert!((c - phi.cos()).abs() <= 4.0 * f64::EPSILON, "cos {u}: {c} vs {}", phi.cos());
        }
    }

    #[test]
    fn ball_points_are_inside() {
        for i in 0..10_000 {
            assert!(cube_to_uniform_ball(stream(i).next_3d()).length() <= 1.0 + 1e-12);
        }
    }

    #[test]
    fn tiny_cone_is_not_empty() {
        // A 4 cm sphere 10 km away: 1 − cos θmax ≈ 8e-12, below f64's
        // resolution near 1 when formed as 1 − cos.
        let omc = 0.5 * (0.04f64 / 1e4).powi(2);
        let w = square_to_uniform_cone(DVec2::new(0.999, 0.3), omc);
        assert!(w.z < 1.0 || w.x != 0.0 || w.y != 0.0);
        assert!(uniform_cone_pdf(omc).is_finite());
    }
}
