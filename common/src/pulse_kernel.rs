//! The deposit hot loop: a pulse's bin weights tabulated against where in a bin the light arrives.
//!
//! [`Pulse::spread`] evaluates the Gaussian's CDF at every bin edge a path
//! touches (~20 table look-ups per NEE vertex at σ = 50 ps, 40 ps bins).
//! Those weights depend only on the arrival's offset inside its bin, so a
//! [`DepositKernel`] tabulates the whole weight vector, and its derivative
//! with respect to the arrival time, at `steps` + 1 offsets per bin; a
//! deposit interpolates the vectors by cubic Hermite segments (four
//! multiply-adds per bin on contiguous memory, no look-up per edge).
//!
//! Accuracy: the Hermite error of each bin weight is at most
//! h⁴/384 · max|w⁗| with h the offset step and |w⁗| ≤ 2·max|φ‴|/σ⁴ ≈ 1.1/σ⁴,
//! so with h ≤ σ/8 it is below 7.3e-7 per unit of energy, with no bias in the
//! mass: every tabulated vector sums to the same window mass, and the
//! derivative vectors to zero (to rounding), so a path's weights sum to what
//! [`Pulse::spread`] gives. The ±8σ truncation is the same as `spread`'s.

use crate::material::Rgb;
use crate::pulse::{Pulse, TimeBins};

/// Half-width of the tabulated Gaussian, in σ (as [`Pulse::spread`]).
const WINDOW_SIGMAS: f64 = 8.0;
/// The offset step is at most σ / this (see the module's accuracy note).
const STEPS_PER_SIGMA: f64 = 8.0;
/// Above this many offsets per bin (a pulse far narrower than a bin) the
/// table is not worth it: `spread` touches only one or two bins then.
const MAX_STEPS: usize = 1024;

/// How a unit's deposits are spread over its bins.
#[derive(Debug, Clone)]
pub enum DepositKernel {
    /// The tabulated Gaussian.
    Table(GaussianTable),
    /// [`Pulse::spread`] directly (delta, box, and Gaussians much narrower than a bin).
    Direct { pulse: Pulse, bins: TimeBins },
}

/// Bin-weight vectors of a Gaussian pulse at `steps` + 1 arrival offsets per bin.
#[derive(Debug, Clone)]
pub struct GaussianTable {
    bins: TimeBins,
    steps: usize,
    taps: usize,
    /// Bin of the first tap relative to the bin the arrival falls in (≤ 0).
    first_tap: i64,
    /// Node-major: `weights[s·taps + j]` is the weight of tap j for light
    /// arriving at offset s·dt/steps into its bin.
    weights: Vec<f64>,
    /// The same layout: d(weight)/d(offset), per offset step (not per second).
    slopes: Vec<f64>,
}

impl DepositKernel {
    pub fn new(pulse: Pulse, bins: TimeBins) -> DepositKernel {
        match pulse {
            Pulse::Gaussian { sigma_s } => match GaussianTable::new(sigma_s, bins) {
                Some(table) => DepositKernel::Table(table),
                None => DepositKernel::Direct { pulse, bins },
            },
            _ => DepositKernel::Direct { pulse, bins },
        }
    }

    /// Adds `radiance` × bin weight for light arriving at `arrival_s` to
    /// `pixel`, one pixel's bins × RGB (bin k at `pixel[3k..3k + 3]`).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn deposit(&self, arrival_s: f64, radiance: Rgb, pixel: &mut [f64]) {
        match self {
            DepositKernel::Table(table) => table.deposit(arrival_s, radiance, pixel),
            DepositKernel::Direct { pulse, bins } => pulse.spread(bins, arrival_s, |k, w| {
                let v = &mut pixel[k as usize * 3..k as usize * 3 + 3];
                v[0] += radiance.x * w;
                v[1] += radiance.y * w;
                v[2] += radiance.z * w;
            }),
        }
    }

    /// Calls `out(bin, weight)` for each bin a unit of energy arriving at
    /// `arrival_s` reaches, in increasing bin order (zero weights included
    /// for the table); what [`DepositKernel::deposit`] adds, for tests.
    pub fn weights(&self, arrival_s: f64, mut out: impl FnMut(u32, f64)) {
        match self {
            DepositKernel::Table(table) => table.for_each_weight(arrival_s, &mut out),
            DepositKernel::Direct { pulse, bins } => pulse.spread(bins, arrival_s, out),
        }
    }
}

