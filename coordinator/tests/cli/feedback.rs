//! What a new user is told: a dark scene refused with the reason, a resumed run's summary, the logging variable, the services' info logs.

use crate::http::{TestServer, rejected};
use crate::support::*;
use lux_coordinator::service::ServerConfig;
use std::process::Stdio;
use std::time::Duration;

#[rustfmt::skip]
const TINY: &[&str] = &["--width", "32", "--height", "32", "--tile", "16", "--spp", "10", "--batch-spp", "2", "--bins", "8", "--dt-ps", "500", "--no-video", "--quiet"];

fn dark_scene() -> serde_json::Value {
    serde_json::json!({
        "camera": { "look_from": [0, 0.27, 0.85], "look_at": [0, 0.27, 0], "up": [0, 1, 0], "vfov_deg": 40 },
        "objects": [
            { "shape": { "type": "quad", "corner": [-1, 0, -1], "edge_u": [0, 0, 2], "edge_v": [2, 0, 0] },
              "material": { "type": "lambertian", "albedo": [0.8, 0.8, 0.8] } },
            { "shape": { "type": "sphere", "center": [0, 0.5, 0], "radius": 0.05 },
              "material": { "type": "emitter", "radiance": [0, 0, 0] } }
        ]
    })
}

/// A scene whose only emitter is black renders 200 black frames: `lux
/// render` and the API refuse it, saying why, and write nothing.
#[test]
fn a_scene_without_light_is_refused_with_the_reason() {
    let dir = temp_dir("feedback-dark");
    let scene = dir.join("dark.json");
    std::fs::write(&scene, dark_scene().to_string()).expect("scene");
    let out = dir.join("out");
    let run = lux().args(TINY).arg("--scene").arg(&scene).arg("--out").arg(&out).output().expect("lux");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{stderr}");
    assert!(stderr.contains("no emitter with radiance > 0"), "{stderr}");
    assert_eq!(count_files(&out, "png"), 0);
    let s = TestServer::start("feedback-dark-http", ServerConfig::default());
    rejected(&s, 422, "no emitter", || {
        s.client(None).post_json("/v1/jobs", &serde_json::json!({ "scene": dark_scene() })).expect("send")
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// Run again on a finished render whose store was kept, nothing is traced:
/// the summary says so instead of "0.00 M camera paths/s".
#[test]
fn a_fully_resumed_run_reports_no_rate() {
    let dir = temp_dir("feedback-resumed");
    let out = dir.join("out");
    let first = lux().args(TINY).arg("--keep-store").arg("--out").arg(&out).output().expect("lux");
    assert!(first.status.success());
    assert!(String::from_utf8_lossy(&first.stderr).contains("M camera paths/s"));
    assert!(out.join(".lux-store").is_dir(), "--keep-store keeps the store");
    let again = lux().args(TINY).arg("--out").arg(&out).output().expect("lux");
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert!(stderr.contains("nothing left to trace") && !stderr.contains("M camera paths/s"), "{stderr}");
    assert!(stderr.contains("removed the store"), "{stderr}");
    assert!(!out.join(".lux-store").exists(), "a finished render removes its store");
    assert!(out.join("render.json").exists() && count_files(&out.join("frames"), "png") == 8);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn help_documents_the_log_variable() {
    for args in [&["--help"][..], &["serve", "--help"], &["worker", "--help"]] {
        let help = lux().args(args).output().expect("lux --help");
        assert!(String::from_utf8_lossy(&help.stdout).contains("LUX_LOG"), "lux {args:?}");
    }
}

/// With LUX_LOG unset, the coordinator logs a job's start, its progress
/// and its end, and the worker each unit with its job and rate.
#[test]
fn the_services_log_jobs_and_units_at_info() {
    let dir = temp_dir("feedback-logs");
    let port = free_port();
    let mut coordinator = lux()
        .env_remove("LUX_LOG")
        .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--data"])
        .arg(dir.join("data"))
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator");
    let coordinator_log = collect_stderr(&mut coordinator);
    let _coordinator = Proc(coordinator);
    let up = std::time::Instant::now();
    while client(port).health().is_err() {
        assert!(up.elapsed() < Duration::from_secs(30), "coordinator did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut worker = lux()
        .env_remove("LUX_LOG")
        .args(["worker", "--coordinator", &format!("http://127.0.0.1:{port}"), "--threads", "1"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("worker");
    let worker_log = collect_stderr(&mut worker);
    let _worker = Proc(worker);
    let job = crate::cluster::submit(port, TINY);
    wait_done(port, &job, Duration::from_secs(120));
    let has = |log: &std::sync::Mutex<Vec<String>>, needles: &[&str]| {
        log.lock().expect("lock").iter().any(|l| needles.iter().all(|n| l.contains(n)))
    };
    let waited = std::time::Instant::now();
    while !has(&coordinator_log, &["job finalised"]) && waited.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for needles in [&["job submitted", &job][..], &["50 % merged", &job], &["job finalised", &job]] {
        assert!(has(&coordinator_log, needles), "{needles:?} not in {:?}", coordinator_log.lock().expect("lock"));
    }
    assert!(has(&worker_log, &["unit traced", &job, "paths_per_second"]), "{:?}", worker_log.lock().expect("lock"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A real SIGINT mid-render: `lux render` says how many units it kept and
/// how to resume, exits 130, and writes no outputs. Its volume is merged in
/// memory (one shard), so nothing is in the store until it stops: what it
/// kept is what it wrote then (resuming from it: local_render.rs).
#[test]
fn ctrl_c_on_render_says_what_was_kept_and_exits_130() {
    #[rustfmt::skip]
    let flags: &[&str] = &["--width", "64", "--height", "48", "--tile", "16", "--spp", "400", "--batch-spp", "1", "--bins", "8", "--dt-ps", "500", "--threads", "1", "--no-video", "--quiet"];
    let dir = temp_dir("feedback-sigint");
    let out = dir.join("out");
    let child = lux()
        .args(flags)
        .arg("--out")
        .arg(&out)
        .env("LUX_LOG", "lux_coordinator::local=debug")
        .stderr(Stdio::piped())
        .spawn()
        .expect("lux render");
    let mut child = Proc(child);
    let lines = collect_stderr(&mut child.0);
    wait_for_lines(&mut child.0, &lines, "unit merged in memory", 1);
    sigint(child.0.id());
    let output = child.0.wait().expect("exit");
    let line = line_starting(&lines, "interrupted: ");
    assert_eq!(output.code(), Some(130), "{:?}", lines.lock());
    assert!(line.ends_with(" of 4800 units kept; run the same command again to resume"), "{line}");
    let kept = units_kept(&line);
    assert!(kept > 0 && kept < 4800, "{line}");
    assert!(count_files(&out.join(".lux-store"), "acc") > 0, "the kept units were not written");
    assert_eq!(count_files(&out, "png"), 0, "an interrupted render writes no outputs");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A done one-unit job on `s`.
fn done_job(s: &TestServer) -> String {
    let mut spec = lux_common::job::JobSpec { tile: 16, ..Default::default() };
    spec.settings.width = 16;
    spec.settings.height = 16;
    spec.settings.spp = 1;
    spec.settings.bins = 4;
    let job = s.submit(&spec, None);
    let unit = spec.validate().expect("valid").units()[0];
    let valid = spec.validate().expect("valid");
    let hist = lux_common::render::render_unit(&valid.scene, &valid.settings, &unit).expect("render");
    let info = lux_common::chunk::ChunkInfo { job_id: job.clone(), unit, frame_width: 16, frame_height: 16, bins: 4 };
    let chunk = lux_common::chunk::encode_chunk(&hist, &info, 4).expect("encode");
    assert_eq!(s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &chunk).expect("upload").status, 200);
    let started = std::time::Instant::now();
    while s.client(None).job(&job).expect("status").phase != lux_api::wire::Phase::Done {
        assert!(started.elapsed() < Duration::from_secs(60), "job {job} not done");
        std::thread::sleep(Duration::from_millis(50));
    }
    job
}

/// `lux fetch` into a folder holding another render's outputs (a finished
/// local render's render.json, or frames of an unfinished one) is refused
/// and changes nothing; `--force` replaces them; fetching the same job
/// again is fine.
#[test]
fn fetch_refuses_a_folder_holding_another_render() {
    let s = TestServer::start("feedback-fetch", ServerConfig::default());
    let job = done_job(&s);
    let dir = temp_dir("feedback-fetch-out");
    let fetch = |out: &std::path::Path, force: bool| {
        let mut c = lux();
        c.args(["fetch", &job, "--coordinator", &s.base, "--out"]).arg(out);
        if force {
            c.arg("--force");
        }
        c.output().expect("lux fetch")
    };
    let other = dir.join("other");
    std::fs::create_dir_all(&other).expect("dir");
    std::fs::write(other.join("render.json"), r#"{"job_id": "0123456789abcdef"}"#).expect("write");
    let refused = fetch(&other, false);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{stderr}");
    assert!(stderr.contains("another render (job 0123456789abcdef)") && stderr.contains("--force"), "{stderr}");
    assert_eq!(std::fs::read_to_string(other.join("render.json")).expect("read"), r#"{"job_id": "0123456789abcdef"}"#);
    let unfinished = dir.join("unfinished");
    std::fs::create_dir_all(unfinished.join("frames")).expect("dir");
    assert!(!fetch(&unfinished, false).status.success());
    assert!(fetch(&other, true).status.success());
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(other.join("render.json")).expect("read")).expect("json");
    assert_eq!(record["job_id"], job.as_str());
    assert!(fetch(&other, false).status.success(), "the same job again");
    assert!(fetch(&dir.join("fresh"), false).status.success());
    let _ = std::fs::remove_dir_all(&dir);
}
