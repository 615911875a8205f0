//! The results: one record per run, the CSV, equal-time comparisons and the markdown table.

use crate::*;

use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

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

pub(crate) fn to_csv(runs: &[RunRecord]) -> String {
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
pub(crate) fn curve(runs: &[RunRecord], config: Config, metric: Metric, clock: Clock) -> Vec<(f64, f64)> {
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
pub(crate) fn interpolate(curve: &[(f64, f64)], t: f64) -> Option<f64> {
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
