//! `lux bench accuracy`: error against a cached high-sample reference versus wall time, for estimators, samplers, bin widths and pulse widths.
//!
//! Every run renders the whole frame in this process with
//! [`render_unit`] and is compared with a reference of the same scene and
//! time window, rendered once with NEE, the independent sampler, a seed of
//! its own and many more samples, and cached on disk under a key that hashes
//! everything that shapes it. Errors (all over pixels × bins × RGB, or over
//! pixels × RGB for the steady image):
//!
//! - volume relative RMSE: √Σ(x − r)² / √Σr² over the transient volume;
//! - steady relative RMSE: the same for the sum over bins;
//! - first arrival: the time at which the frame's energy curve (all pixels,
//!   R + G + B, per bin) first reaches 1 % of its peak, linearly interpolated
//!   between bin centres; the error is |t(x) − t(r)| in picoseconds.
//!
//! The reference has noise of its own. It is rendered as two halves, whose
//! difference gives an unbiased estimate of Σ(r − E r)² (¼ Σ(r₁ − r₂)²); the
//! `_corrected` columns subtract it from Σ(x − r)² (the run and the reference
//! are independent, so their squared errors add).

use crate::store::{StoreError, atomic_write};
use lux_common::estimator::Estimator;
use lux_common::histogram::TileHistogram;
use lux_common::job::{JobError, JobSpec, SampleRange, TileRect, Unit, ValidJob};
use lux_common::material::{Material, reflect};
use lux_common::ray::Ray;
use lux_common::render::{RenderError, render_unit};
use lux_common::sampler::Sampler;
use lux_common::scene::{Scene, gilded_room_spec};
use lux_common::settings::RenderSettingsSpec;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bump when the reference file layout or what a reference means changes.
const CACHE_FORMAT: u32 = 1;

/// What went wrong in a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{0}")]
    Options(String),
    #[error("invalid render settings: {0}")]
    Job(#[from] JobError),
    #[error("rendering: {0}")]
    Render(#[from] RenderError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cached reference {path} is unusable ({reason}); delete it to render it again")]
    BadCache { path: PathBuf, reason: String },
}

/// Which sweeps to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sweep {
    /// Samples per pixel (powers of 2) for each estimator and sampler.
    Spp,
    /// Time-bin width over the same time span, at a fixed spp.
    Dt,
    /// Pulse σ, at a fixed spp.
    Sigma,
}

impl Sweep {
    pub fn name(self) -> &'static str {
        match self {
            Sweep::Spp => "spp",
            Sweep::Dt => "dt",
            Sweep::Sigma => "sigma",
        }
    }
}

/// The benchmark's knobs. [`AccuracyOptions::default`] is `lux bench accuracy` with no flags.
#[derive(Debug, Clone)]
pub struct AccuracyOptions {
    pub width: u32,
    pub height: u32,
    /// The spp sweep runs 1, 2, 4, … up to this (a power of 2).
    pub max_spp: u64,
    /// Samples per pixel of the spp sweep's reference.
    pub reference_spp: u64,
    pub estimators: Vec<Estimator>,
    pub samplers: Vec<Sampler>,
    pub sweeps: Vec<Sweep>,
    /// Bin widths of the dt sweep, ps; each covers the base window's span.
    pub dt_ps: Vec<f64>,
    /// Pulse σ of the σ sweep, ps (0: a delta pulse).
    pub sigma_ps: Vec<f64>,
    /// Samples per pixel of every dt and σ run (a fixed budget).
    pub budget_spp: u64,
    /// Samples per pixel of each dt and σ reference.
    pub sweep_reference_spp: u64,
    /// Estimator of the dt and σ sweeps.
    pub sweep_estimator: Estimator,
    /// Seed of the runs; references use `reference_seed`.
    pub seed: u64,
    pub reference_seed: u64,
    /// Where references are cached.
    pub cache: PathBuf,
    /// Where the CSV (and the plot) go.
    pub out: PathBuf,
    /// Every run is timed this many times, round-robin over all runs; its
    /// wall time is the fastest.
    pub rounds: u32,
    /// The base settings (bins, dt, t0, σ, pulse, depth); size, spp, seed,
    /// estimator and sampler are set per run.
    pub base: RenderSettingsSpec,
}

