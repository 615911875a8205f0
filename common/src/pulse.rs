//! The emitted pulse and the time bins: spreading one path's arrival over bins.
//!
//! A path of optical length L delivers its energy at delay L / c after the
//! pulse's emission profile p(τ) (unit mass, centred on τ = 0). Bin k receives
//! the integral of p(τ − L/c) over [t0 + k·dt, t0 + (k+1)·dt), so the bins of
//! one path sum to 1 when the window covers the whole pulse.

use crate::SPEED_OF_LIGHT_M_PER_S;

/// The time window: `count` bins of width `dt_s` starting at `t0_s` (seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeBins {
    t0_s: f64,
    dt_s: f64,
    count: u32,
}

impl TimeBins {
    /// `None` unless dt > 0, t0 and dt are finite and count ≥ 1.
    pub fn new(t0_s: f64, dt_s: f64, count: u32) -> Option<TimeBins> {
        (t0_s.is_finite() && dt_s.is_finite() && dt_s > 0.0 && count >= 1).then_some(TimeBins { t0_s, dt_s, count })
    }

    pub fn t0_s(&self) -> f64 {
        self.t0_s
    }
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    pub fn count(&self) -> u32 {
        self.count
    }

    /// The window's end: the end of its last bin.
    #[inline]
    pub fn end_s(&self) -> f64 {
        self.edge_s(self.count)
    }

    /// Start time of bin k (k may equal `count` for the window's end).
    #[inline]
    pub fn edge_s(&self, k: u32) -> f64 {
        self.t0_s + k as f64 * self.dt_s
    }

    /// The bin containing time t, if any. Computed in f64: at 1 ps bins a
    /// 10 km path needs ~1e8 distinct indices, past f32's 2^24.
    #[inline]
    pub fn bin_of(&self, t_s: f64) -> Option<u32> {
        let x = ((t_s - self.t0_s) / self.dt_s).floor();
        if x >= 0.0 && x < self.count as f64 { Some(x as u32) } else { None }
    }
}

/// The closed set of emission profiles. Each has unit energy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pulse {
    /// All energy at τ = 0.
    Delta,
    /// Normal distribution with standard deviation `sigma_s` > 0.
    Gaussian { sigma_s: f64 },
    /// Uniform over [−width/2, width/2), `width_s` > 0.
    Box { width_s: f64 },
}

/// Half-width of the Gaussian window in σ: the mass beyond ±8σ is 1.2e-15,
/// below f64 round-off of the in-window sum.
const GAUSSIAN_WINDOW_SIGMAS: f64 = 8.0;

impl Pulse {
    /// Earliest delay, relative to a path's arrival, at which `spread`
    /// deposits anything (≤ 0): the left edge of its window.
    pub fn lead_s(&self) -> f64 {
        match *self {
            Pulse::Delta => 0.0,
            Pulse::Gaussian { sigma_s } => -GAUSSIAN_WINDOW_SIGMAS * sigma_s,
            Pulse::Box { width_s } => -0.5 * width_s,
        }
    }

    /// Latest delay, relative to a path's arrival, at which `spread`
    /// deposits anything (≥ 0): the right edge of its window.
    pub fn lag_s(&self) -> f64 {
        match *self {
            Pulse::Delta => 0.0,
            Pulse::Gaussian { sigma_s } => GAUSSIAN_WINDOW_SIGMAS * sigma_s,
            Pulse::Box { width_s } => 0.5 * width_s,
        }
    }

