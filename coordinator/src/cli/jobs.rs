//! Job management from a terminal: `lux jobs`, `restart`, `delete`, `priority`, and `wait` with its progress display.

use lux_api::ConnectArgs;
use lux_api::wire::{JobStatus, Phase};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How often `lux wait` prints a line when stderr is not a terminal (a log
/// file or CI): often enough to see it move, rarely enough to read.
pub const WAIT_LINE_INTERVAL: Duration = Duration::from_secs(5);

/// How often `lux wait` asks the coordinator.
const POLL_INTERVAL: Duration = Duration::from_millis(250);

/// `lux jobs`: one line per job, in queue order (or the JSON of `GET /v1/jobs`).
pub fn list(connect: &ConnectArgs, json: bool) -> anyhow::Result<()> {
    let jobs = connect.client()?.jobs()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&jobs)?);
        return Ok(());
    }
    println!("{:<16}  {:<10}  {:>8}  {:>6}  {:>13}  {:>9}  ETA", "JOB", "PHASE", "PRIORITY", "DONE", "UNITS", "SPP");
    for j in &jobs {
        println!(
            "{:<16}  {:<10}  {:>8}  {:>5.1}%  {:>13}  {:>9}  {}",
            j.id,
            j.phase.as_str(),
            j.priority,
            j.progress * 100.0,
            format!("{}/{}", j.units_done, j.units_total),
            format!("{}/{}", j.spp_done, j.spp_total),
            j.eta_seconds.map_or("-".to_string(), duration),
        );
    }
    if jobs.is_empty() {
        eprintln!("no jobs");
    }
    Ok(())
}

pub fn restart(job: &str, connect: &ConnectArgs) -> anyhow::Result<()> {
    let status = connect.client()?.restart(job)?;
    println!("{}: {}/{} units kept", status.phase, status.units_done, status.units_total);
    Ok(())
}

pub fn delete(job: &str, connect: &ConnectArgs) -> anyhow::Result<()> {
    let deleted = connect.client()?.delete_job(job)?;
    println!("deleted {} ({:.1} MB freed)", deleted.id, deleted.freed_bytes as f64 / 1e6);
    Ok(())
}

pub fn priority(job: &str, priority: i64, connect: &ConnectArgs) -> anyhow::Result<()> {
    let status = connect.client()?.set_priority(job, priority)?;
    println!("{} {}", status.id, status.priority);
    Ok(())
}

/// Polls until the job is done, showing a progress bar with the
/// coordinator's ETA on a terminal and a line every [`WAIT_LINE_INTERVAL`]
/// otherwise; an error if it failed or was cancelled, or after `timeout_s`.
pub fn wait(job: &str, connect: &ConnectArgs, timeout_s: Option<f64>) -> anyhow::Result<()> {
    let client = connect.client()?;
    let started = Instant::now();
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template("[{elapsed_precise}] {bar:40} {pos}/{len} units {msg}")
                .expect("valid template"),
        );
        bar
    });
    let mut last_line: Option<(Instant, Phase)> = None;
    loop {
        let status = client.job(job)?;
        match &bar {
            Some(bar) => {
                bar.set_length(status.units_total as u64);
                bar.set_position(status.units_done as u64);
                bar.set_message(summary(&status, false));
            }
            None => {
                let due =
                    last_line.is_none_or(|(at, phase)| phase != status.phase || at.elapsed() >= WAIT_LINE_INTERVAL);
                if due {
                    eprintln!("{}", summary(&status, true));
                    last_line = Some((Instant::now(), status.phase));
                }
            }
        }
        match status.phase {
            Phase::Done => {
                if let Some(bar) = bar {
                    bar.finish_and_clear();
                }
                eprintln!("{job}: {}", Phase::Done);
                return Ok(());
            }
            Phase::Failed | Phase::Cancelled => {
                if let Some(bar) = bar {
                    bar.abandon();
                }
                let reason = status.error.map(|e| format!(": {e}")).unwrap_or_default();
                anyhow::bail!(
                    "job {job} is {}{reason}; `lux restart {job}` renders it again from the {} units merged so far",
                    status.phase,
                    status.units_done
                )
            }
            _ => {}
        }
        if timeout_s.is_some_and(|t| started.elapsed().as_secs_f64() > t) {
            anyhow::bail!("job {job} not done after {:.0} s", started.elapsed().as_secs_f64());
        }
        std::thread::sleep(POLL_INTERVAL);
    }
}

/// "rendering: 12/18 units (66.7 %), 2/4 spp, ETA 12 s"; the units only when `units`.
fn summary(s: &JobStatus, units: bool) -> String {
    let mut line = s.phase.to_string();
    if units {
        line += &format!(": {}/{} units ({:.1} %)", s.units_done, s.units_total, s.progress * 100.0);
    }
    line += &format!(", {}/{} spp", s.spp_done, s.spp_total);
    if let Some(eta) = s.eta_seconds {
        line += &format!(", ETA {}", duration(eta));
    }
    if let Some(reason) = &s.paused_reason {
        line += &format!(" ({reason})");
    }
    line
}

/// Seconds as "42 s", "3 min 20 s" or "2 h 05 min".
fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, s % 3600 / 60),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn durations_read_as_a_person_would_say_them() {
        assert_eq!(super::duration(0.4), "0 s");
        assert_eq!(super::duration(59.4), "59 s");
        assert_eq!(super::duration(200.0), "3 min 20 s");
        assert_eq!(super::duration(7500.0), "2 h 05 min");
        assert_eq!(super::duration(-3.0), "0 s");
    }
}