impl Default for AccuracyOptions {
    fn default() -> Self {
        AccuracyOptions {
            width: 64,
            height: 48,
            max_spp: 1024,
            reference_spp: 16384,
            estimators: vec![Estimator::Brute, Estimator::Nee],
            samplers: vec![Sampler::Independent, Sampler::Sobol],
            sweeps: vec![Sweep::Spp, Sweep::Dt, Sweep::Sigma],
            dt_ps: vec![10.0, 20.0, 40.0, 80.0, 160.0],
            sigma_ps: vec![0.0, 12.5, 25.0, 50.0, 100.0],
            budget_spp: 64,
            sweep_reference_spp: 4096,
            sweep_estimator: Estimator::Nee,
            seed: 1,
            reference_seed: 0x5eed_0000_7e7e,
            cache: PathBuf::from("target/bench-accuracy/cache"),
            out: PathBuf::from("target/bench-accuracy"),
            rounds: 3,
            base: RenderSettingsSpec::default(),
        }
    }
}

/// One benchmark run: one CSV row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    pub sweep: &'static str,
    pub estimator: &'static str,
    pub sampler: &'static str,
    pub spp: u64,
    pub bins: u32,
    pub dt_ps: f64,
    pub sigma_ps: f64,
    /// Fastest round of the render, seconds.
    pub wall_s: f64,
    /// Process CPU time of that round (all threads), when /proc says.
    pub cpu_s: Option<f64>,
    /// Rounds timed.
    pub repeats: u32,
    pub paths_per_s: f64,
    pub volume_rel_rmse: f64,
    pub volume_rel_rmse_corrected: f64,
    pub steady_rel_rmse: f64,
    pub steady_rel_rmse_corrected: f64,
    /// Volume relative RMSE over the pixels that do not see an emitter,
    /// directly or in metal ([`emitter_pixels`]): a diagnostic, since those
    /// pixels dominate Σr² and NEE cannot help on them.
    pub volume_rel_rmse_no_emitter: f64,
    /// Frame first-arrival time (1 % of the energy curve's peak), ps.
    pub first_arrival_ps: Option<f64>,
    pub reference_first_arrival_ps: Option<f64>,
    pub first_arrival_error_ps: Option<f64>,
    /// The reference's own relative RMSE (volume), estimated from its two halves.
    pub reference_volume_rel_noise: f64,
    /// Bytes of the f64 histogram of the whole frame (W × H × bins × 3 × 8).
    pub histogram_bytes: u64,
    pub reference_key: String,
    pub reference_spp: u64,
}

/// The CSV header, in [`RunRecord`] field order.
pub const CSV_COLUMNS: [&str; 23] = [
    "sweep",
    "estimator",
    "sampler",
    "spp",
    "bins",
    "dt_ps",
    "sigma_ps",
    "wall_s",
    "cpu_s",
    "repeats",
    "paths_per_s",
    "volume_rel_rmse",
    "volume_rel_rmse_corrected",
    "steady_rel_rmse",
    "steady_rel_rmse_corrected",
    "volume_rel_rmse_no_emitter",
    "first_arrival_ps",
    "reference_first_arrival_ps",
    "first_arrival_error_ps",
    "reference_volume_rel_noise",
    "histogram_bytes",
    "reference_key",
    "reference_spp",
];

/// The ratio of two configurations' errors at one time, read off their
/// error-versus-time curves (piecewise linear in log–log).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EqualTimeRatio {
    /// Seconds of the comparison's clock.
    pub time_s: f64,
    pub numerator_rel_rmse: f64,
    pub denominator_rel_rmse: f64,
    /// numerator / denominator.
    pub ratio: f64,
}

/// One curve of the spp sweep: an estimator with a sampler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Config {
    pub estimator: &'static str,
    pub sampler: &'static str,
}

/// Which time an equal-time comparison reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Wall time of the render (the target's clock).
    Wall,
    /// Process CPU time of the render: less sensitive to other load on the machine.
    Cpu,
}

impl Clock {
    fn of(self, r: &RunRecord) -> Option<f64> {
        match self {
            Clock::Wall => Some(r.wall_s),
            Clock::Cpu => r.cpu_s,
        }
    }
}

/// Which error an equal-time comparison reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Volume relative RMSE against the reference, as measured (the target's metric).
    Volume,
    /// The same with the reference's own noise subtracted.
    VolumeCorrected,
    /// Volume relative RMSE over the pixels that do not see an emitter.
    VolumeNoEmitter,
}

impl Metric {
    pub const ALL: [Metric; 3] = [Metric::Volume, Metric::VolumeCorrected, Metric::VolumeNoEmitter];