    /// Calls `deposit(bin, weight)` for each bin that receives part of a unit
    /// of energy arriving (pulse centre) at `arrival_s`. Weights are ≥ 0, in
    /// increasing bin order, and sum to the pulse mass inside the window.
    #[inline]
    pub fn spread(&self, bins: &TimeBins, arrival_s: f64, mut deposit: impl FnMut(u32, f64)) {
        match *self {
            Pulse::Delta => {
                if let Some(k) = bins.bin_of(arrival_s) {
                    deposit(k, 1.0);
                }
            }
            Pulse::Gaussian { sigma_s } => {
                let Some((first, last)) = bin_range(bins, arrival_s, GAUSSIAN_WINDOW_SIGMAS * sigma_s) else {
                    return;
                };
                let inv_sigma = 1.0 / sigma_s;
                let table = normal_cdf_table();
                let cdf = |t: f64| table.cdf((t - arrival_s) * inv_sigma);
                let mut lower = cdf(bins.edge_s(first));
                for k in first..=last {
                    let upper = cdf(bins.edge_s(k + 1));
                    let w = (upper - lower).max(0.0);
                    if w > 0.0 {
                        deposit(k, w);
                    }
                    lower = upper;
                }
            }
            Pulse::Box { width_s } => {
                let start = arrival_s - 0.5 * width_s;
                let end = arrival_s + 0.5 * width_s;
                // The span as represented, not width_s: at a 4 ns arrival a
                // femtosecond box is only a few hundred ulps wide.
                let span = end - start;
                let Some((first, last)) = bin_range(bins, arrival_s, 0.5 * width_s) else {
                    return;
                };
                for k in first..=last {
                    let overlap = end.min(bins.edge_s(k + 1)) - start.max(bins.edge_s(k));
                    if overlap > 0.0 {
                        deposit(k, overlap / span);
                    }
                }
            }
        }
    }
}

/// The standard normal CDF Φ tabulated on [−8, 8] and interpolated by cubic
/// Hermite segments with the exact density as slope. Interpolation error is
/// below 1e-11 (step h = 1/128: h⁴/384 · max|Φ⁗| ≈ 5e-12), and a bin's
/// weight is a difference of one interpolant, so a path's weights still sum
/// exactly (to rounding) to Φ(last edge) − Φ(first edge). A table lookup is
/// several times cheaper than erfc, and NEE deposits every diffuse vertex
/// into ~20 bins.
#[derive(Debug)]
struct NormalCdfTable {
    values: Vec<f64>,
    densities: Vec<f64>,
}

const CDF_TABLE_RANGE: f64 = GAUSSIAN_WINDOW_SIGMAS;
const CDF_TABLE_STEPS_PER_SIGMA: f64 = 128.0;

fn normal_cdf_table() -> &'static NormalCdfTable {
    static TABLE: std::sync::OnceLock<NormalCdfTable> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let n = (2.0 * CDF_TABLE_RANGE * CDF_TABLE_STEPS_PER_SIGMA) as usize;
        let z = |i: usize| -CDF_TABLE_RANGE + i as f64 / CDF_TABLE_STEPS_PER_SIGMA;
        NormalCdfTable {
            values: (0..=n).map(|i| exact_normal_cdf(z(i))).collect(),
            densities: (0..=n).map(|i| (-0.5 * z(i) * z(i)).exp() / (2.0 * std::f64::consts::PI).sqrt()).collect(),
        }
    })
}

/// Φ(z) from erfc, accurate in both tails.
fn exact_normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

impl NormalCdfTable {
    #[inline]
    fn cdf(&self, z: f64) -> f64 {
        let x = (z + CDF_TABLE_RANGE) * CDF_TABLE_STEPS_PER_SIGMA;
        if !(x > 0.0) {
            return 0.0;
        }
        let i = x as usize;
        if i + 1 >= self.values.len() {
            return 1.0;
        }
        let t = x - i as f64;
        let h = 1.0 / CDF_TABLE_STEPS_PER_SIGMA;
        let (p0, p1) = (self.values[i], self.values[i + 1]);
        let (m0, m1) = (self.densities[i] * h, self.densities[i + 1] * h);
        let t2 = t * t;
        let t3 = t2 * t;
        (2.0 * t3 - 3.0 * t2 + 1.0) * p0 + (t3 - 2.0 * t2 + t) * m0 + (-2.0 * t3 + 3.0 * t2) * p1 + (t3 - t2) * m1
    }
}

/// Bins overlapping [centre − half_width, centre + half_width], clipped to the window.
#[inline]
fn bin_range(bins: &TimeBins, centre_s: f64, half_width_s: f64) -> Option<(u32, u32)> {
    let lo = ((centre_s - half_width_s - bins.t0_s) / bins.dt_s).floor();
    let hi = ((centre_s + half_width_s - bins.t0_s) / bins.dt_s).floor();
    let count = bins.count as f64;
    if hi < 0.0 || lo >= count || lo.is_nan() || hi.is_nan() {
        return None;
    }
    Some((lo.max(0.0) as u32, hi.min(count - 1.0) as u32))
}

