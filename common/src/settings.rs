//! Render settings: the user-facing spec (serde, CLI) and its validated form.

use crate::estimator::{Estimator, PathSettings};
use crate::pulse::{Pulse, TimeBins};
use crate::sampler::Sampler;
use serde::{Deserialize, Serialize};

/// A settings field that failed validation: `field: reason`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct SettingsError {
    pub field: &'static str,
    pub reason: String,
}

/// The pulse's temporal profile, as named in settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PulseShape {
    #[default]
    Gaussian,
    Delta,
    Box,
}

/// Render settings as written by a user (JSON or CLI flags). Every field
/// has the original toy's default. Times are picoseconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSettingsSpec {
    pub width: u32,
    pub height: u32,
    /// Samples (camera paths) per pixel.
    pub spp: u64,
    pub bins: u32,
    pub dt_ps: f64,
    pub t0_ps: f64,
    /// Standard deviation of the pulse. For the box pulse the box's width is
    /// σ·√12 (the uniform distribution with that standard deviation); 0 is a
    /// delta pulse whatever the shape.
    pub sigma_ps: f64,
    pub pulse: PulseShape,
    pub estimator: Estimator,
    /// Maximum path segments from the camera (max_depth − 1 bounces).
    pub max_depth: u32,
    pub seed: u64,
    /// Drop the leading bins no light can reach: bin 0 moves to the first bin
    /// that the earliest possible arrival (camera to nearest emitter, minus
    /// the pulse's lead) can touch, keeping the window's end. Needs the scene,
    /// so it is applied by [`crate::job::JobSpec::validate`].
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub auto_window: bool,
    /// Which numbers the camera samples draw (Owen-scrambled Sobol by
    /// default, or independent). A JSON without the field means
    /// independent, as every job before the choice existed; independent is
    /// left out when written, so those jobs keep their ids.
    #[serde(default = "Sampler::unspecified", skip_serializing_if = "Sampler::is_unspecified")]
    pub sampler: Sampler,
    /// Stops added to the movie's automatic exposure (finalisation's rule,
    /// named in render.json): +1 is twice as bright. Tracing ignores it; 0
    /// is left out when written, so jobs without it keep their ids.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub exposure_stops: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for RenderSettingsSpec {
    fn default() -> Self {
        RenderSettingsSpec {
            width: 640,
            height: 480,
            spp: 256,
            bins: 200,
            dt_ps: 40.0,
            t0_ps: 0.0,
            sigma_ps: 50.0,
            pulse: PulseShape::Gaussian,
            estimator: Estimator::Nee,
            max_depth: 8,
            seed: 1,
            auto_window: false,
            sampler: Sampler::default(),
            exposure_stops: 0.0,
        }
    }
}

/// Largest accepted image edge, pixels.
pub const MAX_IMAGE_EDGE: u32 = 65_536;
/// Largest accepted bin count.
pub const MAX_BINS: u32 = 1_000_000;
/// Largest accepted samples per pixel.
pub const MAX_SPP: u64 = 1 << 40;
/// Largest accepted path depth.
pub const MAX_DEPTH: u32 = 1024;
/// Widest accepted bin, picoseconds (bins must also be wider than 0).
pub const MAX_DT_PS: f64 = 1e12;
/// Largest accepted |t0|, picoseconds.
pub const MAX_ABS_T0_PS: f64 = 1e15;
/// Largest accepted |exposure_stops| (2^64 is far past any 8-bit frame).
pub const MAX_EXPOSURE_STOPS: f64 = 64.0;
/// Largest accepted pulse σ, picoseconds.
pub const MAX_SIGMA_PS: f64 = 1e12;

/// Validated render settings. Fields can only be read.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    spec: RenderSettingsSpec,
    bins: TimeBins,
    pulse: Pulse,
    path: PathSettings,
}

/// Russian roulette starts after this many bounces (the original toy's default).
pub const RUSSIAN_ROULETTE_AFTER_BOUNCES: u32 = 3;

