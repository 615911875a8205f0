//! The client commands: `lux submit`, `status`, `fetch`, `cancel`, `health`.

use super::job_args::JobArgs;
use lux_api::ConnectArgs;
use std::path::Path;

pub fn submit(
    job: &JobArgs,
    given: &clap::ArgMatches,
    connect: &ConnectArgs,
    priority: Option<i64>,
) -> anyhow::Result<()> {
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
    let status = match priority {
        Some(p) => client.submit_at(&prepared.spec, p),
        None => client.submit(&prepared.spec),
    }
    .map_err(|e| match e {
        // The coordinator's admission control (or its validation) refused the job.
        lux_api::ClientError::Status { status: 422, message } => {
            anyhow::Error::new(super::Refused(format!("the coordinator refused the job: {message}")))
        }
        e => anyhow::anyhow!("submitting the job: {e}"),
    })?;
    println!("{}", status.id);
    // A pilot on this machine's cores: the workers' total is the core-hours at this speed.
    let job = prepared.spec.validate_with(prepared.resolver())?;
    let s = &job.settings;
    let paths = s.width() as u64 * s.height() as u64 * s.spp();
    let estimate = lux_common::estimate::estimate_trace(&job, paths)?;
    eprintln!("{} (measured here; workers of this speed together spend the core-hours)", estimate.describe());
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

/// Downloads every output of a done job into `out`, which must not hold
/// another render's outputs unless `force`.
pub fn fetch(job: &str, connect: &ConnectArgs, out: &Path, force: bool) -> anyhow::Result<()> {
    if !force {
        if let Some(other) = other_render(out, job) {
            anyhow::bail!(
                "{} holds the outputs of another render ({other}); choose another --out, or pass --force to replace \
                 them",
                out.display()
            );
        }
    }
    let client = connect.client()?;
    let files = client.outputs(job)?.files;
    for f in &files {
        let bytes = client.download(job, f).map_err(|e| anyhow::anyhow!("downloading {f}: {e}"))?;
        crate::store::atomic_write(&out.join(f), &bytes)?;
    }
    eprintln!("fetched {} files into {}", files.len(), out.display());
    Ok(())
}

/// What else `out` holds: the job its render.json names if not `job`, or
/// frames and EXR files with no render.json (an unfinished render).
fn other_render(out: &Path, job: &str) -> Option<String> {
    match std::fs::read(out.join("render.json")) {
        Ok(bytes) => {
            let record: serde_json::Value = serde_json::from_slice(&bytes).unwrap_or_default();
            match record["job_id"].as_str() {
                Some(id) if id == job => None,
                Some(id) => Some(format!("job {id}")),
                None => Some("a render.json of no job".into()),
            }
        }
        Err(_) => ["frames", "exr", ".lux-store"]
            .iter()
            .find(|d| out.join(d).exists())
            .map(|d| format!("{d}/ without a render.json")),
    }
}
