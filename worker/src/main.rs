//! `lux-worker`: a render worker for a Lux Aurumque coordinator.

use clap::Parser;
use lux_worker::cli::{WorkerArgs, run_worker};

#[derive(Debug, Parser)]
#[command(
    name = "lux-worker",
    version,
    about = "Leases units from a Lux Aurumque coordinator, traces them, uploads the chunks."
)]
struct Args {
    #[command(flatten)]
    worker: WorkerArgs,
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("LUX_LOG").unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        // Colour only for a person at a terminal: container logs and files get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    run_worker(&Args::parse().worker)
}
