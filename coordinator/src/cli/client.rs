//! The client commands: `lux submit`, `status`, `wait`, `fetch`, `cancel`, `health`.

use super::job_args::JobArgs;
use lux_api::ConnectArgs;
use lux_api::wire::Phase;
use std::path::Path;

pub fn submit(job: &JobArgs, given: &clap::ArgMatches, connect: &ConnectArgs) -> anyhow::Result<()> {
    let prepared = job.prepare(given)?;
    let client = connect.client()?;
    // Mesh files go first, each once, by hash: the job names them by hash.
    let mut sent = std::collections::BTreeSet::new();
    for mesh in prepared.spec.scene.mesh_refs() {
        if sent.insert(mesh.sha256.clone()) {
            let bytes = prepared.resolver().mesh_bytes(mesh)?;
            client.put_asset(&mesh.sha256, &bytes).map_err(|e| anyhow::anyhow!("uploading {}: {e}", mesh.file))?;
        }
    }
    let status = client.submit(&prepared.spec).map_err(|e| match e {
        // The coordinator's admission control (or its validation) refused the job.
        lux_api::ClientError::Status { status: 422, message } => {
            anyhow::Error::new(super::Refused(format!("the coordinator refused the job: {message}")))
        }
        e => anyhow::anyhow!("submitting the job: {e}"),
    })?;
    println!("{}", status.id);
    Ok(())
}

pub fn status(job: &str, connect: &ConnectArgs) -> anyhow::Result<()> {
    let status = connect.client()?.job(job)?;
    println!("{}", serde_json::to_string_pretty(&status)?);
    Ok(())
}

pub fn cancel(job: &str, connect: &ConnectArgs) -> anyhow::Result<()> {
    println!("{}", connect.client()?.cancel(job)?.phase);
    Ok(())
}

pub fn health(connect: &ConnectArgs) -> anyhow::Result<()> {
    connect.client()?.health().map_err(|e| anyhow::anyhow!("asking the coordinator for /healthz: {e}"))
}

/// Polls until the job is done; an error if it failed or was cancelled, or after `timeout_s`.
pub fn wait(job: &str, connect: &ConnectArgs, timeout_s: Option<f64>) -> anyhow::Result<()> {
    let client = connect.client()?;
    let started = std::time::Instant::now();
    let mut last = String::new();
    loop {
        let status = client.job(job)?;
        let line = format!("{}: {}/{} units", status.phase, status.units_done, status.units_total);
        if line != last {
            eprintln!("{line}");
            last = line;
        }
        match status.phase {
            Phase::Done => return Ok(()),
            Phase::Failed | Phase::Cancelled => {
                let reason = status.error.unwrap_or_else(|| "no reason recorded".into());
                anyhow::bail!("job {job} {}: {reason}", status.phase)
            }
            _ => {}
        }
        if timeout_s.is_some_and(|t| started.elapsed().as_secs_f64() > t) {
            anyhow::bail!("job {job} not done after {:.0} s", started.elapsed().as_secs_f64());
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

/// Downloads every output of a done job into `out`.
pub fn fetch(job: &str, connect: &ConnectArgs, out: &Path) -> anyhow::Result<()> {
    let client = connect.client()?;
    let files = client.outputs(job)?.files;
    for f in &files {
        let bytes = client.download(job, f).map_err(|e| anyhow::anyhow!("downloading {f}: {e}"))?;
        crate::store::atomic_write(&out.join(f), &bytes)?;
    }
    eprintln!("fetched {} files into {}", files.len(), out.display());
    Ok(())
}
