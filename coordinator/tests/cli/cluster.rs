//! A coordinator and worker processes on loopback (ARCHITECTURE.md, invariants 2 and 3).

use crate::local_render::SMALL;
use crate::support::*;
use std::time::{Duration, Instant};

/// Submits the SMALL job (or `flags`) with `lux submit`; returns the job id.
pub fn submit(port: u16, flags: &[&str]) -> String {
    // The job flags only: --no-video and --quiet belong to `lux render`.
    let job_flags = flags.iter().filter(|f| !matches!(**f, "--no-video" | "--quiet"));
    let output = lux()
        .arg("submit")
        .args(job_flags)
        .args(["--coordinator", &format!("http://127.0.0.1:{port}")])
        .output()
        .expect("lux submit");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8(output.stdout).expect("utf8").trim().to_string()
}

pub fn fetch(port: u16, job: &str, out: &std::path::Path) {
    let status = lux()
        .args(["fetch", job, "--coordinator", &format!("http://127.0.0.1:{port}"), "--out"])
        .arg(out)
        .status()
        .expect("lux fetch");
    assert!(status.success());
}

pub fn local_reference(dir: &std::path::Path, flags: &[&str]) -> Vec<Vec<f32>> {
    let out = dir.join("local");
    assert!(lux().args(flags).arg("--out").arg(&out).status().expect("lux render").success());
    read_volume(&out)
}

/// ARCHITECTURE.md invariant 2: three worker processes render the job; the
/// fetched movie equals the one-process render.
#[test]
fn three_workers_equal_the_local_render() {
    let dir = temp_dir("cluster");
    let port = free_port();
    let _coordinator = start_coordinator(port, &dir.join("data"), &[]);
    let _workers: Vec<Proc> = (0..3).map(|_| start_worker(port)).collect();
    let job = submit(port, SMALL);
    wait_done(port, &job, Duration::from_secs(120));
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, SMALL));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bigger job for the kill test: 12 tiles × 8 batches = 96 units.
#[rustfmt::skip]
pub const BIGGER: &[&str] = &["--width", "64", "--height", "48", "--tile", "16", "--spp", "16", "--batch-spp", "2", "--bins", "60", "--dt-ps", "100", "--no-video", "--quiet"];

/// ARCHITECTURE.md invariant 3: the coordinator is SIGKILLed mid-render and
/// restarted on the same data, and a worker is SIGKILLed mid-unit; the job
/// still finishes and equals the uninterrupted render. Afterwards a
/// duplicate upload of a merged unit is answered "duplicate" and changes no
/// byte of the store.
#[test]
fn killed_coordinator_and_worker_resume_to_the_same_movie() {
    let dir = temp_dir("kill");
    let data = dir.join("data");
    let port = free_port();
    let ttl = ["--lease-ttl-s", "1"];
    let mut coordinator = start_coordinator(port, &data, &ttl);
    let mut workers: Vec<Proc> = (0..2).map(|_| start_worker(port)).collect();
    let job = submit(port, BIGGER);

    let progressed = |n: u64| {
        let started = Instant::now();
        loop {
            let s = status(port, &job);
            if s["units_done"].as_u64().unwrap_or(0) >= n {
                return s;
            }
            assert!(started.elapsed() < Duration::from_secs(120), "stuck: {s}");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let before = progressed(10);
    assert_ne!(before["phase"], "done", "the job finished before the kill; make it bigger");
    coordinator.0.kill().expect("SIGKILL coordinator");
    coordinator.0.wait().expect("reap");
    eprintln!("killed the coordinator at {}/{} units", before["units_done"], before["units_total"]);
    std::thread::sleep(Duration::from_millis(300)); // workers now fail and back off
    let _restarted = start_coordinator(port, &data, &ttl);
    let after = progressed(before["units_done"].as_u64().unwrap_or(0) + 10);
    // A worker is always mid-unit here (units are traced back to back).
    let mut victim = workers.remove(0);
    victim.0.kill().expect("SIGKILL worker");
    victim.0.wait().expect("reap");
    eprintln!("killed a worker at {}/{} units", after["units_done"], after["units_total"]);
    wait_done(port, &job, Duration::from_secs(180));
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, BIGGER));

    // A duplicate upload of unit 0: render it here, upload, nothing changes.
    let snapshot = snapshot_dir(&data);
    let spec: lux_common::job::JobSpec =
        serde_json::from_slice(&client(port).get(&format!("/v1/jobs/{job}/spec")).expect("spec").body).expect("json");
    let valid = spec.validate().expect("valid");
    let unit = valid.units()[0];
    let hist = lux_common::render::render_unit(&valid.scene, &valid.settings, &unit).expect("render");
    let info = lux_common::chunk::ChunkInfo {
        job_id: job.clone(),
        unit,
        frame_width: valid.settings.width(),
        frame_height: valid.settings.height(),
        bins: valid.settings.bins().count(),
    };
    let bytes = lux_common::chunk::encode_chunk(&hist, &info, 60).expect("encode");
    let answer = client(port).put_bytes(&format!("/v1/jobs/{job}/units/0"), &bytes).expect("upload");
    assert_eq!(answer.status, 200);
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&answer.body).expect("json")["status"], "duplicate");
    assert_eq!(snapshot_dir(&data), snapshot, "a duplicate upload changed the store");
    let _ = std::fs::remove_dir_all(&dir);
}

/// (relative path, contents) of every file under `dir`, sorted. A symbolic
/// link is recorded as its target and not followed.
pub fn snapshot_dir(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<(String, Vec<u8>)>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.filter_map(|e| e.ok()) {
            let p = e.path();
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).expect("under root").to_string_lossy().into_owned();
                let contents = if kind.is_symlink() {
                    format!("symlink -> {}", std::fs::read_link(&p).unwrap_or_default().display()).into_bytes()
                } else {
                    std::fs::read(&p).unwrap_or_default()
                };
                out.push((rel, contents));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn sigterm(child: &std::process::Child) {
    let status = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().expect("kill");
    assert!(status.success());
}

fn exit_within(child: &mut std::process::Child, limit: Duration) -> std::process::ExitStatus {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        assert!(started.elapsed() < limit, "did not exit within {limit:?} of SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGTERM: an idle worker and the coordinator both exit promptly and with
/// status 0 (graceful shutdown, not a crash).
#[test]
fn sigterm_stops_worker_and_coordinator_cleanly() {
    let dir = temp_dir("sigterm");
    let port = free_port();
    let mut coordinator = start_coordinator(port, &dir.join("data"), &[]);
    let mut worker = start_worker(port);
    std::thread::sleep(Duration::from_millis(300)); // the worker is polling
    sigterm(&worker.0);
    assert!(exit_within(&mut worker.0, Duration::from_secs(10)).success());
    sigterm(&coordinator.0);
    assert!(exit_within(&mut coordinator.0, Duration::from_secs(10)).success());
    let _ = std::fs::remove_dir_all(&dir);
}
