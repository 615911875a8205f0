//! `lux`: render the gilded room (or a scene file) into a transient movie.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use lux_common::estimator::Estimator;
use lux_common::sampler::Sampler;
use lux_common::scene::{SceneSpec, gilded_room_spec};
use lux_common::settings::{PulseShape, RenderSettingsSpec};
use lux_coordinator::bench::{AccuracyOptions, Sweep, markdown, run_accuracy};
use lux_coordinator::finalize::ExrPrecision;
use lux_coordinator::job::JobSpec;
use lux_coordinator::local::{LocalOptions, render_local};
use lux_coordinator::registry::Registry;
use lux_coordinator::server::{AppState, ServerConfig, run};
use lux_coordinator::store::Store;
use lux_worker::cli::{WorkerArgs, resolve_token, run_worker};
use lux_worker::client::{Answer, Client, error_text};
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
    /// Run the coordinator service.
    Serve(ServeArgs),
    /// Submit a job to a coordinator; prints its id.
    Submit {
        #[command(flatten)]
        job: JobArgs,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Print a job's status (JSON).
    Status {
        job: String,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Wait until a job is done (exit status 1 if it failed or was cancelled).
    Wait {
        job: String,
        #[command(flatten)]
        client: ClientArgs,
        /// Give up after this many seconds.
        #[arg(long = "timeout-s", env = "LUX_WAIT_TIMEOUT_S")]
        timeout_s: Option<f64>,
    },
    /// Download a done job's outputs.
    Fetch {
        job: String,
        #[command(flatten)]
        client: ClientArgs,
        /// Output directory.
        #[arg(long, env = "LUX_OUT", default_value = "out")]
        out: PathBuf,
    },
    /// Cancel a job.
    Cancel {
        job: String,
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Run a render worker (the same loop as `lux-worker`).
    Worker(WorkerArgs),
    /// Exit 0 if the coordinator answers /healthz, 1 otherwise (a container health check).
    Health {
        #[command(flatten)]
        client: ClientArgs,
    },
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Error against a cached high-sample reference versus wall time: spp per
    /// estimator and sampler, bin width and pulse σ at a fixed budget. Writes
    /// OUT/accuracy.csv and OUT/accuracy.png and prints a markdown table.
    Accuracy(AccuracyArgs),
}

#[derive(Debug, Clone, Args)]
struct AccuracyArgs {
    /// Image width, pixels.
    #[arg(long, env = "LUX_BENCH_WIDTH", default_value_t = 64)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, env = "LUX_BENCH_HEIGHT", default_value_t = 48)]
    height: u32,
    /// The spp sweep runs 1, 2, 4, … up to this power of 2.
    #[arg(long = "max-spp", env = "LUX_BENCH_MAX_SPP", default_value_t = 1024)]
    max_spp: u64,
    /// Samples per pixel of the spp sweep's reference (NEE, independent sampler).
    #[arg(long = "reference-spp", env = "LUX_BENCH_REFERENCE_SPP", default_value_t = 16384)]
    reference_spp: u64,
    /// Estimators of the spp sweep.
    #[arg(long, env = "LUX_BENCH_ESTIMATORS", value_enum, value_delimiter = ',', default_value = "brute,nee")]
    estimators: Vec<EstimatorArg>,
    /// Samplers of every sweep.
    #[arg(long, env = "LUX_BENCH_SAMPLERS", value_enum, value_delimiter = ',', default_value = "independent,sobol")]
    samplers: Vec<SamplerArg>,
    /// Which sweeps to run.
    #[arg(long, env = "LUX_BENCH_SWEEPS", value_enum, value_delimiter = ',', default_value = "spp,dt,sigma")]
    sweeps: Vec<SweepArg>,
    /// Bin widths of the dt sweep, ps (each covers the same window: 200 bins × 40 ps).
    #[arg(long = "dt-ps", env = "LUX_BENCH_DT_PS", value_delimiter = ',', default_value = "10,20,40,80,160")]
    dt_ps: Vec<f64>,
    /// Pulse σ of the σ sweep, ps (0: a delta pulse).
    #[arg(long = "sigma-ps", env = "LUX_BENCH_SIGMA_PS", value_delimiter = ',', default_value = "0,12.5,25,50,100")]
    sigma_ps: Vec<f64>,
    /// Samples per pixel of each dt and σ run (the fixed budget).
    #[arg(long = "budget-spp", env = "LUX_BENCH_BUDGET_SPP", default_value_t = 64)]
    budget_spp: u64,
    /// Samples per pixel of each dt and σ reference.
    #[arg(long = "sweep-reference-spp", env = "LUX_BENCH_SWEEP_REFERENCE_SPP", default_value_t = 4096)]
    sweep_reference_spp: u64,
    /// Seed of the runs (references use their own).
    #[arg(long, env = "LUX_SEED", default_value_t = 1)]
    seed: u64,
    /// Where references are cached (keyed by a hash of their settings).
    #[arg(long, env = "LUX_BENCH_CACHE", default_value = "target/bench-accuracy/cache")]
    cache: PathBuf,
    /// Where accuracy.csv and accuracy.png go.
    #[arg(long, env = "LUX_OUT", default_value = "target/bench-accuracy")]
    out: PathBuf,
    /// Time every run this many times, round-robin over all runs; each keeps its fastest.
    #[arg(long, env = "LUX_BENCH_ROUNDS", default_value_t = 3)]
    rounds: u32,
    /// Worker threads (default: all cores).
    #[arg(long, env = "LUX_THREADS")]
    threads: Option<usize>,
    /// Do not run scripts/plot_bench_accuracy.py after the sweeps.
    #[arg(long = "no-plot", env = "LUX_BENCH_NO_PLOT")]
    no_plot: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SweepArg {
    Spp,
    Dt,
    Sigma,
}

#[derive(Debug, Clone, Args)]
struct ClientArgs {
    /// Coordinator base URL.
    #[arg(long, env = "LUX_COORDINATOR", default_value = "http://127.0.0.1:7878")]
    coordinator: String,
    /// Bearer token.
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true, conflicts_with = "token_file")]
    token: Option<String>,
    /// Read the bearer token from this file (a Docker or Kubernetes secret).
    #[arg(long = "token-file", env = "LUX_TOKEN_FILE")]
    token_file: Option<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "LUX_LISTEN", default_value = "127.0.0.1:7878")]
    listen: String,
    /// Data directory (the store).
    #[arg(long, env = "LUX_DATA", default_value = "lux-data")]
    data: PathBuf,
    /// Bearer token clients and workers must present; required unless listening on loopback.
    #[arg(long, env = "LUX_TOKEN", hide_env_values = true, conflicts_with = "token_file")]
    token: Option<String>,
    /// Read the bearer token from this file (a Docker or Kubernetes secret).
    #[arg(long = "token-file", env = "LUX_TOKEN_FILE")]
    token_file: Option<PathBuf>,
    /// Seconds a lease lives without a heartbeat.
    #[arg(long = "lease-ttl-s", env = "LUX_LEASE_TTL_S", default_value_t = 30.0)]
    lease_ttl_s: f64,
    /// Rejected uploads (422) after which a worker gets no more units of that job.
    #[arg(long = "max-failures", env = "LUX_MAX_FAILURES", default_value_t = 3)]
    max_failures: u32,
    /// Largest request body, MiB.
    #[arg(long = "max-body-mib", env = "LUX_MAX_BODY_MIB", default_value_t = 512)]
    max_body_mib: usize,
    /// Write the per-bin EXR outputs as half floats (half the disk).
    #[arg(long = "exr-half", env = "LUX_EXR_HALF")]
    exr_half: bool,
    /// Memory budget of one full-frame time-bin shard, MiB (fixed per job at creation).
    #[arg(long = "shard-mib", env = "LUX_SHARD_MIB", default_value_t = 256)]
    shard_mib: u64,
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
    /// Drop the leading bins no light can reach (bin 0 moves to the earliest
    /// possible arrival; the window's end stays).
    #[arg(long = "auto-window", env = "LUX_AUTO_WINDOW")]
    auto_window: bool,
    /// Sample sequence: Owen-scrambled Sobol points, or independent random numbers.
    #[arg(long, env = "LUX_SAMPLER", value_enum, default_value = "sobol")]
    sampler: SamplerArg,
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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SamplerArg {
    Independent,
    Sobol,
}

