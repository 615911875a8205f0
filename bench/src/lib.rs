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

mod measure;
mod reference;
mod report;
#[cfg(test)]
mod tests;

pub use measure::*;
pub use reference::*;
pub use report::*;

use lux_common::estimator::Estimator;
use lux_common::histogram::TileHistogram;
use lux_common::job::{JobError, JobSpec, SampleRange};
use lux_common::render::{RenderError, render_unit};
use lux_common::sampler::Sampler;
use lux_common::scene::gilded_room_spec;
use lux_common::settings::RenderSettingsSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Writes `bytes` to `path` through a temporary file and a rename, so an
/// interrupted run leaves no half-written cache file or CSV.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), BenchError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Bump when the reference file layout or what a reference means changes.
pub(crate) const CACHE_FORMAT: u32 = 1;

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

/// Process CPU time (user + system, all threads) from /proc, seconds.
pub(crate) fn process_cpu_s() -> Option<f64> {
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
pub(crate) fn timed_render(settings: &RenderSettingsSpec) -> Result<(TileHistogram, f64, Option<f64>), BenchError> {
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
pub(crate) fn run_rounds(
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

pub(crate) fn paths(settings: &RenderSettingsSpec) -> f64 {
    settings.width as f64 * settings.height as f64 * settings.spp as f64
}

pub(crate) fn record(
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
        Estimator::Connect => "connect",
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
        // Present only when the sweep ran `--estimators …,connect`.
        let connect = Config { estimator: "connect", sampler: sampler.name() };
        for metric in Metric::ALL {
            comparisons.extend(compare(&runs, nee, connect, metric, Clock::Wall));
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
    write_atomically(&csv, to_csv(&runs).as_bytes())?;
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
