//! What a run is measured by: relative RMSEs, first arrival, and which pixels see the emitter.

use crate::*;

use lux_common::histogram::TileHistogram;
use lux_common::material::{Material, reflect};
use lux_common::ray::Ray;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;

/// Pixels (row-major) from which a camera ray sees an emitter directly or
/// in a metal surface (followed as a perfect mirror, up to 3 reflections):
/// any of 8 × 8 sub-pixel rays does, or a 4-neighbour's does (a one-pixel
/// margin for slivers between the sub-pixel rays and for the metal's fuzz).
/// NEE cannot help on these pixels: their light arrives by a camera or
/// specular segment, which both estimators sample the same way.
pub fn emitter_pixels(scene: &Scene, width: u32, height: u32) -> Vec<bool> {
    let camera = scene.camera(width as f64 / height as f64);
    let (w, h) = (width as usize, height as usize);
    let sees_emitter = |mut ray: Ray| {
        for _ in 0..4 {
            let Some(hit) = scene.intersect(&ray, f64::INFINITY) else {
                return false;
            };
            match scene.objects()[hit.object as usize].material {
                Material::Emitter { .. } => return true,
                Material::Metal { .. } => {
                    let n = if hit.hit.normal.dot(ray.dir) < 0.0 { hit.hit.normal } else { -hit.hit.normal };
                    ray = Ray::spawn(hit.hit.point, n, reflect(-ray.dir, n));
                }
                _ => return false,
            }
        }
        false
    };
    let hits = |x: usize, y: usize| {
        (0..64).any(|i| {
            let (u, v) = ((i % 8) as f64 + 0.5, (i / 8) as f64 + 0.5);
            sees_emitter(camera.ray((x as f64 + u / 8.0) / w as f64, (y as f64 + v / 8.0) / h as f64))
        })
    };
    let direct: Vec<bool> = (0..w * h).map(|i| hits(i % w, i / w)).collect();
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            direct[i]
                || (x > 0 && direct[i - 1])
                || (x + 1 < w && direct[i + 1])
                || (y > 0 && direct[i - w])
                || (y + 1 < h && direct[i + w])
        })
        .collect()
}

/// Per-pixel RGB sums over bins of a pixel-major volume (pixel × bins × RGB).
pub(crate) fn steady_of(volume: &[f64], bins: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(volume.len() / bins.max(1));
    for px in volume.chunks_exact(bins * 3) {
        let mut s = [0.0; 3];
        for rgb in px.chunks_exact(3) {
            for c in 0..3 {
                s[c] += rgb[c];
            }
        }
        out.extend_from_slice(&s);
    }
    out
}

/// The frame's energy per bin: Σ over pixels of R + G + B.
pub(crate) fn energy_curve(volume: &[f64], bins: usize) -> Vec<f64> {
    let mut curve = vec![0.0; bins];
    for px in volume.chunks_exact(bins * 3) {
        for (k, rgb) in px.chunks_exact(3).enumerate() {
            curve[k] += rgb[0] + rgb[1] + rgb[2];
        }
    }
    curve
}

/// Fraction of the energy curve's peak that defines the first arrival.
pub const FIRST_ARRIVAL_FRACTION: f64 = 0.01;

/// The time (ps) at which `curve` first reaches 1 % of its peak, linearly
/// interpolated between the centres of the bin before and the bin that
/// crosses; `None` for an all-zero curve.
pub fn first_arrival_ps(curve: &[f64], t0_ps: f64, dt_ps: f64) -> Option<f64> {
    let peak = curve.iter().copied().fold(0.0, f64::max);
    if !(peak > 0.0) {
        return None;
    }
    let threshold = FIRST_ARRIVAL_FRACTION * peak;
    let k = curve.iter().position(|&e| e >= threshold)?;
    let centre = |j: usize| t0_ps + (j as f64 + 0.5) * dt_ps;
    if k == 0 {
        return Some(centre(0));
    }
    let (lo, hi) = (curve[k - 1], curve[k]);
    Some(centre(k - 1) + dt_ps * (threshold - lo) / (hi - lo))
}

/// Errors of one render (sums from [`render_unit`] over `spp` samples) against a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Errors {
    pub(crate) volume_rel_rmse: f64,
    pub(crate) volume_rel_rmse_corrected: f64,
    pub(crate) steady_rel_rmse: f64,
    pub(crate) steady_rel_rmse_corrected: f64,
    pub(crate) volume_rel_rmse_no_emitter: f64,
    pub(crate) first_arrival_ps: Option<f64>,
}

pub(crate) fn errors(hist: &TileHistogram, spp: u64, reference: &Reference, settings: &RenderSettingsSpec) -> Errors {
    let scale = 1.0 / spp as f64;
    let mean: Vec<f64> = hist.data().iter().map(|v| v * scale).collect();
    let volume_err: f64 = mean.iter().zip(&reference.volume).map(|(x, r)| (x - r).powi(2)).sum();
    let stride = settings.bins as usize * 3;
    let volume_err_no_emitter: f64 = mean
        .chunks_exact(stride)
        .zip(reference.volume.chunks_exact(stride))
        .zip(&reference.sees_emitter)
        .filter(|(_, seen)| !**seen)
        .flat_map(|((x, r), _)| x.iter().zip(r).map(|(x, r)| (x - r).powi(2)))
        .sum();
    let steady = steady_of(&mean, settings.bins as usize);
    let steady_err: f64 = steady.iter().zip(&reference.steady).map(|(x, r)| (x - r).powi(2)).sum();
    let rel = |err: f64, sq: f64| (err / sq).sqrt();
    Errors {
        volume_rel_rmse: rel(volume_err, reference.volume_sq),
        volume_rel_rmse_corrected: rel((volume_err - reference.info.volume_noise_sq).max(0.0), reference.volume_sq),
        steady_rel_rmse: rel(steady_err, reference.steady_sq),
        steady_rel_rmse_corrected: rel((steady_err - reference.info.steady_noise_sq).max(0.0), reference.steady_sq),
        volume_rel_rmse_no_emitter: rel(volume_err_no_emitter, reference.volume_sq_no_emitter),
        first_arrival_ps: first_arrival_ps(
            &energy_curve(&mean, settings.bins as usize),
            settings.t0_ps,
            settings.dt_ps,
        ),
    }
}