    fn of(self, r: &RunRecord) -> f64 {
        match self {
            Metric::Volume => r.volume_rel_rmse,
            Metric::VolumeCorrected => r.volume_rel_rmse_corrected,
            Metric::VolumeNoEmitter => r.volume_rel_rmse_no_emitter,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Metric::Volume => "volume rel. RMSE",
            Metric::VolumeCorrected => "volume rel. RMSE, reference noise subtracted",
            Metric::VolumeNoEmitter => {
                "volume rel. RMSE without the pixels that see the emitter (directly or in metal)"
            }
        }
    }
}

/// Two spp-sweep curves at equal time: how many times larger the
/// numerator's error is (brute over NEE for the target; independent over
/// Sobol for the sampler verdict).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub numerator: Config,
    pub denominator: Config,
    pub metric: Metric,
    pub clock: Clock,
    pub points: Vec<EqualTimeRatio>,
    pub min_ratio: f64,
    pub median_ratio: f64,
}

/// Everything one `lux bench accuracy` measured.
#[derive(Debug, Clone)]
pub struct AccuracyReport {
    pub options_summary: String,
    pub runs: Vec<RunRecord>,
    pub references: Vec<ReferenceInfo>,
    pub comparisons: Vec<Comparison>,
    pub csv: PathBuf,
}

/// The NEE/brute target of issue 5: at equal wall time NEE's volume RMSE is at least this many times lower.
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

impl AccuracyOptions {
    fn check(&self) -> Result<(), BenchError> {
        let bad = |m: String| Err(BenchError::Options(m));
        if self.width == 0 || self.height == 0 {
            return bad(format!("--width and --height must be ≥ 1, got {}×{}", self.width, self.height));
        }
        if !self.max_spp.is_power_of_two() {
            return bad(format!("--max-spp must be a power of 2, got {}", self.max_spp));
        }
        if self.sweeps.contains(&Sweep::Spp) && self.reference_spp < 4 * self.max_spp {
            return bad(format!(
                "--reference-spp ({}) must be at least 4 × --max-spp ({}), or the reference's own noise dominates",
                self.reference_spp, self.max_spp
            ));
        }
        let sweeps_dt_sigma = self.sweeps.contains(&Sweep::Dt) || self.sweeps.contains(&Sweep::Sigma);
        if sweeps_dt_sigma && (self.budget_spp == 0 || self.sweep_reference_spp < 4 * self.budget_spp) {
            return bad(format!(
                "--sweep-reference-spp ({}) must be at least 4 × --budget-spp ({}, ≥ 1)",
                self.sweep_reference_spp, self.budget_spp
            ));
        }
        if self.estimators.is_empty() || self.samplers.is_empty() {
            return bad("--estimators and --samplers need at least one value each".into());
        }
        if self.sweeps.contains(&Sweep::Dt) {
            let span = self.base.dt_ps * self.base.bins as f64;
            for &dt in &self.dt_ps {
                let bins = span / dt;
                if !(dt > 0.0 && (bins - bins.round()).abs() < 1e-9 * bins.max(1.0) && bins.round() >= 1.0) {
                    return bad(format!(
                        "--dt-ps {dt}: must divide the window ({} bins × {} ps = {span} ps) into whole bins",
                        self.base.bins, self.base.dt_ps
                    ));
                }
            }
        }
        if self.sweeps.contains(&Sweep::Sigma) && self.sigma_ps.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
            return bad(format!("--sigma-ps values must be ≥ 0, got {:?}", self.sigma_ps));
        }
        if self.rounds == 0 {
            return bad("--rounds must be ≥ 1".into());
        }
        Ok(())
    }

    /// Settings of one run (or reference) from the base.
    fn settings(&self, spp: u64, seed: u64, estimator: Estimator, sampler: Sampler) -> RenderSettingsSpec {
        RenderSettingsSpec {
            width: self.width,
            height: self.height,
            spp,
            seed,
            estimator,
            sampler,
            auto_window: false,
            ..self.base.clone()
        }
    }
}

/// The cache key of a reference: a hash of the scene, its settings and the format.
fn reference_key(job: &JobSpec) -> String {
    let canonical = serde_json::to_vec(&(CACHE_FORMAT, job)).expect("a job spec always serialises");
    Sha256::digest(&canonical).iter().take(8).map(|b| format!("{b:02x}")).collect()
}