impl GaussianTable {
    /// `None` when σ is so much narrower than a bin that the table would need
    /// more than [`MAX_STEPS`] offsets (or σ is not positive).
    pub fn new(sigma_s: f64, bins: TimeBins) -> Option<GaussianTable> {
        let dt = bins.dt_s();
        let steps_f = (STEPS_PER_SIGMA * dt / sigma_s).ceil().max(1.0);
        if !(sigma_s > 0.0) || !(steps_f <= MAX_STEPS as f64) {
            return None;
        }
        let steps = steps_f as usize;
        let half_bins = WINDOW_SIGMAS * sigma_s / dt;
        // Light at offset u·dt (u in [0, 1]) reaches bins floor(u − half)..=floor(u + half).
        let first_tap = (-half_bins).floor() as i64;
        let last_tap = (1.0 + half_bins).floor() as i64;
        let taps = (last_tap - first_tap + 1) as usize;
        let mut weights = Vec::with_capacity((steps + 1) * taps);
        let mut slopes = Vec::with_capacity((steps + 1) * taps);
        let step_s = dt / steps as f64;
        for s in 0..=steps {
            let offset_s = s as f64 * step_s;
            // z of the lower edge of tap j, in σ.
            let z = |j: i64| ((first_tap + j) as f64 * dt - offset_s) / sigma_s;
            for j in 0..taps as i64 {
                let (lo, hi) = (z(j), z(j + 1));
                weights.push((clipped_cdf(hi) - clipped_cdf(lo)).max(0.0));
                // d/d(offset) of Φ(hi) − Φ(lo) is (φ(lo) − φ(hi))/σ; per step, × step.
                slopes.push((clipped_density(lo) - clipped_density(hi)) * step_s / sigma_s);
            }
        }
        Some(GaussianTable { bins, steps, taps, first_tap, weights, slopes })
    }

    /// The bin of the arrival, its offset node and the Hermite parameter in
    /// [0, 1], or `None` when no tap can land in the window.
    #[inline]
    fn locate(&self, arrival_s: f64) -> Option<(i64, usize, f64)> {
        let x = (arrival_s - self.bins.t0_s()) / self.bins.dt_s();
        // Reject before casting: NaN, and arrivals whose taps all miss the window.
        let count = self.bins.count() as f64;
        if !(x >= -(self.taps as f64) && x < count + self.taps as f64) {
            return None;
        }
        // Shifted to be positive, so truncation is floor (no libm call).
        let shift = self.taps as f64;
        let bin = ((x + shift) as i64) - self.taps as i64;
        let u = ((x - bin as f64) * self.steps as f64).clamp(0.0, self.steps as f64);
        let node = (u as usize).min(self.steps - 1);
        Some((bin, node, u - node as f64))
    }

    /// Taps of light arriving in `bin` that fall inside the window: the tap
    /// range and the window bin of its first tap; `None` if there are none.
    #[inline]
    fn tap_range(&self, bin: i64) -> Option<(usize, usize, usize)> {
        let first_bin = bin + self.first_tap;
        let lo = (-first_bin).clamp(0, self.taps as i64) as usize;
        let hi = (self.bins.count() as i64 - first_bin).clamp(0, self.taps as i64) as usize;
        (hi > lo).then(|| (lo, hi, (first_bin + lo as i64) as usize))
    }

    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn deposit(&self, arrival_s: f64, radiance: Rgb, pixel: &mut [f64]) {
        let Some((bin, node, v)) = self.locate(arrival_s) else { return };
        let Some((lo, hi, first)) = self.tap_range(bin) else { return };
        let [a, b, c, d] = hermite_basis(v);
        let at = node * self.taps;
        let w0 = &self.weights[at + lo..at + hi];
        let s0 = &self.slopes[at + lo..at + hi];
        let w1 = &self.weights[at + self.taps + lo..at + self.taps + hi];
        let s1 = &self.slopes[at + self.taps + lo..at + self.taps + hi];
        let out = &mut pixel[first * 3..(first + hi - lo) * 3];
        for ((((px, w0), s0), w1), s1) in out.chunks_exact_mut(3).zip(w0).zip(s0).zip(w1).zip(s1) {
            // Clamped: in the far tails the interpolant may dip ~1e-16 below zero.
            let w = (a * w0 + b * s0 + c * w1 + d * s1).max(0.0);
            px[0] += radiance.x * w;
            px[1] += radiance.y * w;
            px[2] += radiance.z * w;
        }
    }

    fn for_each_weight(&self, arrival_s: f64, mut out: impl FnMut(u32, f64)) {
        let Some((bin, node, v)) = self.locate(arrival_s) else { return };
        let Some((lo, hi, first)) = self.tap_range(bin) else { return };
        let [a, b, c, d] = hermite_basis(v);
        let at = node * self.taps;
        for j in lo..hi {
            let w = a * self.weights[at + j]
                + b * self.slopes[at + j]
                + c * self.weights[at + self.taps + j]
                + d * self.slopes[at + self.taps + j];
            out((first + j - lo) as u32, w.max(0.0));
        }
    }
}

/// Cubic Hermite basis at t in [0, 1]: weights of p0, m0, p1, m1.
#[inline]
fn hermite_basis(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [2.0 * t3 - 3.0 * t2 + 1.0, t3 - 2.0 * t2 + t, -2.0 * t3 + 3.0 * t2, t3 - t2]
}

/// Φ(z) truncated to [−8, 8] as [`Pulse::spread`] truncates it (0 below, 1 above).
fn clipped_cdf(z: f64) -> f64 {
    if z < -WINDOW_SIGMAS {
        0.0
    } else if z > WINDOW_SIGMAS {
        1.0
    } else {
        0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
    }
}

