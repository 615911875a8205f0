//! Tone mapping: a streaming exposure statistic over the whole volume, a filmic curve, and sRGB encoding.

use super::tone_table::ToneTable;

/// A histogram of log2 luminance over every non-zero voxel, built one bin
/// of the movie at a time (the volume is never in memory at once). Cells are
/// 1/8 stop wide over 2^-200 .. 2^200, wide enough for radiances from 1e-30
/// to 1e30 times any pulse weight.
#[derive(Debug, Clone)]
pub struct LuminanceHistogram {
    counts: Vec<u64>,
    zeros: u64,
}

const CELLS_PER_STOP: f64 = 8.0;
const LOWEST_STOP: f64 = -200.0;
const STOPS: f64 = 400.0;

impl Default for LuminanceHistogram {
    fn default() -> Self {
        LuminanceHistogram { counts: vec![0; (STOPS * CELLS_PER_STOP) as usize], zeros: 0 }
    }
}

/// Rec. 709 / sRGB luminance of linear RGB.
pub fn luminance(rgb: [f32; 3]) -> f64 {
    0.2126 * rgb[0] as f64 + 0.7152 * rgb[1] as f64 + 0.0722 * rgb[2] as f64
}

/// Where a luminance falls in a [`LuminanceHistogram`]: a cell, or `None`
/// for the zeros (not positive, or not finite). Worked out once per voxel
/// when it goes into two histograms.
pub fn cell_of(y: f64) -> Option<usize> {
    if !(y > 0.0) || !y.is_finite() {
        return None;
    }
    Some(cell_from_bits(y).unwrap_or_else(|| cell_by_formula(y)))
}

/// The definition: `floor((log2 y + 200) · 8)`, clamped to the cells.
fn cell_by_formula(y: f64) -> usize {
    let cell = ((y.log2() - LOWEST_STOP) * CELLS_PER_STOP).floor();
    cell.clamp(0.0, STOPS * CELLS_PER_STOP - 1.0) as usize
}

/// 2^(j/8) for j = 1..=7: where the eighths of a stop start within an octave.
const EIGHTHS: [f64; 7] = [
    1.0905077326652577,
    1.189207115002721,
    1.2968395546510096,
    std::f64::consts::SQRT_2,
    1.5422108254079407,
    1.681792830507429,
    1.8340080864093424,
];
/// Mantissas this close (relative) to an eighth's edge go to the formula:
/// its log2 and rounding are off by ~1e-13 of a cell, and this margin is
/// 1e-8 of one.
const EDGE_MARGIN: f64 = 1e-9;

/// [`cell_by_formula`] without the `log2` (a third of measuring a volume):
/// the exponent's octave, and which eighth of it the mantissa is in. `None`
/// (use the formula) for subnormals and mantissas near an eighth's edge.
fn cell_from_bits(y: f64) -> Option<usize> {
    let bits = y.to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as i64;
    if exponent == 0 {
        return None;
    }
    let mantissa = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
    if !(1.0 + EDGE_MARGIN..=2.0 * (1.0 - EDGE_MARGIN)).contains(&mantissa) {
        return None;
    }
    let mut eighth = 0;
    for edge in EIGHTHS {
        if (mantissa - edge).abs() < edge * EDGE_MARGIN {
            return None;
        }
        eighth += (mantissa >= edge) as i64;
    }
    let cell = (exponent - 1023) * CELLS_PER_STOP as i64 + eighth - (LOWEST_STOP * CELLS_PER_STOP) as i64;
    Some(cell.clamp(0, (STOPS * CELLS_PER_STOP) as i64 - 1) as usize)
}

impl LuminanceHistogram {
    pub fn add(&mut self, y: f64) {
        self.add_cell(cell_of(y));
    }

    /// Adds a voxel by its [`cell_of`].
    pub fn add_cell(&mut self, cell: Option<usize>) {
        match cell {
            Some(cell) => self.counts[cell] += 1,
            None => self.zeros += 1,
        }
    }

    pub fn merge(&mut self, other: &LuminanceHistogram) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.zeros += other.zeros;
    }

    /// The luminance below which fraction `q` of the non-zero voxels lie
    /// (the upper edge of the cell holding that quantile), or `None` when
    /// every voxel is black.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        let total: u64 = self.counts.iter().sum();
        if total == 0 {
            return None;
        }
        let target = (q.clamp(0.0, 1.0) * total as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= target {
                return Some(2f64.powf(LOWEST_STOP + (i as f64 + 1.0) / CELLS_PER_STOP));
            }
        }
        None
    }
}