fn full_frame_unit(job: &ValidJob, samples: SampleRange) -> Unit {
    let s = &job.settings;
    Unit { index: 0, tile: TileRect { x0: 0, y0: 0, width: s.width(), height: s.height() }, samples }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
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
    atomic_write(&data_path, &bytes)?;
    let info = ReferenceInfo {
        key: key.clone(),
        format: CACHE_FORMAT,
        settings: settings.clone(),
        render_s,
        volume_noise_sq,
        steady_noise_sq,
        len,
    };
    atomic_write(&meta_path, &serde_json::to_vec_pretty(&info).expect("reference info serialises"))?;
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
fn steady_of(volume: &[f64], bins: usize) -> Vec<f64> {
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
fn energy_curve(volume: &[f64], bins: usize) -> Vec<f64> {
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
struct Errors {
    volume_rel_rmse: f64,
    volume_rel_rmse_corrected: f64,
    steady_rel_rmse: f64,
    steady_rel_rmse_corrected: f64,
    volume_rel_rmse_no_emitter: f64,
    first_arrival_ps: Option<f64>,
}

fn errors(hist: &TileHistogram, spp: u64, reference: &Reference, settings: &RenderSettingsSpec) -> Errors {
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

/// Process CPU time (user + system, all threads) from /proc, seconds.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces) start at field 3.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    // Linux reports clock ticks of USER_HZ, which is 100 on every mainstream configuration.
    Some((utime + stime) / 100.0)
}

/// One timed render of `settings` (full frame, all samples): the sums, wall seconds and CPU seconds.
fn timed_render(settings: &RenderSettingsSpec) -> Result<(TileHistogram, f64, Option<f64>), BenchError> {
    let job = JobSpec { scene: gilded_room_spec(), settings: settings.clone(), tile: 64, batch_spp: None };
    let valid = job.validate()?;
    let unit = full_frame_unit(&valid, SampleRange { start: 0, count: settings.spp });
    let cpu_before = process_cpu_s();
    let started = Instant::now();
    let hist = render_unit(&valid.scene, &valid.settings, &unit)?;
    let wall = started.elapsed().as_secs_f64();
    let cpu = cpu_before.zip(process_cpu_s()).map(|(a, b)| b - a);
    Ok((hist, wall, cpu))
}

/// Runs every configuration once per round, round-robin, so that load from
/// other processes spreads over all of them; each keeps its fastest round.
/// Errors do not change between rounds (rendering is deterministic).
fn run_rounds(
    configs: &[(Sweep, RenderSettingsSpec, usize)],
    references: &[Reference],
    rounds: u32,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<RunRecord>, BenchError> {
    let mut best: Vec<Option<RunRecord>> = vec![None; configs.len()];
    for round in 1..=rounds {
        for ((sweep, settings, reference), slot) in configs.iter().zip(best.iter_mut()) {
            let (hist, wall_s, cpu_s) = timed_render(settings)?;
            match slot {
                Some(run) => {
                    run.repeats = round;
                    if wall_s < run.wall_s {
                        run.wall_s = wall_s;
                        run.cpu_s = cpu_s;
                        run.paths_per_s = paths(settings) / wall_s;
                    }
                }
                None => *slot = Some(record(*sweep, settings, &hist, wall_s, cpu_s, &references[*reference])),
            }
        }
        log(&format!("  round {round} of {rounds}: {} runs", configs.len()));
    }
    let runs: Vec<RunRecord> = best.into_iter().flatten().collect();
    for r in &runs {
        log(&format!(
            "  {:<5} {:<5} {:<11} spp {:>5} dt {:>5} ps σ {:>5} ps: {:>8.3} s, volume rel. RMSE {:.4}",
            r.sweep, r.estimator, r.sampler, r.spp, r.dt_ps, r.sigma_ps, r.wall_s, r.volume_rel_rmse
        ));
    }
    Ok(runs)
}

fn paths(settings: &RenderSettingsSpec) -> f64 {
    settings.width as f64 * settings.height as f64 * settings.spp as f64
}

fn record(
    sweep: Sweep,
    settings: &RenderSettingsSpec,
    hist: &TileHistogram,
    wall_s: f64,
    cpu_s: Option<f64>,
    reference: &Reference,
) -> RunRecord {
    let e = errors(hist, settings.spp, reference, settings);
    RunRecord {
        sweep: sweep.name(),
        estimator: estimator_name(settings.estimator),
        sampler: settings.sampler.name(),
        spp: settings.spp,
        bins: settings.bins,
        dt_ps: settings.dt_ps,
        sigma_ps: settings.sigma_ps,
        wall_s,
        cpu_s,
        repeats: 1,
        paths_per_s: paths(settings) / wall_s,
        volume_rel_rmse: e.volume_rel_rmse,
        volume_rel_rmse_corrected: e.volume_rel_rmse_corrected,
        steady_rel_rmse: e.steady_rel_rmse,
        steady_rel_rmse_corrected: e.steady_rel_rmse_corrected,
        volume_rel_rmse_no_emitter: e.volume_rel_rmse_no_emitter,
        first_arrival_ps: e.first_arrival_ps,
        reference_first_arrival_ps: reference.first_arrival_ps,
        first_arrival_error_ps: e.first_arrival_ps.zip(reference.first_arrival_ps).map(|(a, b)| (a - b).abs()),
        reference_volume_rel_noise: reference.volume_rel_noise(),
        histogram_bytes: settings.width as u64 * settings.height as u64 * settings.bins as u64 * 3 * 8,
        reference_key: reference.info.key.clone(),
        reference_spp: reference.info.settings.spp,
    }
}

pub fn estimator_name(e: Estimator) -> &'static str {
    match e {
        Estimator::Brute => "brute",
        Estimator::Nee => "nee",
    }
}

/// Runs the sweeps in `options`, writes `accuracy.csv` into `options.out`,
/// and returns what was measured. `log` receives progress lines.
pub fn run_accuracy(options: &AccuracyOptions, log: &mut dyn FnMut(&str)) -> Result<AccuracyReport, BenchError> {
    options.check()?;
    let mut references: Vec<Reference> = Vec::new();
    let mut configs: Vec<(Sweep, RenderSettingsSpec, usize)> = Vec::new();
    if options.sweeps.contains(&Sweep::Spp) {
        let reference_settings =
            options.settings(options.reference_spp, options.reference_seed, Estimator::Nee, Sampler::Independent);
        let r = reference(&reference_settings, &options.cache, log)?;
        log(&format!(
            "  its own relative noise (volume): {:.4}; {} of {} pixels see the emitter (directly or in metal)",
            r.volume_rel_noise(),
            r.sees_emitter.iter().filter(|s| **s).count(),
            r.sees_emitter.len()
        ));
        references.push(r);
        for &sampler in &options.samplers {
            for &estimator in &options.estimators {
                let mut spp = 1;
                while spp <= options.max_spp {
                    configs.push((Sweep::Spp, options.settings(spp, options.seed, estimator, sampler), 0));
                    spp *= 2;
                }
            }
        }
    }
    let mut budget_bases = Vec::new();
    if options.sweeps.contains(&Sweep::Dt) {
        let span = options.base.dt_ps * options.base.bins as f64;
        for &dt_ps in &options.dt_ps {
            let bins = (span / dt_ps).round() as u32;
            budget_bases.push((Sweep::Dt, RenderSettingsSpec { dt_ps, bins, ..options.base.clone() }));
        }
    }
    if options.sweeps.contains(&Sweep::Sigma) {
        for &sigma_ps in &options.sigma_ps {
            budget_bases.push((Sweep::Sigma, RenderSettingsSpec { sigma_ps, ..options.base.clone() }));
        }
    }
    for (sweep, base) in budget_bases {
        let with_base = AccuracyOptions { base, ..options.clone() };
        let reference_settings = with_base.settings(
            options.sweep_reference_spp,
            options.reference_seed,
            options.sweep_estimator,
            Sampler::Independent,
        );
        references.push(reference(&reference_settings, &options.cache, log)?);
        for &sampler in &options.samplers {
            let settings = with_base.settings(options.budget_spp, options.seed, options.sweep_estimator, sampler);
            configs.push((sweep, settings, references.len() - 1));
        }
    }
    let runs = run_rounds(&configs, &references, options.rounds, log)?;
    let references: Vec<ReferenceInfo> = references.into_iter().map(|r| r.info).collect();
    let mut comparisons = Vec::new();
    for &sampler in &options.samplers {
        let choices = Metric::ALL.map(|m| (m, Clock::Wall)).into_iter().chain([(Metric::Volume, Clock::Cpu)]);
        let brute = Config { estimator: "brute", sampler: sampler.name() };
        let nee = Config { estimator: "nee", sampler: sampler.name() };
        for (metric, clock) in choices {
            comparisons.extend(compare(&runs, brute, nee, metric, clock));
        }
    }
    for &estimator in &options.estimators {
        let estimator = estimator_name(estimator);
        let independent = Config { estimator, sampler: Sampler::Independent.name() };
        let sobol = Config { estimator, sampler: Sampler::Sobol.name() };
        for clock in [Clock::Wall, Clock::Cpu] {
            comparisons.extend(compare(&runs, independent, sobol, Metric::Volume, clock));
        }
    }
    std::fs::create_dir_all(&options.out).map_err(io_err(&options.out))?;
    let csv = options.out.join("accuracy.csv");
    atomic_write(&csv, to_csv(&runs).as_bytes())?;
    Ok(AccuracyReport {
        options_summary: format!(
            "default scene, {}×{}, {} bins of {} ps, σ {} ps; spp reference {} spp, dt/σ references {} spp ({}), seed {} (references {})",
            options.width,
            options.height,
            options.base.bins,
            options.base.dt_ps,
            options.base.sigma_ps,
            options.reference_spp,
            options.sweep_reference_spp,
            estimator_name(options.sweep_estimator),
            options.seed,
            options.reference_seed
        ),
        runs,
        references,
        comparisons,
        csv,
    })
}

fn to_csv(runs: &[RunRecord]) -> String {
    let mut out = CSV_COLUMNS.join(",");
    out.push('\n');
    let opt = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for r in runs {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.sweep,
            r.estimator,
            r.sampler,
            r.spp,
            r.bins,
            r.dt_ps,
            r.sigma_ps,
            r.wall_s,
            opt(r.cpu_s),
            r.repeats,
            r.paths_per_s,
            r.volume_rel_rmse,
            r.volume_rel_rmse_corrected,
            r.steady_rel_rmse,
            r.steady_rel_rmse_corrected,
            r.volume_rel_rmse_no_emitter,
            opt(r.first_arrival_ps),
            opt(r.reference_first_arrival_ps),
            opt(r.first_arrival_error_ps),
            r.reference_volume_rel_noise,
            r.histogram_bytes,
            r.reference_key,
            r.reference_spp
        );
    }
    out
}

/// A log-log error-versus-time curve, sorted by time.
fn curve(runs: &[RunRecord], config: Config, metric: Metric, clock: Clock) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.sweep == "spp" && r.estimator == config.estimator && r.sampler == config.sampler)
        .filter_map(|r| Some((clock.of(r)?, metric.of(r))))
        .filter(|(t, e)| *t > 0.0 && *e > 0.0)
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
}

