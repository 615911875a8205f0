//! Job management: restart, delete, priorities and re-submission, over HTTP and from the `lux` commands.

use crate::http::{TestServer, chunk_for, rejected};
use crate::support::lux;
use lux_api::error_text;
use lux_api::wire::{JobStatus, LeaseGrant, LeaseRequest, Phase};
use lux_common::job::JobSpec;
use lux_coordinator::service::ServerConfig;
use lux_coordinator::state::{Coordinator, CoordinatorConfig, OpError, Registry};
use lux_coordinator::store::Store;
use std::io::BufRead;
use std::time::Duration;

fn status(s: &TestServer, job: &str) -> JobStatus {
    s.client(None).job(job).expect("status")
}

fn upload(s: &TestServer, spec: &JobSpec, job: &str, unit: usize) -> u16 {
    let unit = spec.validate().expect("valid").units()[unit];
    let chunk = chunk_for(spec, job, unit, 20);
    s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/{}", unit.index), &chunk).expect("upload").status
}

fn wait_for(s: &TestServer, job: &str, phase: Phase) -> JobStatus {
    for _ in 0..1200 {
        let st = status(s, job);
        if st.phase == phase {
            return st;
        }
        assert!(!matches!(st.phase, Phase::Failed | Phase::Cancelled), "job {job} is {}: {:?}", st.phase, st.error);
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("job {job} did not become {phase} in 60 s");
}

/// A cancelled job restarts with the units merged before the cancel, takes
/// uploads again and finishes; a rendering job cannot be restarted, and the
/// refusal names the phases as the API does.
#[test]
fn restart_keeps_merged_units_and_the_job_finishes() {
    let s = TestServer::start("jobs-restart", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    assert_eq!(upload(&s, &spec, &job, 0), 200);
    assert_eq!(upload(&s, &spec, &job, 1), 200);
    rejected(&s, 409, "is rendering; only a cancelled or failed job", || {
        s.client(None).post_json(&format!("/v1/jobs/{job}/restart"), &serde_json::json!({})).expect("send")
    });
    assert_eq!(s.client(None).cancel(&job).expect("cancel").phase, Phase::Cancelled);
    assert_eq!(upload(&s, &spec, &job, 2), 409, "a cancelled job takes no uploads");
    let restarted = s.client(None).restart(&job).expect("restart");
    assert_eq!((restarted.phase, restarted.units_done), (Phase::Rendering, 2), "{restarted:?}");
    assert!(!s.data.join("jobs").join(&job).join("cancelled").exists());
    let total = restarted.units_total;
    for unit in 2..total {
        assert_eq!(upload(&s, &spec, &job, unit), 200, "unit {unit}");
    }
    let done = wait_for(&s, &job, Phase::Done);
    assert_eq!(done.units_done, total);
    rejected(&s, 409, "is done", || {
        s.client(None).post_json(&format!("/v1/jobs/{job}/restart"), &serde_json::json!({})).expect("send")
    });
}

/// Re-submitting a cancelled job renders it again (it used to answer with
/// the cancelled job, which `lux wait` then reported as "cancelled: null").
#[test]
fn resubmitting_a_cancelled_job_restarts_it() {
    let s = TestServer::start("jobs-resubmit", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    assert_eq!(upload(&s, &spec, &job, 0), 200);
    s.client(None).cancel(&job).expect("cancel");
    let again = s.client(None).post_json("/v1/jobs", &spec).expect("submit");
    assert_eq!(again.status, 200, "{}", error_text(&again));
    let again: JobStatus = serde_json::from_slice(&again.body).expect("json");
    assert_eq!((again.id.as_str(), again.phase, again.units_done), (job.as_str(), Phase::Rendering, 1));
}

fn spec_with_seed(seed: u64) -> JobSpec {
    let mut spec = JobSpec { tile: 16, batch_spp: Some(2), ..Default::default() };
    spec.settings.width = 48;
    spec.settings.height = 36;
    spec.settings.spp = 4;
    spec.settings.bins = 20;
    spec.settings.dt_ps = 200.0;
    spec.settings.seed = seed;
    spec
}

fn submit_at(s: &TestServer, spec: &JobSpec, priority: i64) -> String {
    let a = s.client(None).post_json(&format!("/v1/jobs?priority={priority}"), spec).expect("submit");
    assert_eq!(a.status, 201, "{}", error_text(&a));
    serde_json::from_slice::<JobStatus>(&a.body).expect("json").id
}

fn queue(s: &TestServer) -> Vec<(String, i64)> {
    s.client(None).jobs().expect("jobs").into_iter().map(|j| (j.id, j.priority)).collect()
}

fn leased_job(s: &TestServer) -> String {
    let grant: Option<LeaseGrant> =
        s.client(None).lease(&LeaseRequest { worker: "w".into(), memory_bytes: None, threads: None }).expect("lease");
    grant.expect("a unit").job_id
}

/// Higher priority is leased first, submission order within a priority; a
/// priority changed later moves the job, is kept in its record (a new
/// coordinator on the same data directory has the same queue), and does not
/// change the job's id; a restarted job keeps its place.
#[test]
fn priorities_order_the_queue_and_survive_restarts() {
    let s = TestServer::start("jobs-priority", ServerConfig::default());
    let low = submit_at(&s, &spec_with_seed(1), 0);
    let high = submit_at(&s, &spec_with_seed(2), 5);
    let high_later = submit_at(&s, &spec_with_seed(3), 5);
    assert_eq!(queue(&s), [(high.clone(), 5), (high_later.clone(), 5), (low.clone(), 0)]);
    assert_eq!(leased_job(&s), high);

    let moved = s.client(None).set_priority(&low, 9).expect("priority");
    assert_eq!((moved.id.as_str(), moved.priority), (low.as_str(), 9), "the id does not depend on the priority");
    assert_eq!(queue(&s), [(low.clone(), 9), (high.clone(), 5), (high_later.clone(), 5)]);
    assert_eq!(leased_job(&s), low);

    s.client(None).cancel(&high).expect("cancel");
    s.client(None).restart(&high).expect("restart");
    assert_eq!(queue(&s), [(low.clone(), 9), (high.clone(), 5), (high_later.clone(), 5)]);

    // Re-submitting with a priority changes the existing job's.
    let a = s.client(None).post_json("/v1/jobs?priority=-2", &spec_with_seed(2)).expect("resubmit");
    assert_eq!(a.status, 200, "{}", error_text(&a));
    assert_eq!(queue(&s), [(low.clone(), 9), (high_later.clone(), 5), (high.clone(), -2)]);

    let reopened = Registry::open(Store::open(&s.data).expect("store")).expect("registry");
    let order: Vec<(String, i64)> =
        reopened.list().iter().map(|j| (j.store.job.id.clone(), j.store.priority())).collect();
    assert_eq!(order, queue(&s));

    rejected(&s, 422, "priority", || {
        s.client(None)
            .post_json(&format!("/v1/jobs/{low}/priority"), &serde_json::json!({"priority": "high"}))
            .expect("send")
    });
    rejected(&s, 400, "priority", || {
        s.client(None).post_json("/v1/jobs?priority=x", &spec_with_seed(1)).expect("send")
    });
    rejected(&s, 404, "not found", || {
        s.client(None).post_json("/v1/jobs/abc123/priority", &serde_json::json!({"priority": 1})).expect("send")
    });
}

/// Deleting a job removes its whole directory and says how much it freed;
/// afterwards the job, its uploads and its leases are gone.
#[test]
fn delete_frees_the_store() {
    let s = TestServer::start("jobs-delete", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    assert_eq!(upload(&s, &spec, &job, 0), 200);
    let dir = s.data.join("jobs").join(&job);
    let held = lux_coordinator::store::disk_bytes(&dir);
    assert!(held > 0);
    let deleted = s.client(None).delete_job(&job).expect("delete");
    assert_eq!((deleted.id.as_str(), deleted.freed_bytes), (job.as_str(), held));
    assert!(!dir.exists(), "{} still exists", dir.display());
    rejected(&s, 404, "not found", || s.client(None).get(&format!("/v1/jobs/{job}")).expect("send"));
    assert_eq!(upload(&s, &spec, &job, 1), 404);
    assert_eq!(
        s.client(None).lease(&LeaseRequest { worker: "w".into(), memory_bytes: None, threads: None }).expect("lease"),
        None
    );
    rejected(&s, 404, "not found", || s.client(None).delete(&format!("/v1/jobs/{job}")).expect("send"));
}

/// A job whose units are all merged is finalising until its outputs are
/// written: a delete then is refused and leaves the store as it was.
#[test]
fn delete_is_refused_while_finalizing() {
    let dir = crate::support::temp_dir("jobs-delete-finalizing");
    let coordinator = Coordinator::new(
        Registry::open(Store::open(&dir).expect("store")).expect("registry"),
        CoordinatorConfig::default(),
    );
    let mut spec = JobSpec { tile: 16, ..Default::default() };
    spec.settings.width = 16;
    spec.settings.height = 16;
    spec.settings.spp = 1;
    spec.settings.bins = 4;
    let (entry, _) = coordinator.submit(&spec).expect("submit");
    let job = entry.store.job.id.clone();
    let unit = entry.store.units()[0];
    let hist =
        lux_common::render::render_unit(&entry.store.job.scene, &entry.store.job.settings, &unit).expect("render");
    let chunk = lux_common::chunk::encode_chunk(&hist, &entry.store.chunk_info(&unit), 4).expect("encode");
    let uploaded = coordinator.upload(&job, 0, &chunk, None).expect("upload");
    assert!(uploaded.completed.is_some());
    assert_eq!(entry.phase(), Phase::Finalizing);
    match coordinator.delete(&job) {
        Err(OpError::Conflict(m)) => assert!(m.contains("is finalizing"), "{m}"),
        other => panic!("delete while finalizing: {other:?}"),
    }
    assert!(dir.join("jobs").join(&job).join("job.json").exists());
    assert_eq!(coordinator.job(&job).expect("still there").phase, Phase::Finalizing);
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_lux(s: &TestServer, args: &[&str]) -> std::process::Output {
    lux().args(args).args(["--coordinator", &s.base]).output().expect("lux")
}

fn text(output: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr))
}

/// `lux jobs`, `priority`, `cancel`, `wait` on a cancelled job, `restart` and `delete`.
#[test]
fn the_job_commands() {
    let s = TestServer::start("jobs-cli", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    assert_eq!(upload(&s, &spec, &job, 0), 200);
    let out = run_lux(&s, &["priority", &job, "-3"]);
    assert!(out.status.success(), "{}", text(&out));
    let out = run_lux(&s, &["jobs"]);
    assert!(out.status.success(), "{}", text(&out));
    let line =
        String::from_utf8_lossy(&out.stdout).lines().find(|l| l.starts_with(&job)).expect("job listed").to_string();
    let fields: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(&fields[1..5], ["rendering", "-3", "5.6%", "1/18"], "{line}");
    assert!(run_lux(&s, &["cancel", &job]).status.success());
    let out = run_lux(&s, &["wait", &job]);
    assert!(!out.status.success());
    assert!(
        text(&out).contains(&format!("is cancelled; `lux restart {job}` renders it again from the 1 units")),
        "{}",
        text(&out)
    );
    let out = run_lux(&s, &["restart", &job]);
    assert!(text(&out).contains("rendering: 1/18 units kept"), "{}", text(&out));
    let out = run_lux(&s, &["delete", &job]);
    assert!(out.status.success() && text(&out).contains(&format!("deleted {job}")), "{}", text(&out));
    assert!(text(&run_lux(&s, &["jobs"])).contains("no jobs"));
}

/// Without a terminal `lux wait` prints a line with the progress (then one
/// every few seconds and at each phase change) and "done" at the end.
#[test]
fn wait_without_a_terminal_prints_progress_lines() {
    let s = TestServer::start("jobs-wait", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    assert_eq!(upload(&s, &spec, &job, 0), 200);
    let mut child = lux()
        .args(["wait", &job, "--coordinator", &s.base])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("lux wait");
    let mut stderr = std::io::BufReader::new(child.stderr.take().expect("stderr"));
    let mut first = String::new();
    stderr.read_line(&mut first).expect("a line");
    assert!(first.starts_with("rendering: 1/18 units (5.6 %), 0/4 spp"), "{first}");
    for unit in 1..18 {
        assert_eq!(upload(&s, &spec, &job, unit), 200);
    }
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).expect("rest");
    assert!(child.wait().expect("exit").success(), "{first}{rest}");
    assert!(rest.trim_end().ends_with(&format!("{job}: done")), "{rest}");
}

/// Retention deletes finished jobs older than the limit and nothing else:
/// with "now" a day ahead and one hour kept, the cancelled job goes and the
/// rendering one stays; with "now" as it is, nothing goes.
#[test]
fn retention_deletes_only_old_finished_jobs() {
    let dir = crate::support::temp_dir("jobs-retention");
    let coordinator = Coordinator::new(
        Registry::open(Store::open(&dir).expect("store")).expect("registry"),
        CoordinatorConfig::default(),
    );
    let (finished, _) = coordinator.submit(&spec_with_seed(1)).expect("submit");
    let (running, _) = coordinator.submit(&spec_with_seed(2)).expect("submit");
    let (finished, running) = (finished.store.job.id.clone(), running.store.job.id.clone());
    coordinator.cancel(&finished).expect("cancel");
    let hour = Duration::from_secs(3600);
    assert!(coordinator.expire(hour, std::time::SystemTime::now()).is_empty());
    let freed = coordinator.expire(hour, std::time::SystemTime::now() + 24 * hour);
    assert_eq!(freed.iter().map(|d| d.id.as_str()).collect::<Vec<_>>(), [finished.as_str()]);
    assert!(!dir.join("jobs").join(&finished).exists());
    assert_eq!(coordinator.job(&running).expect("kept").phase, Phase::Rendering);
    let _ = std::fs::remove_dir_all(&dir);
}