/// Geometric mean of the non-zero luminances (cell centres), if any.
impl LuminanceHistogram {
    pub fn geometric_mean(&self) -> Option<f64> {
        let total: u64 = self.counts.iter().sum();
        if total == 0 {
            return None;
        }
        let log_sum: f64 = self
            .counts
            .iter()
            .enumerate()
            .map(|(i, &c)| c as f64 * (LOWEST_STOP + (i as f64 + 0.5) / CELLS_PER_STOP))
            .sum();
        Some(2f64.powf(log_sum / total as f64))
    }
}

/// Exposure of the steady image: its log-average luminance lands on middle
/// grey (Reinhard's key of 0.18). A quantile would be set by the emitter,
/// which fills a few pixels of the steady image but holds most of its energy.
pub fn steady_exposure(histogram: &LuminanceHistogram) -> f64 {
    match histogram.geometric_mean() {
        Some(key) if key > 0.0 && key.is_finite() => 0.18 / key,
        _ => 1.0,
    }
}

/// The quantile of non-zero voxel luminance that is mapped to `EXPOSURE_TARGET`.
pub const EXPOSURE_QUANTILE: f64 = 0.995;
/// Pre-curve value the exposure quantile lands on (the curve maps 1.0 to ~0.8).
pub const EXPOSURE_TARGET: f64 = 1.0;

/// Exposure (a multiplier on linear radiance) from the volume's histogram:
/// 1 for an all-black volume, so nothing divides by zero.
pub fn exposure(histogram: &LuminanceHistogram) -> f64 {
    match histogram.quantile(EXPOSURE_QUANTILE) {
        Some(key) if key > 0.0 && key.is_finite() => EXPOSURE_TARGET / key,
        _ => 1.0,
    }
}

/// Which voxels set the movie's automatic exposure (named in render.json).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ExposureRule {
    /// The [`EXPOSURE_QUANTILE`] of the voxels of pixels that see no emitter
    /// (`lux_common::emitter_mask`): the light itself is left to saturate,
    /// and the light it casts sets the exposure.
    Q995WithoutEmitterPixels,
    /// The same quantile over every voxel: when the pixels that see no
    /// emitter are all black (or every pixel sees one).
    Q995AllPixels,
}

/// The movie's exposure: the automatic one and the user's stops on top of it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MovieExposure {
    /// What multiplies linear radiance before the curve: `auto · 2^stops`.
    pub exposure: f64,
    /// The automatic exposure, from `rule`.
    pub auto: f64,
    pub rule: ExposureRule,
    /// Stops added to the automatic exposure (`--exposure`).
    pub stops: f64,
}

/// The movie's exposure from the histogram of the voxels of unmasked pixels
/// (`unmasked`) and of every voxel (`all`), plus `stops`.
pub fn movie_exposure(unmasked: &LuminanceHistogram, all: &LuminanceHistogram, stops: f64) -> MovieExposure {
    let (auto, rule) = if unmasked.quantile(EXPOSURE_QUANTILE).is_some() {
        (exposure(unmasked), ExposureRule::Q995WithoutEmitterPixels)
    } else {
        (exposure(all), ExposureRule::Q995AllPixels)
    };
    MovieExposure { exposure: auto * stops.exp2(), auto, rule, stops }
}

/// Narkowicz's fit of the ACES filmic curve: a soft shoulder instead of
/// clipping, so the bright emitter and faint wavefronts share one exposure.
fn filmic(x: f64) -> f64 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The sRGB transfer function (IEC 61966-2-1).
fn srgb_encode(v: f64) -> f64 {
    if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 }
}

/// Linear radiance to an 8-bit sRGB pixel: [`curve`] of each channel times
/// the exposure, read from its table ([`super::tone_table`]).
pub fn tone_map(rgb: [f32; 3], exposure: f64) -> [u8; 3] {
    let table = ToneTable::get();
    rgb.map(|c| table.map(c as f64 * exposure))
}