/// Piecewise-linear interpolation in log–log at time `t` (inside the curve's range).
fn interpolate(curve: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = curve.windows(2).position(|w| w[0].0 <= t && t <= w[1].0)?;
    let ((t0, e0), (t1, e1)) = (curve[i], curve[i + 1]);
    if t1 == t0 {
        return Some(e0);
    }
    let f = (t.ln() - t0.ln()) / (t1.ln() - t0.ln());
    Some((e0.ln() + f * (e1.ln() - e0.ln())).exp())
}

/// Two curves' errors at 6 log-spaced times inside both curves' ranges,
/// and their ratio; `None` unless both were swept.
pub fn compare(
    runs: &[RunRecord],
    numerator: Config,
    denominator: Config,
    metric: Metric,
    clock: Clock,
) -> Option<Comparison> {
    let brute = curve(runs, numerator, metric, clock);
    let nee = curve(runs, denominator, metric, clock);
    if brute.len() < 2 || nee.len() < 2 {
        return None;
    }
    let lo = brute[0].0.max(nee[0].0);
    let hi = brute[brute.len() - 1].0.min(nee[nee.len() - 1].0);
    if !(hi > lo) {
        return None;
    }
    let steps = 6;
    let points: Vec<EqualTimeRatio> = (0..steps)
        .filter_map(|i| {
            let t = (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (steps - 1) as f64).exp().clamp(lo, hi);
            let (b, n) = (interpolate(&brute, t)?, interpolate(&nee, t)?);
            Some(EqualTimeRatio { time_s: t, numerator_rel_rmse: b, denominator_rel_rmse: n, ratio: b / n })
        })
        .collect();
    if points.is_empty() {
        return None;
    }
    let mut ratios: Vec<f64> = points.iter().map(|p| p.ratio).collect();
    ratios.sort_by(f64::total_cmp);
    let median_ratio = if ratios.len() % 2 == 1 {
        ratios[ratios.len() / 2]
    } else {
        (ratios[ratios.len() / 2 - 1] * ratios[ratios.len() / 2]).sqrt()
    };
    Some(Comparison { numerator, denominator, metric, clock, min_ratio: ratios[0], median_ratio, points })
}