/// Arrival time of light that travelled `optical_length_m`.
#[inline]
pub fn arrival_s(optical_length_m: f64) -> f64 {
    optical_length_m / SPEED_OF_LIGHT_M_PER_S
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(p: Pulse, bins: &TimeBins, t: f64) -> Vec<(u32, f64)> {
        let mut out = Vec::new();
        p.spread(bins, t, |k, w| out.push((k, w)));
        out
    }

    fn total(p: Pulse, bins: &TimeBins, t: f64) -> f64 {
        collect(p, bins, t).iter().map(|(_, w)| w).sum()
    }

    #[test]
    fn delta_lands_in_one_bin() {
        let bins = TimeBins::new(0.0, 40e-12, 200).expect("bins");
        assert_eq!(collect(Pulse::Delta, &bins, 3.7785e-9), vec![(94, 1.0)]);
        assert!(collect(Pulse::Delta, &bins, -1e-12).is_empty());
        assert!(collect(Pulse::Delta, &bins, 8e-9).is_empty());
    }

    /// Unit mass: the Gaussian's bins sum to 1 up to the 1.2e-15 mass
    /// outside ±8σ and f64 round-off; the box's up to round-off.
    #[test]
    fn pulses_have_unit_mass() {
        let bins = TimeBins::new(0.0, 40e-12, 200).expect("bins");
        for sigma in [1e-15, 5e-12, 50e-12, 400e-12] {
            let s = total(Pulse::Gaussian { sigma_s: sigma }, &bins, 4.01e-9);
            assert!((s - 1.0).abs() < 1e-12, "σ {sigma}: {s}");
        }
        for width in [1e-15, 40e-12, 123e-12] {
            let s = total(Pulse::Box { width_s: width }, &bins, 4.01e-9);
            assert!((s - 1.0).abs() < 1e-12, "width {width}: {s}");
        }
    }

    #[test]
    fn tabulated_cdf_matches_erfc() {
        let table = normal_cdf_table();
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let z = -8.0 + 16.0 * i as f64 / 200_000.0 + 1e-7;
            worst = worst.max((table.cdf(z) - exact_normal_cdf(z)).abs());
        }
        assert!(worst < 1e-11, "worst error {worst:e}");
        assert_eq!(table.cdf(-9.0), 0.0);
        assert_eq!(table.cdf(9.0), 1.0);
        assert_eq!(table.cdf(f64::NAN), 0.0);
    }

    #[test]
    fn gaussian_is_symmetric_about_a_bin_edge() {
        let bins = TimeBins::new(0.0, 10e-12, 100).expect("bins");
        let w = collect(Pulse::Gaussian { sigma_s: 20e-12 }, &bins, 500e-12);
        let at = |k: u32| w.iter().find(|(b, _)| *b == k).map_or(0.0, |(_, x)| *x);
        for d in 0..10 {
            assert!((at(50 + d) - at(49 - d)).abs() < 1e-14);
        }
        // One-σ mass (±2 bins of 10 ps): 68.27 %.
        let one_sigma: f64 = (48..52).map(at).sum();
        assert!((one_sigma - 0.682_689_492).abs() < 1e-8, "{one_sigma}");
    }

    #[test]
    fn clipped_window_loses_outside_mass() {
        let bins = TimeBins::new(0.0, 40e-12, 10).expect("bins");
        // Centred on the window's end: half the mass is past it.
        let s = total(Pulse::Gaussian { sigma_s: 50e-12 }, &bins, 400e-12);
        assert!((s - 0.5).abs() < 1e-12, "{s}");
    }

    #[test]
    fn invalid_bins_are_rejected() {
        assert!(TimeBins::new(0.0, 0.0, 10).is_none());
        assert!(TimeBins::new(0.0, -1.0, 10).is_none());
        assert!(TimeBins::new(f64::NAN, 1.0, 10).is_none());
        assert!(TimeBins::new(0.0, 1.0, 0).is_none());
    }
}
