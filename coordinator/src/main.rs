//! `lux`: render the gilded room (or a scene file) into a transient movie.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use lux_common::integrator::Estimator;
use lux_common::scene::{SceneSpec, gilded_room_spec};
use lux_common::settings::{PulseShape, RenderSettingsSpec};
use lux_coordinator::finalize::ExrPrecision;
use lux_coordinator::job::JobSpec;
use lux_coordinator::local::{LocalOptions, render_local};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(name = "lux", version, about = "Lux Aurumque: a transient path tracer. With no subcommand, `lux` renders.")]
#[command(args_conflicts_with_subcommands = true, args_override_self = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    render: RenderArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Render a job in this process (the default).
    Render(RenderArgs),
}

/// What to render. Every flag can also be set by the environment variable named in brackets.
#[derive(Debug, Clone, Args)]
struct JobArgs {
    /// Scene file (JSON); the built-in gilded room when absent.
    #[arg(long, env = "LUX_SCENE")]
    scene: Option<PathBuf>,
    /// Image width, pixels.
    #[arg(long, env = "LUX_WIDTH", default_value_t = 640)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, env = "LUX_HEIGHT", default_value_t = 480)]
    height: u32,
    /// Samples (camera paths) per pixel.
    #[arg(long, env = "LUX_SPP", default_value_t = 256)]
    spp: u64,
    /// Number of time bins (frames of the movie).
    #[arg(long, env = "LUX_BINS", default_value_t = 200)]
    bins: u32,
    /// Width of one time bin, picoseconds.
    #[arg(long = "dt-ps", env = "LUX_DT_PS", default_value_t = 40.0)]
    dt_ps: f64,
    /// Start of bin 0, picoseconds after the pulse centre leaves the emitter.
    #[arg(long = "t0-ps", env = "LUX_T0_PS", default_value_t = 0.0, allow_negative_numbers = true)]
    t0_ps: f64,
    /// Pulse standard deviation, picoseconds (0: a delta pulse).
    #[arg(long = "sigma-ps", env = "LUX_SIGMA_PS", default_value_t = 50.0)]
    sigma_ps: f64,
    /// Pulse profile.
    #[arg(long, env = "LUX_PULSE", value_enum, default_value = "gaussian")]
    pulse: PulseArg,
    /// Estimator: next-event estimation with MIS, or brute force.
    #[arg(long, env = "LUX_ESTIMATOR", value_enum, default_value = "nee")]
    estimator: EstimatorArg,
    /// Maximum path segments from the camera (max_depth − 1 bounces).
    #[arg(long = "max-depth", env = "LUX_MAX_DEPTH", default_value_t = 8)]
    max_depth: u32,
    /// Tile edge, pixels.
    #[arg(long, env = "LUX_TILE", default_value_t = 64)]
    tile: u32,
    /// Samples per pixel per unit of work (default: all of them).
    #[arg(long = "batch-spp", env = "LUX_BATCH_SPP")]
    batch_spp: Option<u64>,
    /// Seed of the sample streams.
    #[arg(long, env = "LUX_SEED", default_value_t = 1)]
    seed: u64,
}

#[derive(Debug, Clone, Args)]
struct RenderArgs {
    #[command(flatten)]
    job: JobArgs,
    /// Worker threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    threads: Option<usize>,
    /// Output directory.
    #[arg(long, env = "LUX_OUT", default_value = "out")]
    out: PathBuf,
    /// Store directory; re-running the same job resumes from it (default: OUT/.lux-store).
    #[arg(long, env = "LUX_DATA")]
    data: Option<PathBuf>,
    /// Write the per-bin EXR files as half floats (half the disk).
    #[arg(long, env = "LUX_HALF")]
    half: bool,
    /// Do not encode video.mp4 even when ffmpeg is available.
    #[arg(long = "no-video", env = "LUX_NO_VIDEO")]
    no_video: bool,
    /// No progress bar.
    #[arg(long, short, env = "LUX_QUIET")]
    quiet: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PulseArg {
    Gaussian,
    Delta,
    Box,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum EstimatorArg {
    Nee,
    Brute,
}

impl JobArgs {
    fn to_spec(&self) -> anyhow::Result<JobSpec> {
        let scene = match &self.scene {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).with_context(|| format!("reading scene {}", path.display()))?;
                let scene = SceneSpec::parse(&text).with_context(|| format!("scene {}", path.display()))?;
                scene.spec().clone()
            }
            None => gilded_room_spec(),
        };
        let settings = RenderSettingsSpec {
            width: self.width,
            height: self.height,
            spp: self.spp,
            bins: self.bins,
            dt_ps: self.dt_ps,
            t0_ps: self.t0_ps,
            sigma_ps: self.sigma_ps,
            pulse: match self.pulse {
                PulseArg::Gaussian => PulseShape::Gaussian,
                PulseArg::Delta => PulseShape::Delta,
                PulseArg::Box => PulseShape::Box,
            },
            estimator: match self.estimator {
                EstimatorArg::Nee => Estimator::Nee,
                EstimatorArg::Brute => Estimator::Brute,
            },
            max_depth: self.max_depth,
            seed: self.seed,
        };
        let spec = JobSpec { scene, settings, tile: self.tile, batch_spp: self.batch_spp };
        spec.validate().map_err(|e| anyhow::anyhow!("invalid job: {e}"))?;
        Ok(spec)
    }
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("LUX_LOG").unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Render(args)) => render(&args),
        None => render(&cli.render),
    }
}

fn render(args: &RenderArgs) -> anyhow::Result<()> {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("starting the thread pool")?;
    }
    let spec = args.job.to_spec()?;
    let options = LocalOptions {
        out: args.out.clone(),
        data: args.data.clone().unwrap_or_else(|| args.out.join(".lux-store")),
        precision: if args.half { ExrPrecision::Half } else { ExrPrecision::Float },
        video: !args.no_video,
        progress_bar: !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let s = &spec.settings;
    eprintln!(
        "rendering {}×{} at {} spp, {} bins of {} ps ({:?}, {:?} pulse σ = {} ps) into {}",
        s.width,
        s.height,
        s.spp,
        s.bins,
        s.dt_ps,
        s.estimator,
        s.pulse,
        s.sigma_ps,
        options.out.display()
    );
    let summary = render_local(&spec, &options)?;
    let total = summary.render_seconds + summary.finalize_seconds;
    eprintln!(
        "job {} done in {total:.1} s (tracing {:.1} s, finalising {:.1} s)",
        summary.job_id, summary.render_seconds, summary.finalize_seconds
    );
    if summary.units_resumed > 0 {
        eprintln!("  resumed: {} of {} units were already in the store", summary.units_resumed, summary.units_total);
    }
    eprintln!(
        "  {:.2} M camera paths/s, {} contributions dropped as non-finite",
        summary.paths_per_second / 1e6,
        summary.report.dropped_contributions
    );
    if let Some(rss) = summary.peak_rss_bytes {
        eprintln!("  peak memory {:.0} MiB", rss as f64 / (1 << 20) as f64);
    }
    let out = summary.out.display();
    eprintln!(
        "  {} frames in {out}/frames, linear EXR per bin in {out}/exr, steady image {out}/steady.exr",
        summary.report.frames
    );
    match &summary.report.video {
        Some(v) => eprintln!("  video: {}", v.display()),
        None if args.no_video => {}
        None => eprintln!("  no ffmpeg on PATH; to make the video run in {out}:\n    {}", summary.report.video_command),
    }
    Ok(())
}