/// The report as markdown: the spp sweep, the dt and σ sweeps, the equal-time ratios.
pub fn markdown(report: &AccuracyReport) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "Lux bench accuracy: {}\n", report.options_summary);
    let opt = |v: Option<f64>, digits: usize| v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "–".into());
    let spp: Vec<&RunRecord> = report.runs.iter().filter(|r| r.sweep == "spp").collect();
    if !spp.is_empty() {
        let _ = writeln!(
            md,
            "| estimator | sampler | spp | wall s | M paths/s | volume rel. RMSE | volume, no emitter pixels | steady rel. RMSE | first arrival error ps |"
        );
        let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---:|");
        for r in &spp {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.3} | {:.2} | {:.4} | {:.4} | {:.4} | {} |",
                r.estimator,
                r.sampler,
                r.spp,
                r.wall_s,
                r.paths_per_s / 1e6,
                r.volume_rel_rmse,
                r.volume_rel_rmse_no_emitter,
                r.steady_rel_rmse,
                opt(r.first_arrival_error_ps, 1)
            );
        }
        let _ = writeln!(md);
    }
    let budget: Vec<&RunRecord> = report.runs.iter().filter(|r| r.sweep != "spp").collect();
    if !budget.is_empty() {
        let _ = writeln!(
            md,
            "| sweep | sampler | dt ps | bins | σ ps | spp | wall s | histogram MiB | volume rel. RMSE | steady rel. RMSE | first arrival error ps |"
        );
        let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in &budget {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | {:.4} | {:.4} | {} |",
                r.sweep,
                r.sampler,
                r.dt_ps,
                r.bins,
                r.sigma_ps,
                r.spp,
                r.wall_s,
                r.histogram_bytes as f64 / (1 << 20) as f64,
                r.volume_rel_rmse,
                r.steady_rel_rmse,
                opt(r.first_arrival_error_ps, 1)
            );
        }
        let _ = writeln!(md);
    }
    for c in &report.comparisons {
        let is_target = c.numerator.estimator == "brute" && c.denominator.estimator == "nee";
        let verdict = match (is_target, c.min_ratio >= TARGET_RATIO) {
            (false, _) => String::new(),
            (true, true) => format!(" (≥ {TARGET_RATIO}×: met)"),
            (true, false) => format!(" (≥ {TARGET_RATIO}×: NOT met)"),
        };
        let _ = writeln!(
            md,
            "- {} {} / {} {}, {}, at equal {} time: {}; min {:.2}×, median {:.2}×{verdict}",
            c.numerator.estimator,
            c.numerator.sampler,
            c.denominator.estimator,
            c.denominator.sampler,
            c.metric.label(),
            match c.clock {
                Clock::Wall => "wall",
                Clock::Cpu => "CPU",
            },
            c.points.iter().map(|p| format!("{:.3} s: {:.2}×", p.time_s, p.ratio)).collect::<Vec<_>>().join(", "),
            c.min_ratio,
            c.median_ratio,
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("lux-bench-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn first_arrival_interpolates_between_bin_centres() {
        // Peak 100: the 1 % threshold (1.0) is crossed halfway from bin 2 (0.5) to bin 3 (1.5).
        let curve = [0.0, 0.0, 0.5, 1.5, 100.0, 3.0];
        let t = first_arrival_ps(&curve, 0.0, 40.0).expect("lit");
        assert!((t - (2.5 * 40.0 + 20.0)).abs() < 1e-9, "{t}");
        assert_eq!(first_arrival_ps(&[0.0; 4], 0.0, 40.0), None);
        assert_eq!(first_arrival_ps(&[5.0, 1.0], 100.0, 10.0), Some(105.0));
    }

    #[test]
    fn interpolation_is_linear_in_log_log() {
        let c = [(1.0, 1.0), (100.0, 0.01)];
        let e = interpolate(&c, 10.0).expect("inside");
        assert!((e - 0.1).abs() < 1e-12, "{e}");
        assert_eq!(interpolate(&c, 1000.0), None);
    }

    /// The whole bench on a tiny frame: the CSV has its columns and a row per
    /// run, the reference is cached and reused, and NEE's error falls from 1
    /// to 16 spp (by about 4× in expectation; the check asks for 2×).
    #[test]
    fn tiny_bench_writes_csv_and_error_falls() {
        let dir = temp_dir("tiny");
        let options = AccuracyOptions {
            width: 8,
            height: 6,
            max_spp: 16,
            reference_spp: 1024,
            samplers: vec![Sampler::Independent],
            dt_ps: vec![40.0, 80.0],
            sigma_ps: vec![25.0],
            budget_spp: 4,
            sweep_reference_spp: 64,
            cache: dir.join("cache"),
            out: dir.clone(),
            rounds: 2,
            ..AccuracyOptions::default()
        };
        let mut lines = Vec::new();
        let report = run_accuracy(&options, &mut |l| lines.push(l.to_string())).expect("bench");
        let text = std::fs::read_to_string(&report.csv).expect("csv");
        let mut rows = text.lines();
        assert_eq!(rows.next().expect("header"), CSV_COLUMNS.join(","));
        let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
        // 2 estimators × 5 spp + 2 dt + 1 σ.
        assert_eq!(rows.len(), 13);
        assert!(rows.iter().all(|r| r.len() == CSV_COLUMNS.len()));
        let col = |name: &str| CSV_COLUMNS.iter().position(|c| *c == name).expect("column");
        let nee_err = |spp: &str| -> f64 {
            let row = rows
                .iter()
                .find(|r| r[col("sweep")] == "spp" && r[col("estimator")] == "nee" && r[col("spp")] == spp)
                .expect("row");
            row[col("volume_rel_rmse")].parse().expect("number")
        };
        assert!(nee_err("16") < nee_err("1") / 2.0, "1 spp {} vs 16 spp {}", nee_err("1"), nee_err("16"));
        let dt80 = rows.iter().find(|r| r[col("sweep")] == "dt" && r[col("dt_ps")] == "80").expect("dt row");
        assert_eq!(dt80[col("bins")], "100");
        assert_eq!(dt80[col("histogram_bytes")], (8 * 6 * 100 * 3 * 8).to_string());
        assert!(
            report
                .comparisons
                .iter()
                .any(|c| c.metric == Metric::Volume && c.clock == Clock::Wall && !c.points.is_empty())
        );
        let md = markdown(&report);
        assert!(md.contains("| nee | independent | 16 |"));
        let header = md.lines().find(|l| l.starts_with("| estimator")).expect("table");
        let row = md.lines().find(|l| l.starts_with("| nee | independent | 16 |")).expect("row");
        assert_eq!(header.matches('|').count(), row.matches('|').count(), "{header}\n{row}");

        // A second run reuses every reference and gets the same errors.
        let mut again = Vec::new();
        let second = run_accuracy(&options, &mut |l| again.push(l.to_string())).expect("bench");
        assert!(again.iter().filter(|l| l.starts_with("reference")).all(|l| l.contains("cached")), "{again:?}");
        for (a, b) in report.runs.iter().zip(&second.runs) {
            assert_eq!(a.volume_rel_rmse, b.volume_rel_rmse);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_options_are_named() {
        let check = |o: AccuracyOptions| o.check().expect_err("bad").to_string();
        assert!(check(AccuracyOptions { max_spp: 100, ..Default::default() }).contains("--max-spp"));
        assert!(check(AccuracyOptions { reference_spp: 1024, ..Default::default() }).contains("--reference-spp"));
        assert!(check(AccuracyOptions { dt_ps: vec![33.0], ..Default::default() }).contains("--dt-ps 33"));
        assert!(check(AccuracyOptions { samplers: vec![], ..Default::default() }).contains("--samplers"));
    }

    /// Different settings never share a reference.
    #[test]
    fn reference_keys_follow_settings() {
        let job = |f: &dyn Fn(&mut RenderSettingsSpec)| {
            let mut s = RenderSettingsSpec::default();
            f(&mut s);
            reference_key(&JobSpec { settings: s, ..JobSpec::default() })
        };
        let base = job(&|_| {});
        assert_eq!(base, job(&|_| {}));
        assert_ne!(base, job(&|s| s.dt_ps = 20.0));
        assert_ne!(base, job(&|s| s.sigma_ps = 25.0));
        assert_ne!(base, job(&|s| s.spp = 512));
        assert_ne!(base, job(&|s| s.seed = 9));
        assert_ne!(base, job(&|s| s.width = 65));
    }
}