impl From<EstimatorArg> for Estimator {
    fn from(arg: EstimatorArg) -> Estimator {
        match arg {
            EstimatorArg::Nee => Estimator::Nee,
            EstimatorArg::Brute => Estimator::Brute,
        }
    }
}

impl From<SamplerArg> for Sampler {
    fn from(arg: SamplerArg) -> Sampler {
        match arg {
            SamplerArg::Independent => Sampler::Independent,
            SamplerArg::Sobol => Sampler::Sobol,
        }
    }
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
            estimator: self.estimator.into(),
            max_depth: self.max_depth,
            seed: self.seed,
            auto_window: self.auto_window,
            sampler: self.sampler.into(),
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
        // Colour only for a person at a terminal: container logs and files get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Render(args)) => render(&args),
        None => render(&cli.render),
        Some(Command::Serve(args)) => serve(&args),
        Some(Command::Submit { job, client }) => {
            let spec = job.to_spec()?;
            let answer = connect(&client)?.post_json("/v1/jobs", &spec).context("submitting the job")?;
            let status: serde_json::Value = expect_ok(&answer)?;
            println!("{}", status["id"].as_str().unwrap_or_default());
            Ok(())
        }
        Some(Command::Status { job, client }) => {
            let status: serde_json::Value = expect_ok(&connect(&client)?.get(&format!("/v1/jobs/{job}"))?)?;
            println!("{}", serde_json::to_string_pretty(&status)?);
            Ok(())
        }
        Some(Command::Wait { job, client, timeout_s }) => wait(&job, &client, timeout_s),
        Some(Command::Fetch { job, client, out }) => fetch(&job, &client, &out),
        Some(Command::Cancel { job, client }) => {
            let status: serde_json::Value =
                expect_ok(&connect(&client)?.post_json(&format!("/v1/jobs/{job}/cancel"), &serde_json::json!({}))?)?;
            println!("{}", status["phase"].as_str().unwrap_or_default());
            Ok(())
        }
        Some(Command::Worker(args)) => run_worker(&args),
        Some(Command::Health { client }) => {
            let answer = connect(&client)?.get("/healthz").context("asking the coordinator for /healthz")?;
            if answer.status != 200 {
                anyhow::bail!("/healthz answered {}: {}", answer.status, error_text(&answer));
            }
            Ok(())
        }
        Some(Command::Bench(BenchCommand::Accuracy(args))) => bench_accuracy(&args),
    }
}

