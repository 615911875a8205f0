//! `lux`: render the gilded room (or a scene file) into a transient movie; or serve, submit, work, bench.

fn main() -> std::process::ExitCode {
    match lux_coordinator::cli::main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            // As `fn main() -> anyhow::Result<()>` prints it.
            eprintln!("Error: {error:?}");
            lux_coordinator::cli::exit_code(&error)
        }
    }
}
