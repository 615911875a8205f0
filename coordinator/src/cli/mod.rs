//! The `lux` command line: the subcommands and where each is handled.
//!
//! One file per group: [`render`] (the default), [`serve`], [`client`]
//! (submit, status, fetch, cancel, health), [`jobs`] (jobs, wait, restart,
//! delete, priority), [`bench`]; the job flags
//! shared by render and submit are in [`job_args`]. Every default is taken
//! from the type it configures.

pub mod bench;
pub mod client;
pub mod job_args;
pub mod jobs;
pub mod render;
pub mod serve;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use lux_api::ConnectArgs;
use lux_worker::cli::{WorkerArgs, run_worker};
use std::path::PathBuf;

/// Where outputs go when `--out` is not given (`lux render`, `lux fetch`).
pub const DEFAULT_OUT: &str = "out";

#[derive(Debug, Parser)]
#[command(name = "lux", version, about = "Lux Aurumque: a transient path tracer. With no subcommand, `lux` renders.")]
#[command(args_conflicts_with_subcommands = true, args_override_self = true)]
#[command(after_help = LOG_HELP)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    render: render::RenderArgs,
}

/// The logging variable, which no flag shows.
const LOG_HELP: &str = "Logging: LUX_LOG sets the level or a filter (error, warn, info, debug, trace, or e.g. \
                        LUX_LOG=lux_coordinator=debug). Default: info for `lux serve` and `lux worker` (each job's \
                        start, progress and end; each unit on a worker), warn otherwise.";

#[derive(Debug, Subcommand)]
enum Command {
    /// Render a job in this process (the default).
    Render(render::RenderArgs),
    /// Run the coordinator service.
    #[command(after_help = LOG_HELP)]
    Serve(serve::ServeArgs),
    /// Submit a job to a coordinator; prints its id. Submitting a cancelled
    /// or failed job again restarts it.
    Submit {
        #[command(flatten)]
        job: job_args::JobArgs,
        #[command(flatten)]
        client: ConnectArgs,
        /// Lease order: higher first, submission order within a priority
        /// (an existing job takes this priority).
        #[arg(long, env = "LUX_PRIORITY", allow_negative_numbers = true)]
        priority: Option<i64>,
    },
    /// List the coordinator's jobs in queue order.
    Jobs {
        #[command(flatten)]
        client: ConnectArgs,
        /// Print the JSON of GET /v1/jobs instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Print a job's status (JSON).
    Status {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
    },
    /// Wait until a job is done, with a progress bar on a terminal (exit status 1 if it failed or was cancelled).
    Wait {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
        /// Give up after this many seconds.
        #[arg(long = "timeout-s", env = "LUX_WAIT_TIMEOUT_S")]
        timeout_s: Option<f64>,
    },
    /// Download a done job's outputs.
    Fetch {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
        /// Output directory.
        #[arg(long, env = "LUX_OUT", default_value = DEFAULT_OUT)]
        out: PathBuf,
        /// Replace the outputs of another render in OUT.
        #[arg(long)]
        force: bool,
    },
    /// Cancel a job.
    Cancel {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
    },
    /// Render a cancelled or failed job again, keeping the units merged so far.
    Restart {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
    },
    /// Delete a job and free its store (refused while it is finalizing).
    Delete {
        job: String,
        #[command(flatten)]
        client: ConnectArgs,
    },
    /// Change a job's priority (higher is leased first).
    Priority {
        job: String,
        #[arg(allow_negative_numbers = true)]
        priority: i64,
        #[command(flatten)]
        client: ConnectArgs,
    },
    /// Run a render worker (the same loop as `lux-worker`).
    #[command(after_help = LOG_HELP)]
    Worker(WorkerArgs),
    /// Exit 0 if the coordinator answers /healthz, 1 otherwise (a container health check).
    Health {
        #[command(flatten)]
        client: ConnectArgs,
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
    Accuracy(bench::AccuracyArgs),
}

/// A job refused before anything was traced or stored (it cannot fit in
/// memory or on disk); `lux` exits with [`REFUSED_EXIT_CODE`] for it.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// The exit status for a refused job; every other error exits 1.
pub const REFUSED_EXIT_CODE: u8 = 2;

/// The exit status for an error `main` returned.
pub fn exit_code(error: &anyhow::Error) -> std::process::ExitCode {
    let refused = error.chain().any(|e| {
        e.downcast_ref::<Refused>().is_some()
            || matches!(e.downcast_ref::<crate::state::OpError>(), Some(crate::state::OpError::Refused(_)))
    });
    std::process::ExitCode::from(if refused { REFUSED_EXIT_CODE } else { 1 })
}

/// Parses the command line and runs it.
pub fn main() -> anyhow::Result<()> {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    // Which flags the user gave, for the subcommand that runs (`lux` alone is `lux render`).
    let given = matches.subcommand().map_or(&matches, |(_, m)| m);
    // The services log each job's start, progress and end (and each unit,
    // on a worker) at info; the one-process render has its own summary.
    let default_level = match cli.command {
        Some(Command::Serve(_) | Command::Worker(_)) => "info",
        _ => "warn",
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("LUX_LOG").unwrap_or_else(|_| default_level.into()),
        )
        .with_writer(std::io::stderr)
        // Colour only for a person at a terminal: container logs and files get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match cli.command {
        Some(Command::Render(args)) => render::render(&args, given),
        None => render::render(&cli.render, given),
        Some(Command::Serve(args)) => serve::serve(&args),
        Some(Command::Submit { job, client, priority }) => client::submit(&job, given, &client, priority),
        Some(Command::Jobs { client, json }) => jobs::list(&client, json),
        Some(Command::Restart { job, client }) => jobs::restart(&job, &client),
        Some(Command::Delete { job, client }) => jobs::delete(&job, &client),
        Some(Command::Priority { job, priority, client }) => jobs::priority(&job, priority, &client),
        Some(Command::Status { job, client }) => client::status(&job, &client),
        Some(Command::Wait { job, client, timeout_s }) => jobs::wait(&job, &client, timeout_s),
        Some(Command::Fetch { job, client, out, force }) => client::fetch(&job, &client, &out, force),
        Some(Command::Cancel { job, client }) => client::cancel(&job, &client),
        Some(Command::Worker(args)) => run_worker(&args),
        Some(Command::Health { client }) => client::health(&client),
        Some(Command::Bench(BenchCommand::Accuracy(args))) => bench::accuracy(&args),
    }
}
