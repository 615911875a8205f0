//! The high-sample references runs are compared with, rendered once and cached on disk by a hash of what shapes them.

use crate::*;

use lux_common::job::{JobSpec, SampleRange, TileRect, Unit, ValidJob};
use lux_common::render::render_unit;
use lux_common::scene::{Scene, gilded_room_spec};
use lux_common::settings::RenderSettingsSpec;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;
use std::time::Instant;

/// The NEE/brute target the benchmark reports against: at equal wall time NEE's volume RMSE is at least this many times lower.
pub const TARGET_RATIO: f64 = 4.0;

/// What a cached reference was made with and what it measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceInfo {
    pub key: String,
    pub format: u32,
    pub settings: RenderSettingsSpec,
    pub render_s: f64,
    /// ¼ Σ(r₁ − r₂)² over the volume: the reference's own squared error, estimated.
    pub volume_noise_sq: f64,
    pub steady_noise_sq: f64,
    /// Values in the volume file (W × H × bins × 3).
    pub len: usize,
}

/// A reference volume (per-sample means, f64) with its metadata.
#[derive(Debug, Clone)]
pub struct Reference {
    pub info: ReferenceInfo,
    pub volume: Vec<f64>,
    pub steady: Vec<f64>,
    pub volume_sq: f64,
    pub steady_sq: f64,
    pub first_arrival_ps: Option<f64>,
    /// Per pixel: whether it sees an emitter directly ([`emitter_pixels`]).
    pub sees_emitter: Vec<bool>,
    /// Σr² over the pixels that do not.
    pub volume_sq_no_emitter: f64,
}

/// The cache key of a reference: a hash of the scene, its settings and the format.
pub(crate) fn reference_key(job: &JobSpec) -> String {
    let canonical = serde_json::to_vec(&(CACHE_FORMAT, job)).expect("a job spec always serialises");
    Sha256::digest(&canonical).iter().take(8).map(|b| format!("{b:02x}")).collect()
}

pub(crate) fn full_frame_unit(job: &ValidJob, samples: SampleRange) -> Unit {
    let s = &job.settings;
    Unit { index: 0, tile: TileRect { x0: 0, y0: 0, width: s.width(), height: s.height() }, samples }
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io { path: path.to_path_buf(), source }
}

/// Loads the reference for `settings` from `cache`, or renders (two halves) and stores it.
pub fn reference(
    settings: &RenderSettingsSpec,
    cache: &Path,
    log: &mut dyn FnMut(&str),
) -> Result<Reference, BenchError> {
    let job = JobSpec { scene: gilded_room_spec(), settings: settings.clone(), tile: 64, batch_spp: None };
    let valid = job.validate()?;
    let key = reference_key(&job);
    let meta_path = cache.join(format!("reference-{key}.json"));
    let data_path = cache.join(format!("reference-{key}.f32"));
    let len = settings.width as usize * settings.height as usize * settings.bins as usize * 3;
    if meta_path.exists() && data_path.exists() {
        let bad = |reason: String| BenchError::BadCache { path: meta_path.clone(), reason };
        let info: ReferenceInfo = serde_json::from_slice(&std::fs::read(&meta_path).map_err(io_err(&meta_path))?)
            .map_err(|e| bad(e.to_string()))?;
        if info.format != CACHE_FORMAT || info.settings != *settings || info.len != len {
            return Err(bad("its metadata does not match the settings".into()));
        }
        let bytes = std::fs::read(&data_path).map_err(io_err(&data_path))?;
        if bytes.len() != len * 4 {
            return Err(bad(format!("{} bytes of data, expected {}", bytes.len(), len * 4)));
        }
        let volume =
            bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64).collect::<Vec<_>>();
        log(&format!("reference {key}: cached ({} spp, {:.1} s when rendered)", settings.spp, info.render_s));
        return Ok(Reference::new(info, volume, settings));
    }
    log(&format!(
        "reference {key}: rendering {}×{} at {} spp, {} bins of {} ps, σ {} ps …",
        settings.width, settings.height, settings.spp, settings.bins, settings.dt_ps, settings.sigma_ps
    ));
    let started = Instant::now();
    let half = settings.spp / 2;
    let first =
        render_unit(&valid.scene, &valid.settings, &full_frame_unit(&valid, SampleRange { start: 0, count: half }))?;
    let second = render_unit(
        &valid.scene,
        &valid.settings,
        &full_frame_unit(&valid, SampleRange { start: half, count: settings.spp - half }),
    )?;
    let render_s = started.elapsed().as_secs_f64();
    let (n1, n2, n) = (half as f64, (settings.spp - half) as f64, settings.spp as f64);
    let mut volume = Vec::with_capacity(len);
    let mut volume_noise_sq = 0.0;
    for (a, b) in first.data().iter().zip(second.data()) {
        volume.push((a + b) / n);
        volume_noise_sq += (a / n1 - b / n2).powi(2) / 4.0;
    }
    let (s1, s2) = (first.sum_over_bins(), second.sum_over_bins());
    let steady_noise_sq =
        s1.iter().zip(&s2).flat_map(|(a, b)| (0..3).map(move |c| (a[c] / n1 - b[c] / n2).powi(2) / 4.0)).sum::<f64>();
    // The data as f32 (relative precision 6e-8, far below the noise), then the metadata naming it.
    std::fs::create_dir_all(cache).map_err(io_err(cache))?;
    let volume: Vec<f64> = volume.into_iter().map(|v| v as f32 as f64).collect();
    let bytes: Vec<u8> = volume.iter().flat_map(|v| (*v as f32).to_le_bytes()).collect();
    write_atomically(&data_path, &bytes)?;
    let info = ReferenceInfo {
        key: key.clone(),
        format: CACHE_FORMAT,
        settings: settings.clone(),
        render_s,
        volume_noise_sq,
        steady_noise_sq,
        len,
    };
    write_atomically(&meta_path, &serde_json::to_vec_pretty(&info).expect("reference info serialises"))?;
    log(&format!("reference {key}: rendered in {render_s:.1} s"));
    Ok(Reference::new(info, volume, settings))
}

impl Reference {
    fn new(info: ReferenceInfo, volume: Vec<f64>, settings: &RenderSettingsSpec) -> Reference {
        let bins = settings.bins as usize;
        let steady = steady_of(&volume, bins);
        let volume_sq = volume.iter().map(|v| v * v).sum();
        let steady_sq = steady.iter().map(|v| v * v).sum();
        let first_arrival_ps = first_arrival_ps(&energy_curve(&volume, bins), settings.t0_ps, settings.dt_ps);
        let sees_emitter = emitter_pixels(&Scene::gilded_room(), settings.width, settings.height);
        let volume_sq_no_emitter = volume
            .chunks_exact(bins * 3)
            .zip(&sees_emitter)
            .filter(|(_, seen)| !**seen)
            .flat_map(|(px, _)| px.iter().map(|v| v * v))
            .sum();
        Reference { info, volume, steady, volume_sq, steady_sq, first_arrival_ps, sees_emitter, volume_sq_no_emitter }
    }

    /// The reference's own relative RMSE over the volume (estimated).
    pub fn volume_rel_noise(&self) -> f64 {
        (self.info.volume_noise_sq / self.volume_sq).sqrt()
    }
}
