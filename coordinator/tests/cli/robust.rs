//! A bad job or a wrong deployment never takes the cluster down (RELIABILITY.md,
//! "Faults"): jobs too big for a unit's memory or for the disk are refused with
//! the numbers, units go only to workers they fit, a unit that kills its
//! workers is quarantined while the queue moves on, and a store has one owner.

use crate::local_render::SMALL;
use crate::support::*;
use lux_api::error_text;
use std::os::unix::process::ExitStatusExt;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// `lux submit` of `flags` to the coordinator on `port`.
fn submit_output(port: u16, flags: &[&str]) -> std::process::Output {
    lux()
        .arg("submit")
        .args(flags)
        .args(["--coordinator", &format!("http://127.0.0.1:{port}")])
        .output()
        .expect("lux submit")
}

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn metric(port: u16, line_prefix: &str) -> f64 {
    let text = String::from_utf8(client(port).get("/metrics").expect("metrics").body).expect("utf8");
    text.lines()
        .find_map(|l| l.strip_prefix(line_prefix))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {line_prefix} in /metrics:\n{text}"))
}

/// Jobs of 1 000 000 bins (the documented maximum): refused before anything is traced or
/// stored, with exit status 2 and the numbers; no job exists afterwards.
#[test]
fn a_million_bin_job_is_refused_at_submit_and_by_render_with_the_numbers() {
    let dir = temp_dir("million-bins");
    let data = dir.join("data");
    let port = free_port();
    let _coordinator = start_coordinator(port, &data, &[]);
    let output = submit_output(port, &["--width", "128", "--height", "128", "--bins", "1000000"]);
    let message = stderr(&output);
    eprintln!("lux submit: {:?}\n{message}", output.status);
    assert_eq!(output.status.code(), Some(2), "{message}");
    assert!(message.contains("a unit needs 183.1 GiB of memory (4096-pixel tile × 1000000 bins"), "{message}");
    assert!(message.contains("over the per-unit budget of 1.0 GiB: use --tile 4"), "{message}");
    // The disk clause depends on this machine's free space; the 65536 × 65536 test covers it.
    assert_eq!(client(port).jobs().expect("jobs").len(), 0, "a refused job is not stored");
    assert!(std::fs::read_dir(data.join("jobs")).expect("jobs dir").next().is_none());

    let out = dir.join("out");
    #[rustfmt::skip]
    let output = lux().args(["--width", "64", "--height", "64", "--spp", "1", "--bins", "1000000", "--no-video", "--quiet", "--out"]).arg(&out).output().expect("lux render");
    let message = stderr(&output);
    eprintln!("lux render: {:?}\n{message}", output.status);
    assert_eq!(output.status.code(), Some(2), "an error with exit 2, never an abort: {message}");
    assert!(message.contains("a unit needs 183.1 GiB of memory (4096-pixel tile × 1000000 bins"), "{message}");
    assert!(!out.exists(), "nothing is written for a refused render");
    let _ = std::fs::remove_dir_all(&dir);
}

