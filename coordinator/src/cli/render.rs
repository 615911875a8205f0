//! `lux render` (and `lux` with no subcommand): a job traced and finalised in this process.

use super::job_args::JobArgs;
use crate::finalize::{ExrPrecision, MovieEncoder, find_ffmpeg};
use crate::local::{LocalOptions, render_local};
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Clone, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// Worker threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    pub threads: Option<usize>,
    /// Output directory.
    #[arg(long, env = "LUX_OUT", default_value = super::DEFAULT_OUT)]
    pub out: PathBuf,
    /// Store directory; re-running the same job resumes from it (default: OUT/.lux-store).
    #[arg(long, env = "LUX_DATA")]
    pub data: Option<PathBuf>,
    /// Write the per-bin EXR files as half floats (half the disk).
    #[arg(long, env = "LUX_HALF")]
    pub half: bool,
    /// Who encodes the movie video.mp4: in process (H.264, no tool needed),
    /// ffmpeg (libx264, must be on PATH), or none.
    #[arg(long, env = "LUX_MOVIE", value_enum, default_value_t = MovieEncoder::default().into())]
    pub movie: MovieArg,
    /// No video.mp4 (the same as --movie none).
    #[arg(long = "no-video", env = "LUX_NO_VIDEO")]
    pub no_video: bool,
    /// No progress bar.
    #[arg(long, short, env = "LUX_QUIET")]
    pub quiet: bool,
    /// Keep OUT/.lux-store after a finished render (it is removed otherwise;
    /// a store named by --data is always kept).
    #[arg(long = "keep-store", env = "LUX_KEEP_STORE")]
    pub keep_store: bool,
    /// A fresh render whose volume fits in memory (--volume-memory-mib)
    /// merges it there and writes the store at most every this many seconds
    /// (and on Ctrl-C or an error): a killed render redoes at most that much
    /// tracing. 0 writes after every unit, as larger renders always do.
    #[arg(long = "checkpoint-seconds", env = "LUX_CHECKPOINT_SECONDS", value_name = "SECONDS",
          default_value_t = crate::local::DEFAULT_CHECKPOINT_SECONDS)]
    pub checkpoint_seconds: u64,
    /// A fresh render whose volume (W × H × bins × 12 bytes, or × 24 when a
    /// tile is traced in several batches) is at most this
    /// many MiB, and at most half the memory available, merges it in memory
    /// and finalises from there, without reading the store back; a larger
    /// one merges every unit into the store, with memory at about one
    /// 256 MiB shard. A one-shard volume is always merged in memory.
    #[arg(long = "volume-memory-mib", env = "LUX_VOLUME_MEMORY_MIB", value_name = "MIB",
          default_value_t = crate::local::DEFAULT_VOLUME_MEMORY_MIB)]
    pub volume_memory_mib: u64,
}

/// A flag the first SIGINT or SIGTERM sets (the render stops after the unit
/// in hand, keeping what it merged); a second one exits at once.
fn interrupt_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    lux_worker::install_signal_handlers(&stop).context("installing signal handlers")?;
    Ok(stop)
}