fn connect(args: &ClientArgs) -> anyhow::Result<Client> {
    Ok(Client::new(&args.coordinator, resolve_token(args.token.as_deref(), args.token_file.as_deref())?))
}

/// The JSON of a 2xx answer, or an error carrying the coordinator's message.
fn expect_ok<T: serde::de::DeserializeOwned>(answer: &Answer) -> anyhow::Result<T> {
    if (200..300).contains(&answer.status) {
        Ok(serde_json::from_slice(&answer.body).context("the coordinator's answer")?)
    } else {
        anyhow::bail!("coordinator answered {}: {}", answer.status, error_text(answer))
    }
}

fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    let addr: std::net::SocketAddr =
        args.listen.parse().with_context(|| format!("--listen {:?} is not host:port", args.listen))?;
    let token = resolve_token(args.token.as_deref(), args.token_file.as_deref())?;
    if !addr.ip().is_loopback() && token.is_none() {
        anyhow::bail!(
            "refusing to listen on {addr} without a token: set --token, --token-file, LUX_TOKEN or LUX_TOKEN_FILE \
             (required off loopback)"
        );
    }
    if !(args.lease_ttl_s.is_finite() && args.lease_ttl_s > 0.0) {
        anyhow::bail!("--lease-ttl-s must be a positive number of seconds, got {}", args.lease_ttl_s);
    }
    let store = Store::with_shard_budget(&args.data, args.shard_mib.max(1) << 20)
        .with_context(|| format!("opening the data directory {}", args.data.display()))?;
    let registry = Registry::open(store).context("loading jobs from the data directory")?;
    let config = ServerConfig {
        token,
        lease_ttl: std::time::Duration::from_secs_f64(args.lease_ttl_s),
        max_body_bytes: args.max_body_mib << 20,
        max_failures: args.max_failures.max(1),
        exr_precision: if args.exr_half { ExrPrecision::Half } else { ExrPrecision::Float },
        ..ServerConfig::default()
    };
    let state = AppState::new(registry, &config);
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| format!("binding {addr}"))?;
        tracing::info!(%addr, data = %args.data.display(), "coordinator listening");
        eprintln!("lux coordinator listening on http://{}", listener.local_addr()?);
        run(listener, state, config, shutdown_signal()).await.context("serving")
    })
}

