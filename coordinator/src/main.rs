//! `lux`: render the gilded room (or a scene file) into a transient movie; or serve, submit, work, bench.

fn main() -> anyhow::Result<()> {
    lux_coordinator::cli::main()
}
