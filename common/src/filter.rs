//! Pixel reconstruction filters, applied by filter importance sampling: a
//! camera sample's offset from its pixel's centre is drawn from the filter
//! itself, so every sample still counts (with weight one) toward its own
//! pixel, and so its own tile. The filters are Mitsuba's (`box`, `tent`, and
//! `gaussian`, which Mitsuba uses when a film names none).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// A separable filter, its extent in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum PixelFilter {
    /// Uniform over the pixel (radius 0.5). A struct variant, not a unit
    /// one, so serde refuses unknown fields beside its tag as it does for the others.
    Box {},
    /// 1 − |x| / radius on (−radius, radius); Mitsuba's default radius is 1.
    Tent { radius_px: f64 },
    /// exp(−x² / 2σ²) less its value at 4σ, clamped at 0 beyond (Mitsuba's
    /// truncated Gaussian; its default σ is 0.5 pixels).
    Gaussian { stddev_px: f64 },
}

/// Largest accepted filter radius, pixels.
pub const MAX_FILTER_RADIUS_PX: f64 = 16.0;

impl Default for PixelFilter {
    fn default() -> Self {
        PixelFilter::Box {}
    }
}

impl PixelFilter {
    pub fn is_box(&self) -> bool {
        *self == PixelFilter::Box {}
    }

    /// The filter's radius, pixels.
    pub fn radius_px(&self) -> f64 {
        match *self {
            PixelFilter::Box {} => 0.5,
            PixelFilter::Tent { radius_px } => radius_px,
            PixelFilter::Gaussian { stddev_px } => 4.0 * stddev_px,
        }
    }

    /// `Err` with the reason unless the radius is in (0, 16] pixels.
    pub fn check(&self) -> Result<(), String> {
        let r = self.radius_px();
        if !(r > 0.0 && r <= MAX_FILTER_RADIUS_PX) {
            return Err(format!("the radius must be in (0, {MAX_FILTER_RADIUS_PX}] pixels, got {r}"));
        }
        Ok(())
    }

    /// The offset from the pixel centre, pixels, distributed as the filter
    /// (each axis by its inverse CDF).
    #[inline]
    pub fn sample_offset(&self, u: DVec2) -> DVec2 {
        DVec2::new(self.sample_1d(u.x), self.sample_1d(u.y))
    }

    fn sample_1d(&self, u: f64) -> f64 {
        match *self {
            PixelFilter::Box {} => u - 0.5,
            PixelFilter::Tent { radius_px: r } => {
                if u < 0.5 {
                    r * ((2.0 * u).sqrt() - 1.0)
                } else {
                    r * (1.0 - (2.0 - 2.0 * u).sqrt())
                }
            }
            PixelFilter::Gaussian { stddev_px } => gaussian_inverse_cdf(stddev_px, u),
        }
    }

    /// The 1D filter's value (unnormalised), for tests.
    pub fn eval_1d(&self, x: f64) -> f64 {
        match *self {
            PixelFilter::Box {} => f64::from(x.abs() <= 0.5),
            PixelFilter::Tent { radius_px: r } => (1.0 - x.abs() / r).max(0.0),
            PixelFilter::Gaussian { stddev_px: s } => {
                let bias = (-(4.0 * s) * (4.0 * s) / (2.0 * s * s)).exp();
                if x.abs() >= 4.0 * s { 0.0 } else { ((-x * x / (2.0 * s * s)).exp() - bias).max(0.0) }
            }
        }
    }
}

/// The truncated Gaussian's CDF over [−4σ, x], unnormalised.
fn gaussian_cdf(s: f64, x: f64) -> f64 {
    let r = 4.0 * s;
    let bias = (-8.0f64).exp(); // exp(−r² / 2σ²) with r = 4σ
    let k = s * (std::f64::consts::PI / 2.0).sqrt();
    let scale = 1.0 / (s * std::f64::consts::SQRT_2);
    k * (libm::erf(x * scale) - libm::erf(-r * scale)) - bias * (x + r)
}

/// Inverts the truncated Gaussian's CDF by bisection (60 halvings of
/// [−4σ, 4σ] reach the f64 resolution; a fixed count keeps it deterministic).
fn gaussian_inverse_cdf(s: f64, u: f64) -> f64 {
    let r = 4.0 * s;
    let target = u * gaussian_cdf(s, r);
    let (mut lo, mut hi) = (-r, r);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if gaussian_cdf(s, mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sampled offsets follow the filter: a 40-bin histogram of 400 000
    /// draws against the filter's integral over each bin (χ² at 1e-3
    /// significance for 39 degrees of freedom is 72.1).
    #[test]
    fn offsets_follow_the_filter() {
        for f in [PixelFilter::Tent { radius_px: 1.0 }, PixelFilter::Gaussian { stddev_px: 0.5 }] {
            let r = f.radius_px();
            let bins = 40;
            let n = 400_000;
            let mut counts = vec![0f64; bins];
            for i in 0..n {
                let u = (i as f64 + 0.5) / n as f64; // stratified: the inverse CDF is monotone
                let x = f.sample_1d(u);
                assert!(x.abs() <= r);
                counts[(((x + r) / (2.0 * r)) * bins as f64).min(bins as f64 - 1.0) as usize] += 1.0;
            }
            // Expected mass per bin by the midpoint rule on a fine grid.
            let fine = 200;
            let mass: Vec<f64> = (0..bins)
                .map(|b| {
                    (0..fine)
                        .map(|j| f.eval_1d(-r + 2.0 * r * (b as f64 + (j as f64 + 0.5) / fine as f64) / bins as f64))
                        .sum::<f64>()
                })
                .collect();
            let total: f64 = mass.iter().sum();
            let chi2: f64 = mass
                .iter()
                .zip(&counts)
                .map(|(m, c)| {
                    let e = m / total * n as f64;
                    if e > 0.0 { (c - e).powi(2) / e } else { 0.0 }
                })
                .sum();
            assert!(chi2 < 72.1, "{f:?}: χ² = {chi2}");
        }
    }
}