async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
        return std::future::pending().await;
    };
    tokio::select! {
        _ = term.recv() => {},
        _ = int.recv() => {},
    }
    tracing::info!("shutting down: finishing in-flight requests");
}

fn wait(job: &str, client: &ClientArgs, timeout_s: Option<f64>) -> anyhow::Result<()> {
    let c = connect(client)?;
    let started = std::time::Instant::now();
    let mut last = String::new();
    loop {
        let status: serde_json::Value = expect_ok(&c.get(&format!("/v1/jobs/{job}"))?)?;
        let phase = status["phase"].as_str().unwrap_or_default().to_string();
        let line = format!("{phase}: {}/{} units", status["units_done"], status["units_total"]);
        if line != last {
            eprintln!("{line}");
            last = line;
        }
        match phase.as_str() {
            "done" => return Ok(()),
            "failed" | "cancelled" => anyhow::bail!("job {job} {phase}: {}", status["error"]),
            _ => {}
        }
        if timeout_s.is_some_and(|t| started.elapsed().as_secs_f64() > t) {
            anyhow::bail!("job {job} not done after {:.0} s", started.elapsed().as_secs_f64());
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

fn fetch(job: &str, client: &ClientArgs, out: &std::path::Path) -> anyhow::Result<()> {
    let c = connect(client)?;
    let list: serde_json::Value = expect_ok(&c.get(&format!("/v1/jobs/{job}/outputs"))?)?;
    let files: Vec<String> = serde_json::from_value(list["files"].clone()).context("output list")?;
    for f in &files {
        let answer = c.get(&format!("/v1/jobs/{job}/outputs/{f}"))?;
        if answer.status != 200 {
            anyhow::bail!("downloading {f}: {} {}", answer.status, error_text(&answer));
        }
        lux_coordinator::store::atomic_write(&out.join(f), &answer.body)?;
    }
    eprintln!("fetched {} files into {}", files.len(), out.display());
    Ok(())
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

fn bench_accuracy(args: &AccuracyArgs) -> anyhow::Result<()> {
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("starting the thread pool")?;
    }
    let options = AccuracyOptions {
        width: args.width,
        height: args.height,
        max_spp: args.max_spp,
        reference_spp: args.reference_spp,
        estimators: args.estimators.iter().map(|&e| e.into()).collect(),
        samplers: args.samplers.iter().map(|&s| s.into()).collect(),
        sweeps: args
            .sweeps
            .iter()
            .map(|s| match s {
                SweepArg::Spp => Sweep::Spp,
                SweepArg::Dt => Sweep::Dt,
                SweepArg::Sigma => Sweep::Sigma,
            })
            .collect(),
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
    let script =
        ["scripts/plot_bench_accuracy.py", concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/plot_bench_accuracy.py")]
            .into_iter()
            .map(PathBuf::from)
            .find(|p| p.exists());
    let command =
        |script: &std::path::Path| format!("python3 {} {} {}", script.display(), report.csv.display(), png.display());
    if args.no_plot {
        return Ok(());
    }
    match script {
        None => eprintln!("plot: scripts/plot_bench_accuracy.py not found (run from the repository root)"),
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
