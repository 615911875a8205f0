//! Helpers shared by the integration tests.

use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::settings::{RenderSettings, RenderSettingsSpec};

pub fn settings(spec: RenderSettingsSpec) -> RenderSettings {
    spec.validate().expect("valid test settings")
}

/// The whole frame as one unit with samples `start..start+count`.
pub fn full_frame(settings: &RenderSettings, start: u64, count: u64) -> Unit {
    Unit {
        index: 0,
        tile: TileRect { x0: 0, y0: 0, width: settings.width(), height: settings.height() },
        samples: SampleRange { start, count },
    }
}

/// Mean and standard error of the mean of `values`.
pub fn mean_and_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}