/// φ(z), zero outside [−8, 8] (the derivative of [`clipped_cdf`]).
fn clipped_density(z: f64) -> f64 {
    if z.abs() > WINDOW_SIGMAS { 0.0 } else { (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights(kernel: &DepositKernel, arrival_s: f64, count: u32) -> Vec<f64> {
        let mut w = vec![0.0; count as usize];
        kernel.weights(arrival_s, |k, x| w[k as usize] += x);
        w
    }

    fn direct(sigma_s: f64, bins: &TimeBins, arrival_s: f64) -> Vec<f64> {
        let mut w = vec![0.0; bins.count() as usize];
        Pulse::Gaussian { sigma_s }.spread(bins, arrival_s, |k, x| w[k as usize] += x);
        w
    }

    /// The table against the CDF-per-edge deposit, at arrivals all over and
    /// around the window (the early and late tails within 8σ + one bin of
    /// it included). Tolerance 1e-6 per bin per unit of energy: the Hermite
    /// bound of the module note (7.3e-7) plus the edge table's 1e-11 per
    /// edge. Window masses agree to 1e-12 when the whole ±8σ is inside the
    /// window (both truncate there, and the table's vectors telescope);
    /// when the window cuts the pulse, to 1e-6 (the mass is then one Hermite
    /// interpolant of Φ at the cut, error ≤ h⁴/384 · max|φ‴|/σ⁴ < 4e-7).
    #[test]
    fn table_matches_direct_deposit() {
        for (sigma_ps, dt_ps, count) in [(50.0, 40.0, 200), (5.0, 40.0, 60), (400.0, 40.0, 120), (50.0, 10.0, 300)] {
            let bins = TimeBins::new(1e-9, dt_ps * 1e-12, count).expect("bins");
            let sigma_s = sigma_ps * 1e-12;
            let kernel = DepositKernel::new(Pulse::Gaussian { sigma_s }, bins);
            assert!(matches!(kernel, DepositKernel::Table(_)), "σ {sigma_ps} ps, dt {dt_ps} ps");
            let (start, end) =
                (bins.t0_s() - 8.0 * sigma_s - bins.dt_s(), bins.edge_s(count) + 8.0 * sigma_s + bins.dt_s());
            let n = 20_011;
            let (mut worst, mut lit) = (0.0f64, 0);
            for i in 0..=n {
                let t = start + (end - start) * i as f64 / n as f64;
                let (table, exact) = (weights(&kernel, t, count), direct(sigma_s, &bins, t));
                for (a, b) in table.iter().zip(&exact) {
                    worst = worst.max((a - b).abs());
                }
                let (ma, mb): (f64, f64) = (table.iter().sum(), exact.iter().sum());
                let inside = t - 8.0 * sigma_s >= bins.t0_s() && t + 8.0 * sigma_s <= bins.edge_s(count);
                let tolerance = if inside { 1e-12 } else { 1e-6 };
                assert!((ma - mb).abs() < tolerance, "σ {sigma_ps} ps at {t:e} s: mass {ma} vs {mb}");
                lit += (mb > 0.0) as usize;
            }
            assert!(worst < 1e-6, "σ {sigma_ps} ps, dt {dt_ps} ps: worst bin error {worst:e}");
            assert!(lit > n / 2, "most arrivals reach the window ({lit})");
        }
    }

    /// Arrivals more than 8σ and a bin outside the window, and NaN, deposit nothing;
    /// one just inside the tail deposits a little.
    #[test]
    fn far_arrivals_deposit_nothing() {
        let bins = TimeBins::new(0.0, 40e-12, 100).expect("bins");
        let sigma_s = 50e-12;
        let kernel = DepositKernel::new(Pulse::Gaussian { sigma_s }, bins);
        let mut pixel = vec![0.0; 300];
        for t in [-8.0 * sigma_s - 41e-12, 4e-9 + 8.0 * sigma_s + 41e-12, -1e30, 1e30, f64::NAN, f64::INFINITY] {
            kernel.deposit(t, Rgb::ONE, &mut pixel);
        }
        assert!(pixel.iter().all(|&v| v == 0.0));
        kernel.deposit(-7.0 * sigma_s, Rgb::ONE, &mut pixel);
        let mass: f64 = pixel.iter().step_by(3).sum();
        let expected = 0.5 * libm::erfc(7.0 / std::f64::consts::SQRT_2);
        // The Hermite bound with φ‴ taken near z = 7 (|z³ − 3z|·φ(z) ≈ 2.9e-9
        // there): h⁴/384 · 2.9e-9/σ⁴ ≈ 1.8e-15, h = σ/8.
        assert!(mass > 0.0 && (mass - expected).abs() < 2e-15, "{mass} vs {expected}");
    }

    /// A pulse far narrower than a bin, and the other shapes, use `spread` itself.
    #[test]
    fn narrow_and_other_pulses_deposit_directly() {
        let bins = TimeBins::new(0.0, 40e-12, 100).expect("bins");
        for pulse in [Pulse::Gaussian { sigma_s: 1e-15 }, Pulse::Delta, Pulse::Box { width_s: 1e-12 }] {
            assert!(matches!(DepositKernel::new(pulse, bins), DepositKernel::Direct { .. }), "{pulse:?}");
        }
    }
}
