//! The client commands: `lux submit`, `status`, `fetch`, `cancel`, `health`.

use super::job_args::JobArgs;
use lux_api::ConnectArgs;
use std::path::Path;

pub fn submit(job: &JobArgs, connect: &ConnectArgs, priority: Option<i64>) -> anyhow::Result<()> {
    let spec = job.to_spec()?;
    let client = connect.client()?;
    let status = match priority {
        Some(p) => client.submit_at(&spec, p),
        None => client.submit(&spec),
    }
    .map_err(|e| anyhow::anyhow!("submitting the job: {e}"))?;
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