/// Starts the global thread pool with `threads` workers, or all cores.
pub(super) fn thread_pool(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("starting the thread pool")?;
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MovieArg {
    H264,
    Ffmpeg,
    None,
}

impl From<MovieEncoder> for MovieArg {
    fn from(e: MovieEncoder) -> MovieArg {
        match e {
            MovieEncoder::H264 => MovieArg::H264,
            MovieEncoder::Ffmpeg => MovieArg::Ffmpeg,
            MovieEncoder::None => MovieArg::None,
        }
    }
}

impl From<MovieArg> for MovieEncoder {
    fn from(arg: MovieArg) -> MovieEncoder {
        match arg {
            MovieArg::H264 => MovieEncoder::H264,
            MovieArg::Ffmpeg => MovieEncoder::Ffmpeg,
            MovieArg::None => MovieEncoder::None,
        }
    }
}

pub fn render(args: &RenderArgs, given: &clap::ArgMatches) -> anyhow::Result<()> {
    let movie = if args.no_video { MovieEncoder::None } else { args.movie.into() };
    // Refused before any tracing: the render would end without the movie asked for.
    if movie == MovieEncoder::Ffmpeg && find_ffmpeg().is_none() {
        anyhow::bail!("--movie ffmpeg: no ffmpeg on PATH (--movie h264 encodes the movie without it)");
    }
    thread_pool(args.threads)?;
    let prepared = args.job.prepare(given)?;
    let spec = &prepared.spec;
    let options = LocalOptions {
        out: args.out.clone(),
        data: args.data.clone().unwrap_or_else(|| args.out.join(".lux-store")),
        precision: if args.half { ExrPrecision::Half } else { ExrPrecision::Float },
        movie,
        progress_bar: !args.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
        stop: Some(interrupt_flag()?),
        estimate: true,
        checkpoint_interval: std::time::Duration::from_secs(args.checkpoint_seconds),
        volume_memory_bytes: args.volume_memory_mib.saturating_mul(1 << 20),
        keep_store: args.data.is_some() || args.keep_store,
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
    let summary = match render_local(spec, prepared.resolver(), &options) {
        Err(e) if e.is::<crate::local::Interrupted>() => {
            eprintln!("{e}");
            // 128 + SIGINT, as a shell reports a process ended by Ctrl-C.
            std::process::exit(130);
        }
        other => other?,
    };
    let total = summary.render_seconds + summary.finalize_seconds;
    eprintln!(
        "job {} done in {total:.2} s (tracing {:.2} s, of which {:.2} s in the tracer; finalising {:.2} s)",
        summary.job_id, summary.render_seconds, summary.trace_seconds, summary.finalize_seconds
    );
    if summary.units_resumed > 0 {
        eprintln!("  resumed: {} of {} units were already in the store", summary.units_resumed, summary.units_total);
    }
    if summary.camera_paths_traced == 0 {
        // A fully resumed run traced nothing: a rate would read "0.00 M".
        eprintln!(
            "  nothing left to trace; {} contributions dropped as non-finite",
            summary.report.dropped_contributions
        );
    } else {
        eprintln!(
            "  {:.2} M camera paths/s, {} contributions dropped as non-finite",
            summary.paths_per_second / 1e6,
            summary.report.dropped_contributions
        );
    }
    if let Some(estimated) = summary.estimated_render_seconds {
        eprintln!(
            "  tracing took {:.2} s; the pilot estimated {estimated:.2} s (actual / estimate = {:.2})",
            summary.render_seconds,
            summary.render_seconds / estimated.max(1e-9)
        );
    }
    if let Some(rss) = summary.peak_rss_bytes {
        eprintln!("  peak memory {:.0} MiB", rss as f64 / (1 << 20) as f64);
    }
    let out = summary.out.display();
    eprintln!(
        "  {} frames in {out}/frames, linear EXR per bin in {out}/exr, steady image {out}/steady.exr",
        summary.report.frames
    );
    if !options.keep_store {
        // The store only serves a resume, and a finished render has none
        // left; it is the largest thing in OUT.
        let freed = crate::store::disk_bytes(&options.data);
        std::fs::remove_dir_all(&options.data)
            .with_context(|| format!("removing the finished render's store {}", options.data.display()))?;
        eprintln!(
            "  removed the store {} ({:.1} MB); --keep-store keeps it",
            options.data.display(),
            freed as f64 / 1e6
        );
    }
    match (&summary.report.video, &summary.report.movie_error) {
        (Some(v), _) => eprintln!("  video: {}", v.display()),
        (None, Some(e)) => eprintln!("  no video: {e}"),
        (None, None) => {}
    }
    Ok(())
}
