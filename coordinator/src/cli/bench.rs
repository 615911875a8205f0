//! `lux bench accuracy`: the flags of the accuracy benchmark, and its plot.

use super::job_args::{EstimatorArg, SamplerArg};
use super::render::thread_pool;
use anyhow::Context;
use clap::Args;
use lux_bench::{AccuracyOptions, Sweep, markdown, run_accuracy};
use std::path::PathBuf;

fn defaults() -> AccuracyOptions {
    AccuracyOptions::default()
}

#[derive(Debug, Clone, Args)]
pub struct AccuracyArgs {
    /// Image width, pixels.
    #[arg(long, env = "LUX_BENCH_WIDTH", default_value_t = defaults().width)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, env = "LUX_BENCH_HEIGHT", default_value_t = defaults().height)]
    height: u32,
    /// The spp sweep runs 1, 2, 4, … up to this power of 2.
    #[arg(long = "max-spp", env = "LUX_BENCH_MAX_SPP", default_value_t = defaults().max_spp)]
    max_spp: u64,
    /// Samples per pixel of the spp sweep's reference (NEE, independent sampler).
    #[arg(long = "reference-spp", env = "LUX_BENCH_REFERENCE_SPP", default_value_t = defaults().reference_spp)]
    reference_spp: u64,
    /// Estimators of the spp sweep.
    #[arg(long, env = "LUX_BENCH_ESTIMATORS", value_enum, value_delimiter = ',', default_values_t = defaults().estimators.into_iter().map(EstimatorArg::from))]
    estimators: Vec<EstimatorArg>,
    /// Samplers of every sweep.
    #[arg(long, env = "LUX_BENCH_SAMPLERS", value_enum, value_delimiter = ',', default_values_t = defaults().samplers.into_iter().map(SamplerArg::from))]
    samplers: Vec<SamplerArg>,
    /// Which sweeps to run.
    #[arg(long, env = "LUX_BENCH_SWEEPS", value_enum, value_delimiter = ',', default_values_t = defaults().sweeps.into_iter().map(SweepArg::from))]
    sweeps: Vec<SweepArg>,
    /// Bin widths of the dt sweep, ps (each covers the same window: 200 bins × 40 ps).
    #[arg(long = "dt-ps", env = "LUX_BENCH_DT_PS", value_delimiter = ',', default_values_t = defaults().dt_ps)]
    dt_ps: Vec<f64>,
    /// Pulse σ of the σ sweep, ps (0: a delta pulse).
    #[arg(long = "sigma-ps", env = "LUX_BENCH_SIGMA_PS", value_delimiter = ',', default_values_t = defaults().sigma_ps)]
    sigma_ps: Vec<f64>,
    /// Samples per pixel of each dt and σ run (the fixed budget).
    #[arg(long = "budget-spp", env = "LUX_BENCH_BUDGET_SPP", default_value_t = defaults().budget_spp)]
    budget_spp: u64,
    /// Samples per pixel of each dt and σ reference.
    #[arg(long = "sweep-reference-spp", env = "LUX_BENCH_SWEEP_REFERENCE_SPP", default_value_t = defaults().sweep_reference_spp)]
    sweep_reference_spp: u64,
    /// Seed of the runs (references use their own).
    #[arg(long, env = "LUX_SEED", default_value_t = defaults().seed)]
    seed: u64,
    /// Where references are cached (keyed by a hash of their settings).
    #[arg(long, env = "LUX_BENCH_CACHE", default_value_os_t = defaults().cache)]
    cache: PathBuf,
    /// Where accuracy.csv and accuracy.png go.
    #[arg(long, env = "LUX_OUT", default_value_os_t = defaults().out)]
    out: PathBuf,
    /// Time every run this many times, round-robin over all runs; each keeps its fastest.
    #[arg(long, env = "LUX_BENCH_ROUNDS", default_value_t = defaults().rounds)]
    rounds: u32,
    /// Worker threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    threads: Option<usize>,
    /// Do not run scripts/plot_bench_accuracy.py after the sweeps.
    #[arg(long = "no-plot", env = "LUX_BENCH_NO_PLOT")]
    no_plot: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SweepArg {
    Spp,
    Dt,
    Sigma,
}

impl From<Sweep> for SweepArg {
    fn from(s: Sweep) -> SweepArg {
        match s {
            Sweep::Spp => SweepArg::Spp,
            Sweep::Dt => SweepArg::Dt,
            Sweep::Sigma => SweepArg::Sigma,
        }
    }
}

impl From<SweepArg> for Sweep {
    fn from(s: SweepArg) -> Sweep {
        match s {
            SweepArg::Spp => Sweep::Spp,
            SweepArg::Dt => Sweep::Dt,
            SweepArg::Sigma => Sweep::Sigma,
        }
    }
}

/// The plotting script, which lives in the repository beside the binary's sources.
const PLOT_SCRIPT: &str = "scripts/plot_bench_accuracy.py";

pub fn accuracy(args: &AccuracyArgs) -> anyhow::Result<()> {
    thread_pool(args.threads)?;
    let options = AccuracyOptions {
        width: args.width,
        height: args.height,
        max_spp: args.max_spp,
        reference_spp: args.reference_spp,
        estimators: args.estimators.iter().map(|&e| e.into()).collect(),
        samplers: args.samplers.iter().map(|&s| s.into()).collect(),
        sweeps: args.sweeps.iter().map(|&s| s.into()).collect(),
        dt_ps: args.dt_ps.clone(),
        sigma_ps: args.sigma_ps.clone(),
        budget_spp: args.budget_spp,
        sweep_reference_spp: args.sweep_reference_spp,
        seed: args.seed,
        cache: args.cache.clone(),
        out: args.out.clone(),
        rounds: args.rounds,
        ..AccuracyOptions::default()
    };
    let report = run_accuracy(&options, &mut |line| eprintln!("{line}")).context("lux bench accuracy")?;
    println!("{}", markdown(&report));
    eprintln!("wrote {}", report.csv.display());
    let png = args.out.join("accuracy.png");
    // Run from the repository root (as `cargo run` is); an installed binary has no script to find.
    let script = Some(PathBuf::from(PLOT_SCRIPT)).filter(|p| p.exists());
    let command =
        |script: &std::path::Path| format!("python3 {} {} {}", script.display(), report.csv.display(), png.display());
    if args.no_plot {
        return Ok(());
    }
    match script {
        None => eprintln!("plot: {PLOT_SCRIPT} not found (run from the repository root)"),
        Some(script) => {
            let status = std::process::Command::new("python3").arg(&script).arg(&report.csv).arg(&png).status();
            match status {
                Ok(s) if s.success() => eprintln!("wrote {}", png.display()),
                _ => eprintln!(
                    "plot: the script failed (it needs matplotlib: pip install matplotlib); run it again with\n    {}",
                    command(&script)
                ),
            }
        }
    }
    Ok(())
}