impl RenderSettingsSpec {
    pub fn validate(&self) -> Result<RenderSettings, SettingsError> {
        let err = |field, reason: String| Err(SettingsError { field, reason });
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_IMAGE_EDGE {
                return err(field, format!("must be in 1..={MAX_IMAGE_EDGE} pixels, got {v}"));
            }
        }
        if self.spp == 0 || self.spp > MAX_SPP {
            return err("spp", format!("must be in 1..={MAX_SPP}, got {}", self.spp));
        }
        if self.bins == 0 || self.bins > MAX_BINS {
            return err("bins", format!("must be in 1..={MAX_BINS}, got {}", self.bins));
        }
        if !(self.dt_ps.is_finite() && self.dt_ps > 0.0 && self.dt_ps <= MAX_DT_PS) {
            return err(
                "dt_ps",
                format!("must be a finite number of picoseconds in (0, {MAX_DT_PS:e}], got {}", self.dt_ps),
            );
        }
        if !(self.t0_ps.is_finite() && self.t0_ps.abs() <= MAX_ABS_T0_PS) {
            return err(
                "t0_ps",
                format!("must be a finite number of picoseconds within ±{MAX_ABS_T0_PS:e}, got {}", self.t0_ps),
            );
        }
        if !(self.sigma_ps.is_finite() && self.sigma_ps >= 0.0 && self.sigma_ps <= MAX_SIGMA_PS) {
            return err(
                "sigma_ps",
                format!("must be a finite number of picoseconds in [0, {MAX_SIGMA_PS:e}], got {}", self.sigma_ps),
            );
        }
        if !(self.exposure_stops.is_finite() && self.exposure_stops.abs() <= MAX_EXPOSURE_STOPS) {
            return err(
                "exposure_stops",
                format!("must be a finite number of stops within ±{MAX_EXPOSURE_STOPS}, got {}", self.exposure_stops),
            );
        }
        if self.max_depth == 0 || self.max_depth > MAX_DEPTH {
            return err("max_depth", format!("must be in 1..={MAX_DEPTH}, got {}", self.max_depth));
        }
        let bins = TimeBins::new(self.t0_ps * 1e-12, self.dt_ps * 1e-12, self.bins)
            .ok_or_else(|| SettingsError { field: "dt_ps", reason: "does not form a valid time window".into() })?;
        let sigma_s = self.sigma_ps * 1e-12;
        let pulse = match self.pulse {
            _ if sigma_s == 0.0 => Pulse::Delta,
            PulseShape::Delta => Pulse::Delta,
            PulseShape::Gaussian => Pulse::Gaussian { sigma_s },
            PulseShape::Box => Pulse::Box { width_s: sigma_s * 12f64.sqrt() },
        };
        let path = PathSettings {
            estimator: self.estimator,
            max_depth: self.max_depth,
            russian_roulette_after: RUSSIAN_ROULETTE_AFTER_BOUNCES,
            horizon_m: horizon_m(&bins, &pulse),
        };
        Ok(RenderSettings { spec: self.clone(), bins, pulse, path })
    }
}

/// The optical length past which a path deposits nothing in `bins`: the
/// window's end plus the pulse's tail, and two bins of margin so that no
/// rounding in the deposit (whose table reaches one bin past the tail, with
/// zero weights there) can make a cut path's light count.
fn horizon_m(bins: &TimeBins, pulse: &Pulse) -> f64 {
    (bins.end_s() + pulse.lag_s() + 2.0 * bins.dt_s()) * crate::SPEED_OF_LIGHT_M_PER_S
}

impl RenderSettings {
    /// The settings with the first `skip` bins dropped (t0 moves later by
    /// `skip` bins, the window's end stays). `skip` must leave one bin.
    pub fn without_leading_bins(&self, skip: u32) -> RenderSettings {
        assert!(skip < self.bins.count(), "at least one bin must remain");
        let mut spec = self.spec.clone();
        spec.t0_ps += skip as f64 * spec.dt_ps;
        spec.bins -= skip;
        spec.auto_window = false;
        spec.validate().expect("a narrower window of valid settings is valid")
    }

    /// How many leading bins no light can reach, when the earliest possible
    /// arrival (pulse centre) is `earliest_arrival_s` (infinite: no emitter).
    pub fn empty_leading_bins(&self, earliest_arrival_s: f64) -> u32 {
        let bins = self.bins();
        let first = earliest_arrival_s + self.pulse().lead_s();
        if !first.is_finite() {
            return bins.count(); // no emitter: every bin is dark
        }
        let k = ((first - bins.t0_s()) / bins.dt_s()).floor();
        // One bin of margin for rounding at the edge.
        (k - 1.0).clamp(0.0, bins.count() as f64) as u32
    }