/// 65536 × 65536 needs tens of TiB of accumulators: refused, naming the disk.
#[test]
fn a_65536_square_job_is_refused_with_the_disk_it_would_need() {
    let dir = temp_dir("huge-frame");
    let port = free_port();
    let _coordinator = start_coordinator(port, &dir.join("data"), &[]);
    let output = submit_output(port, &["--width", "65536", "--height", "65536"]);
    let message = stderr(&output);
    eprintln!("lux submit: {:?}\n{message}", output.status);
    assert_eq!(output.status.code(), Some(2), "{message}");
    assert!(
        message.contains(
            "the store needs up to 28.1 TiB of disk for its accumulators and kept uploads (and the outputs up to 11.8 TiB"
        ),
        "{message}"
    );
    assert!(message.contains("free"), "{message}");
    assert_eq!(client(port).jobs().expect("jobs").len(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Units go only to workers they fit: a worker that states less memory than
/// a unit needs gets nothing (204), one that states enough (or nothing, as
/// older workers do) gets the unit. A worker that gives its lease back
/// (`/fail`) frees the unit at once, and three distinct ones fail the job.
#[test]
fn units_go_only_to_workers_they_fit_and_given_back_leases_count_as_losses() {
    let dir = temp_dir("fit");
    let port = free_port();
    let _coordinator = start_coordinator(port, &dir.join("data"), &["--quarantine-after", "3"]);
    // 48 × 36 pixels in one tile, 60 bins: the unit needs 48·36·60·24·2 = 4 976 640 bytes.
    let job = crate::cluster::submit(
        port,
        &["--width", "48", "--height", "36", "--tile", "64", "--spp", "1", "--bins", "60"],
    );
    let c = client(port);
    let lease = |body: serde_json::Value| c.post_json("/v1/leases", &body).expect("lease");
    let small = lease(serde_json::json!({"worker": "small", "memory_bytes": 4_976_639, "threads": 1}));
    assert_eq!(small.status, 204, "a unit that does not fit is not leased: {}", error_text(&small));
    for (attempt, worker) in ["w1", "w2", "w3"].iter().enumerate() {
        let body = if attempt == 0 {
            serde_json::json!({"worker": worker}) // an older worker states nothing
        } else {
            serde_json::json!({"worker": worker, "memory_bytes": 4_976_640u64})
        };
        let a = lease(body);
        assert_eq!(a.status, 200, "{}", error_text(&a));
        let grant: serde_json::Value = serde_json::from_slice(&a.body).expect("grant");
        assert_eq!(grant["unit"]["index"], 0);
        let fail = c
            .post_json(
                &format!("/v1/leases/{}/fail", grant["lease_id"].as_str().expect("id")),
                &serde_json::json!({"reason": "cannot allocate the tile histogram"}),
            )
            .expect("fail");
        assert_eq!(fail.status, 204, "{}", error_text(&fail));
    }
    let s = status(port, &job);
    assert_eq!(s["phase"], "failed", "{s}");
    let error = s["error"].as_str().expect("error");
    assert!(error.starts_with("unit 0 was lost by 3 workers"), "{error}");
    assert!(error.contains("last worker w3"), "{error}");
    assert_eq!(lease(serde_json::json!({"worker": "w4"})).status, 204, "a failed job leases nothing");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A worker process with the test-only crash switch for `job`: it aborts mid-trace on that job's units.
fn start_crashing_worker(port: u16, job: &str) -> Proc {
    Proc(
        lux()
            .args([
                "worker",
                "--coordinator",
                &format!("http://127.0.0.1:{port}"),
                "--threads",
                "1",
                "--max-backoff-s",
                "0.2",
            ])
            .env(lux_worker::TEST_CRASH_ON_JOB_ENV, job)
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn worker"),
    )
}

/// A job whose unit kills every worker that traces it (SIGABRT mid-trace,
/// as an allocation abort would), with workers restarted after each crash as
/// compose or Kubernetes would: after 3 deaths the unit is quarantined, the
/// job fails with the reason (status, metrics), the job queued behind it
/// finishes on the same restarted workers, and a coordinator restart keeps
/// the job failed.
#[test]
fn a_unit_that_kills_its_workers_is_quarantined_and_the_job_behind_it_finishes() {
    let dir = temp_dir("quarantine");
    let data = dir.join("data");
    let port = free_port();
    let flags = ["--lease-ttl-s", "1", "--quarantine-after", "3"];
    let mut coordinator = start_coordinator(port, &data, &flags);
    let deadly = crate::cluster::submit(
        port,
        &["--width", "16", "--height", "16", "--tile", "16", "--spp", "1", "--bins", "10"],
    );
    let behind = crate::cluster::submit(port, SMALL);
    let started = Instant::now();
    let mut deaths = Vec::new();
    // Two worker slots, each restarted whenever its process dies.
    let mut slots: Vec<Proc> = (0..2).map(|_| start_crashing_worker(port, &deadly)).collect();
    loop {
        for slot in &mut slots {
            if let Some(exit) = slot.0.try_wait().expect("try_wait") {
                deaths.push(exit);
                *slot = start_crashing_worker(port, &deadly);
            }
        }
        let s = status(port, &behind);
        if status(port, &deadly)["phase"] == "failed" && s["phase"] == "done" {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(90), "not quarantined in 90 s: {deaths:?} {s}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let elapsed = started.elapsed().as_secs_f64();
    drop(slots);
    let s = status(port, &deadly);
    eprintln!("after {elapsed:.1} s and {} worker deaths ({deaths:?}): {s}", deaths.len());
    assert!(deaths.len() >= 3, "{deaths:?}");
    assert!(deaths.iter().all(|d| d.signal() == Some(6)), "each death is the abort: {deaths:?}");
    let error = s["error"].as_str().expect("error");
    assert!(error.starts_with("unit 0 was lost by 3 workers"), "{error}");
    assert_eq!(s["units_done"], 0);
    assert_eq!(metric(port, "lux_units_quarantined_total "), 1.0);
    assert_eq!(metric(port, "lux_jobs{phase=\"failed\"} "), 1.0);
    assert_eq!(metric(port, "lux_jobs{phase=\"done\"} "), 1.0);
    assert_each_unit_merged_once(&data, &behind, 36, 9);

    coordinator.0.kill().expect("SIGKILL");
    coordinator.0.wait().expect("reap");
    coordinator = start_coordinator(port, &data, &flags);
    let again = status(port, &deadly);
    assert_eq!(again["phase"], "failed", "the failure survives a restart: {again}");
    assert_eq!(again["error"], s["error"]);
    assert_eq!(status(port, &behind)["phase"], "done");
    drop(coordinator);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `lux serve` on `data` and `port`, expected to refuse; its exit status and stderr.
fn refused_serve(port: u16, data: &std::path::Path) -> std::process::Output {
    let child = lux()
        .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--data"])
        .arg(data)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait_with_timeout(child, Duration::from_secs(20))
}

fn wait_with_timeout(mut child: std::process::Child, timeout: Duration) -> std::process::Output {
    let started = Instant::now();
    while child.try_wait().expect("try_wait").is_none() {
        if started.elapsed() > timeout {
            let _ = child.kill();
            panic!("the second process did not refuse within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

/// One store, one owner: a second `lux serve` on a data directory in use,
/// and a second `lux render` into an output in use, refuse to start and
/// name the holder; once the holder is SIGKILLed the next one starts at once.
#[test]
fn a_second_owner_of_a_store_is_refused_and_a_killed_owner_never_blocks_a_restart() {
    let dir = temp_dir("one-owner");
    let data = dir.join("data");
    let port = free_port();
    let mut first = start_coordinator(port, &data, &[]);
    let output = refused_serve(free_port(), &data);
    let message = stderr(&output);
    eprintln!("second lux serve: {:?}\n{message}", output.status);
    assert!(!output.status.success());
    assert!(message.contains(&format!("is in use by lux serve (pid {}, host ", first.0.id())), "{message}");
    assert!(message.contains(", since 20"), "{message}");
    first.0.kill().expect("SIGKILL");
    first.0.wait().expect("reap");
    let restarted_at = Instant::now();
    let second = start_coordinator(port, &data, &[]);
    eprintln!("restart after SIGKILL listening in {:.2} s", restarted_at.elapsed().as_secs_f64());
    drop(second);

    // The same for `lux render` and its OUT/.lux-store: a render long enough to be caught running.
    let out = dir.join("out");
    #[rustfmt::skip]
    let slow = ["--width", "48", "--height", "36", "--tile", "16", "--spp", "256", "--batch-spp", "1", "--bins", "60", "--dt-ps", "100", "--no-video", "--quiet", "--threads", "1"];
    let mut render = Proc(lux().args(slow).arg("--out").arg(&out).stderr(Stdio::null()).spawn().expect("render"));
    let lock = out.join(".lux-store").join(".lux-lock");
    let started = Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|s| s.ends_with('\n')) {
        assert!(started.elapsed() < Duration::from_secs(30), "the render never locked its store");
        std::thread::sleep(Duration::from_millis(10));
    }
    let child = lux().args(slow).arg("--out").arg(&out).stderr(Stdio::piped()).spawn().expect("second render");
    let output = wait_with_timeout(child, Duration::from_secs(20));
    let message = stderr(&output);
    eprintln!("second lux render: {:?}\n{message}", output.status);
    assert!(!output.status.success());
    assert!(message.contains(&format!("is in use by lux render (pid {}, host ", render.0.id())), "{message}");
    render.0.kill().expect("SIGKILL");
    render.0.wait().expect("reap");
    // The next render starts at once (and resumes the killed one's units); stopped once it holds the lock.
    let mut next = Proc(lux().args(slow).arg("--out").arg(&out).stderr(Stdio::null()).spawn().expect("next render"));
    let pid = next.0.id();
    let started = Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|s| s.contains(&format!("(pid {pid},"))) {
        assert!(next.0.try_wait().expect("try_wait").is_none(), "the next render exited instead of taking the lock");
        assert!(started.elapsed() < Duration::from_secs(30), "the next render never took the lock");
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("next render held the lock {:.2} s after the SIGKILL", started.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same with real worker processes: a worker stating 1 MiB (`--memory-mib 1`)
/// never takes a unit that needs 4.7 MiB, and the job waits, rendering
/// nothing, until a worker with room (`--memory-mib 8`) takes it and finishes.
#[test]
fn a_worker_without_room_for_a_unit_never_takes_it() {
    let dir = temp_dir("fit-processes");
    let data = dir.join("data");
    let port = free_port();
    let _coordinator = start_coordinator(port, &data, &[]);
    let job = crate::cluster::submit(
        port,
        &["--width", "48", "--height", "36", "--tile", "64", "--spp", "2", "--batch-spp", "1", "--bins", "60"],
    );
    let small = start_worker_with(port, &["--memory-mib", "1", "--max-backoff-s", "0.1"]);
    std::thread::sleep(Duration::from_secs(2));
    let s = status(port, &job);
    assert_eq!((s["units_done"].as_u64(), s["phase"].as_str()), (Some(0), Some("rendering")), "{s}");
    assert_eq!(metric(port, "lux_leases_granted_total "), 0.0, "the small worker was leased a unit it has no room for");
    let _big = start_worker_with(port, &["--memory-mib", "8", "--max-backoff-s", "0.1"]);
    wait_done(port, &job, Duration::from_secs(60));
    assert_each_unit_merged_once(&data, &job, 2, 1);
    drop(small);
    let _ = std::fs::remove_dir_all(&dir);
}