/// The tone curve's definition, one channel: exposed linear radiance to its
/// 8-bit sRGB value (0 for NaN and negatives; filmic shoulder, sRGB
/// transfer, rounded).
pub(super) fn curve(x: f64) -> u8 {
    let v = srgb_encode(filmic(x));
    (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cell from the float's bits is the formula's, everywhere: on
    /// random positive floats of every exponent, and within 300 floats of
    /// every eighth-of-a-stop edge over the cells' whole range and beyond
    /// (where the bits and the formula could part).
    #[test]
    fn cells_from_bits_equal_the_formula() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        let check = |y: f64| {
            assert_eq!(cell_of(y), Some(cell_by_formula(y)), "y = {y:e} ({:#x})", y.to_bits());
        };
        let mut by_bits = 0;
        let random = 2_000_000;
        for _ in 0..random {
            let y = f64::from_bits(next() >> 1);
            if y > 0.0 && y.is_finite() {
                check(y);
                by_bits += cell_from_bits(y).is_some() as u64;
            }
        }
        // Most voxels take the fast path: the test would pass with the formula alone.
        assert!(by_bits > random * 99 / 100, "{by_bits} of {random} by the bits");
        for exponent in -1030..=1030 {
            for j in 0..8 {
                let edge = 2f64.powf(exponent as f64 + j as f64 / 8.0);
                for step in -300i64..=300 {
                    let y = f64::from_bits((edge.to_bits() as i64 + step) as u64);
                    if y > 0.0 && y.is_finite() {
                        check(y);
                    }
                }
            }
        }
        for y in [f64::MIN_POSITIVE, 5e-324, 1e-300, 1e-61, 2f64.powi(-200), 2f64.powi(200), 1e300, f64::MAX] {
            check(y);
        }
        assert_eq!(cell_of(0.0), None);
        assert_eq!(cell_of(-1.0), None);
        assert_eq!(cell_of(f64::NAN), None);
        assert_eq!(cell_of(f64::INFINITY), None);
    }

    #[test]
    fn black_volume_has_unit_exposure() {
        let mut h = LuminanceHistogram::default();
        for _ in 0..100 {
            h.add(0.0);
        }
        assert_eq!(exposure(&h), 1.0);
        assert_eq!(tone_map([0.0; 3], exposure(&h)), [0, 0, 0]);
    }

    /// Extreme radiances still give a visible image: exposure scales them
    /// so the bright quantile lands mid-curve.
    #[test]
    fn extreme_radiance_is_visible() {
        for scale in [1e-30, 1.0, 1e30] {
            let mut h = LuminanceHistogram::default();
            for i in 1..=1000 {
                h.add(scale * i as f64);
            }
            let e = exposure(&h);
            assert!(e.is_finite() && e > 0.0);
            let px = tone_map([(scale * 500.0) as f32; 3], e);
            assert!(px[0] > 30 && px[0] < 250, "scale {scale}: {px:?}");
        }
    }

    /// A few pixels of bright emitter no longer set the exposure when they are masked out.
    #[test]
    fn masked_emitter_does_not_set_the_exposure() {
        let (mut unmasked, mut all) = (LuminanceHistogram::default(), LuminanceHistogram::default());
        for i in 1..=1000 {
            unmasked.add(i as f64 * 1e-3);
            all.add(i as f64 * 1e-3);
        }
        for _ in 0..100 {
            all.add(1e4);
        }
        let e = movie_exposure(&unmasked, &all, 0.0);
        assert_eq!(e.rule, ExposureRule::Q995WithoutEmitterPixels);
        // Within a histogram cell (1/8 stop) of 1 / 0.995.
        assert!((e.exposure * 0.995 - 1.0).abs() < 0.1, "{e:?}");
        assert!(movie_exposure(&unmasked, &all, 1.0).exposure == 2.0 * e.exposure);
        let none = LuminanceHistogram::default();
        assert_eq!(movie_exposure(&none, &all, 0.0).rule, ExposureRule::Q995AllPixels);
    }

    #[test]
    fn curve_is_monotone_and_bounded() {
        let mut last = 0;
        for i in 0..1000 {
            let v = tone_map([i as f32 * 0.01; 3], 1.0)[0];
            assert!(v >= last);
            last = v;
        }
        assert_eq!(tone_map([f32::MAX; 3], 1.0), [255; 3]);
    }
}