    pub fn spec(&self) -> &RenderSettingsSpec {
        &self.spec
    }
    pub fn width(&self) -> u32 {
        self.spec.width
    }
    pub fn height(&self) -> u32 {
        self.spec.height
    }
    pub fn spp(&self) -> u64 {
        self.spec.spp
    }
    pub fn seed(&self) -> u64 {
        self.spec.seed
    }
    pub fn bins(&self) -> &TimeBins {
        &self.bins
    }
    pub fn pulse(&self) -> &Pulse {
        &self.pulse
    }
    pub fn path(&self) -> &PathSettings {
        &self.path
    }
    pub fn sampler(&self) -> Sampler {
        self.spec.sampler
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_seeds() {
        let s = RenderSettingsSpec::default().validate().expect("valid");
        assert_eq!((s.width(), s.height(), s.spp()), (640, 480, 256));
        assert_eq!(s.bins().count(), 200);
        assert!((s.bins().dt_s() - 40e-12).abs() < 1e-24);
        assert_eq!(*s.pulse(), Pulse::Gaussian { sigma_s: 50e-12 });
        assert_eq!(s.path().max_depth, 8);
    }

    #[test]
    fn each_bad_field_is_named() {
        let cases: Vec<(&str, RenderSettingsSpec)> = vec![
            ("width", RenderSettingsSpec { width: 0, ..Default::default() }),
            ("height", RenderSettingsSpec { height: MAX_IMAGE_EDGE + 1, ..Default::default() }),
            ("spp", RenderSettingsSpec { spp: 0, ..Default::default() }),
            ("bins", RenderSettingsSpec { bins: 0, ..Default::default() }),
            ("dt_ps", RenderSettingsSpec { dt_ps: f64::NAN, ..Default::default() }),
            ("dt_ps", RenderSettingsSpec { dt_ps: -40.0, ..Default::default() }),
            ("t0_ps", RenderSettingsSpec { t0_ps: f64::INFINITY, ..Default::default() }),
            ("sigma_ps", RenderSettingsSpec { sigma_ps: -1.0, ..Default::default() }),
            ("max_depth", RenderSettingsSpec { max_depth: 0, ..Default::default() }),
            ("exposure_stops", RenderSettingsSpec { exposure_stops: f64::NAN, ..Default::default() }),
            ("exposure_stops", RenderSettingsSpec { exposure_stops: 65.0, ..Default::default() }),
        ];
        for (field, spec) in cases {
            let e = spec.validate().expect_err(field);
            assert_eq!(e.field, field, "{e}");
            assert!(e.to_string().starts_with(field));
        }
    }

    #[test]
    fn zero_sigma_is_a_delta_pulse() {
        for pulse in [PulseShape::Gaussian, PulseShape::Box, PulseShape::Delta] {
            let s = RenderSettingsSpec { sigma_ps: 0.0, pulse, ..Default::default() }.validate().expect("valid");
            assert_eq!(*s.pulse(), Pulse::Delta);
        }
    }

    #[test]
    fn json_rejects_unknown_fields() {
        let e = serde_json::from_str::<RenderSettingsSpec>(r#"{"widht": 10}"#).expect_err("unknown");
        assert!(e.to_string().contains("widht"), "{e}");
        let ok: RenderSettingsSpec = serde_json::from_str(r#"{"width": 10, "estimator": "brute"}"#).expect("ok");
        assert_eq!(ok.estimator, Estimator::Brute);
    }

    /// New settings use Sobol; a JSON without the field means independent
    /// (as before the choice existed), which is not written (so older job
    /// ids stay); a bad name is named.
    #[test]
    fn sampler_is_optional_in_json() {
        assert_eq!(RenderSettingsSpec::default().sampler, Sampler::Sobol);
        let spec: RenderSettingsSpec = serde_json::from_str(r#"{"width": 10}"#).expect("ok");
        assert_eq!(spec.sampler, Sampler::Independent);
        assert!(!serde_json::to_string(&spec).expect("json").contains("sampler"));
        let round_trip: RenderSettingsSpec =
            serde_json::from_str(&serde_json::to_string(&RenderSettingsSpec::default()).expect("json")).expect("ok");
        assert_eq!(round_trip, RenderSettingsSpec::default());
        let sobol: RenderSettingsSpec = serde_json::from_str(r#"{"sampler": "sobol"}"#).expect("ok");
        assert_eq!(sobol.validate().expect("valid").sampler(), Sampler::Sobol);
        assert!(serde_json::to_string(&sobol).expect("json").contains(r#""sampler":"sobol""#));
        let e = serde_json::from_str::<RenderSettingsSpec>(r#"{"sampler": "halton"}"#).expect_err("bad");
        assert!(e.to_string().contains("halton"), "{e}");
    }
}
