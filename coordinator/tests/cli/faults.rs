//! Faults with real processes and real signals (RELIABILITY.md, "Faults"): the
//! coordinator SIGKILLed at seeded random points, workers killed and
//! restarted, workers that stall or upload late, a worker that uploads
//! garbage, and a full data disk. Each ends with the same movie as an
//! uninterrupted render and every unit merged exactly once.

use crate::cluster::{BIGGER, fetch, local_reference, submit};
use crate::support::*;
use lux_api::wire::{LeaseGrant, LeaseRequest};
use lux_api::{Client, error_text};
use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::job::JobSpec;
use lux_common::render::render_unit;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A larger job for the 20-kill soak: 12 tiles × 32 batches = 384 units.
#[rustfmt::skip]
pub const SOAK: &[&str] = &["--width", "64", "--height", "48", "--tile", "16", "--spp", "32", "--batch-spp", "1", "--bins", "60", "--dt-ps", "100", "--no-video", "--quiet"];

/// Workers poll quickly so a restarted coordinator gets them back at once.
const FAST_WORKER: &[&str] = &["--max-backoff-s", "0.2"];

/// `POST /v1/leases` as `worker`: the grant, or None on 204.
fn lease(c: &Client, worker: &str) -> Option<LeaseGrant> {
    let a = c.post_json("/v1/leases", &LeaseRequest::named(worker)).expect("lease request");
    match a.status {
        200 => Some(serde_json::from_slice(&a.body).expect("grant json")),
        204 => None,
        s => panic!("lease answered {s}: {}", error_text(&a)),
    }
}

/// The unit's chunk, traced here, exactly as a worker would upload it.
fn trace(c: &Client, grant: &LeaseGrant) -> Vec<u8> {
    let spec: JobSpec =
        serde_json::from_slice(&c.get(&format!("/v1/jobs/{}/spec", grant.job_id)).expect("spec").body).expect("json");
    let valid = spec.validate().expect("valid");
    let hist = render_unit(&valid.scene, &valid.settings, &grant.unit).expect("render");
    let info = ChunkInfo::for_unit(&grant.job_id, grant.unit, &valid.settings);
    encode_chunk(&hist, &info, grant.shard_bins).expect("encode")
}

/// Units present in every shard of the job, read from the data directory.
fn merged_units(data: &Path, job: &str) -> std::collections::BTreeSet<u32> {
    let mut shards = crate::support::units_by_shard(data, job).into_values();
    let first = shards.next().unwrap_or_default();
    shards.fold(first, |acc, s| acc.intersection(&s).copied().collect())
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let started = Instant::now();
    while !done() {
        assert!(started.elapsed() < timeout, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What a coordinator-kill soak did.
#[derive(Debug)]
pub struct SoakReport {
    pub kills: usize,
    /// Units merged on disk at each kill (read from the data directory while the coordinator was dead).
    pub merged_at_kill: Vec<usize>,
    pub units: usize,
}

/// SIGKILLs the coordinator `kills` times at seeded random points of a
/// render of `flags` (each after a random unit count, plus a random delay),
/// restarting it on the same data directory each time while two workers run
/// throughout; then checks the movie against the uninterrupted render and
/// that every unit is merged exactly once.
pub fn coordinator_kill_soak(name: &str, flags: &[&str], kills: usize, seed: u64) -> SoakReport {
    let dir = temp_dir(name);
    let data = dir.join("data");
    let port = free_port();
    let ttl = ["--lease-ttl-s", "2"];
    let mut rng = Rng(seed);
    let mut coordinator = start_coordinator(port, &data, &ttl);
    let _workers: Vec<Proc> = (0..2).map(|_| start_worker_with(port, FAST_WORKER)).collect();
    let job = submit(port, flags);
    let first = status(port, &job);
    let total = first["units_total"].as_u64().expect("units_total") as usize;
    // Kill points: one in each of `kills` equal stretches of [5, total - 15).
    let span = total.saturating_sub(20);
    assert!(span >= kills, "{total} units are too few for {kills} kills");
    let gap = span / kills;
    let mut merged_at_kill = Vec::new();
    for k in 0..kills {
        let target = 5 + k * gap + rng.range(0, gap as u64) as usize;
        let delay = Duration::from_millis(rng.range(0, 40));
        wait_for(&format!("{target} units before kill {}", k + 1), Duration::from_secs(180), || {
            status(port, &job)["units_done"].as_u64().unwrap_or(0) as usize >= target
        });
        std::thread::sleep(delay);
        coordinator.0.kill().expect("SIGKILL coordinator");
        coordinator.0.wait().expect("reap");
        // While it is dead, the disk says how far the render got: mid-render means units missing.
        let merged = merged_units(&data, &job).len();
        assert!(merged < total, "kill {} came after the last unit ({merged}/{total}); not mid-render", k + 1);
        eprintln!("kill {}/{kills}: coordinator SIGKILLed with {merged}/{total} units merged", k + 1);
        merged_at_kill.push(merged);
        coordinator = start_coordinator(port, &data, &ttl);
    }
    wait_done(port, &job, Duration::from_secs(600));
    let spec: JobSpec =
        serde_json::from_slice(&client(port).get(&format!("/v1/jobs/{job}/spec")).expect("spec").body).expect("json");
    let tiles = spec.validate().expect("valid").tile_count();
    assert_each_unit_merged_once(&data, &job, total as u32, tiles);
    let done = status(port, &job);
    assert_eq!(done["spp_done"], done["spp_total"], "{done}");
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, flags));
    drop(coordinator);
    let _ = std::fs::remove_dir_all(&dir);
    SoakReport { kills, merged_at_kill, units: total }
}

/// ARCHITECTURE.md invariant 3, short version of `scripts/soak-coordinator-kills.sh`:
/// three SIGKILLs of the coordinator at seeded random points.
#[test]
fn coordinator_killed_three_times_at_random_points_gives_the_same_movie() {
    let report = coordinator_kill_soak("soak3", BIGGER, 3, 0x5eed_0003);
    assert_eq!(report.merged_at_kill.len(), 3);
    assert!(report.merged_at_kill.windows(2).all(|w| w[0] <= w[1]), "progress went backwards: {report:?}");
}

/// The soak the script runs: `LUX_SOAK_KILLS` (default 20) kills, seed
/// `LUX_SOAK_SEED` (default 20261213), on a 384-unit job.
#[test]
#[ignore = "a few minutes; run scripts/soak-coordinator-kills.sh"]
fn soak_coordinator_kills() {
    let kills = std::env::var("LUX_SOAK_KILLS").ok().and_then(|v| v.parse().ok()).unwrap_or(20);
    let seed = std::env::var("LUX_SOAK_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(20261213);
    let started = Instant::now();
    let report = coordinator_kill_soak("soak", SOAK, kills, seed);
    println!(
        "SOAK PASSED: {} coordinator SIGKILLs survived, all mid-render (units merged at each kill: {:?} of {}); \
         seed {seed}; {:.1} s; final volume equals the uninterrupted render; every unit merged exactly once",
        report.kills,
        report.merged_at_kill,
        report.units,
        started.elapsed().as_secs_f64()
    );
}

/// Workers SIGKILLed and restarted at seeded random moments, a worker that
/// takes two leases and never heartbeats, and two that upload after their
/// lease expired (one after the unit was reassigned and merged, one racing
/// the reassignment): no unit lost, none merged twice, same movie.
#[test]
fn killed_stalled_and_late_workers_lose_nothing_and_merge_nothing_twice() {
    let dir = temp_dir("chaos");
    let data = dir.join("data");
    let port = free_port();
    // Kills are random, so two could land on workers re-tracing the unit the
    // staller lost: that unit would be quarantined (a unit lost by 3 workers
    // is one that kills them). This test is about losing nothing; the
    // quarantine has its own (robust.rs).
    let _coordinator = start_coordinator(port, &data, &["--lease-ttl-s", "1", "--quarantine-after", "8"]);
    let job = submit(port, BIGGER);
    let c = client(port);

    // Before any real worker: the staller takes units 0 and 1, the latecomers 2 and 3.
    let stalled: Vec<LeaseGrant> = (0..2).map(|_| lease(&c, "staller").expect("work")).collect();
    let late_after = lease(&c, "latecomer-after").expect("work");
    let late_racing = lease(&c, "latecomer-racing").expect("work");
    let units: Vec<u32> = [&stalled[0], &stalled[1], &late_after, &late_racing].iter().map(|g| g.unit.index).collect();
    assert_eq!(units, [0, 1, 2, 3], "leases go in plan order");
    let chunk_after = trace(&c, &late_after);
    let chunk_racing = trace(&c, &late_racing);

    let workers = Arc::new(Mutex::new((0..2).map(|_| start_worker_with(port, FAST_WORKER)).collect::<Vec<Proc>>()));
    let chaos = {
        let workers = workers.clone();
        std::thread::spawn(move || {
            let mut rng = Rng(0xc4a0_5eed);
            for _ in 0..6 {
                std::thread::sleep(Duration::from_millis(rng.range(200, 700)));
                let mut w = workers.lock().expect("lock");
                let victim = rng.range(0, w.len() as u64) as usize;
                let mut p = w.remove(victim);
                p.0.kill().expect("SIGKILL worker");
                p.0.wait().expect("reap");
                w.push(start_worker_with(port, FAST_WORKER));
            }
        })
    };

    // The racing latecomer uploads as soon as its lease has expired,
    // whether or not another worker has traced the unit by then.
    std::thread::sleep(Duration::from_millis(1300));
    let racing =
        c.put_bytes_as(&format!("/v1/jobs/{job}/units/3"), &chunk_racing, Some("latecomer-racing")).expect("put");
    assert_eq!(racing.status, 200, "a late upload of a valid chunk is accepted: {}", error_text(&racing));
    let racing_result = serde_json::from_slice::<serde_json::Value>(&racing.body).expect("json")["status"].clone();
    eprintln!("racing late upload of unit 3: {racing_result}");
    // The stalled worker's leases are gone.
    for g in &stalled {
        let a = c.post_json(&format!("/v1/leases/{}/heartbeat", g.lease_id), &serde_json::json!({})).expect("hb");
        assert_eq!(a.status, 404, "a lease without heartbeats outlived its ttl");
    }
    // The other latecomer waits until unit 2 was reassigned and merged by someone else.
    wait_for("unit 2 to be merged by another worker", Duration::from_secs(120), || {
        merged_units(&data, &job).contains(&2)
    });
    let after = c.put_bytes_as(&format!("/v1/jobs/{job}/units/2"), &chunk_after, Some("latecomer-after")).expect("put");
    assert_eq!(after.status, 200, "{}", error_text(&after));
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&after.body).expect("json")["status"], "duplicate");

    chaos.join().expect("chaos thread");
    wait_done(port, &job, Duration::from_secs(180));
    assert_each_unit_merged_once(&data, &job, 96, 12);
    let s = status(port, &job);
    assert_eq!(s["spp_done"], s["spp_total"], "{s}");
    let metrics = String::from_utf8(c.get("/metrics").expect("metrics").body).expect("utf8");
    let expired: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("lux_leases_expired_total "))
        .and_then(|v| v.parse().ok())
        .expect("expired counter");
    assert!(expired >= 4, "the stalled and late leases expired: {expired}");
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, BIGGER));
    drop(workers);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A worker whose uploads are garbage (422) is blocked for the job after
/// `--max-failures 3`; the job's status names it and the reason; its unit
/// goes to a real worker and the movie is the uninterrupted one.
#[test]
fn garbage_uploading_worker_is_blocked_and_its_unit_goes_elsewhere() {
    let dir = temp_dir("garbage");
    let data = dir.join("data");
    let port = free_port();
    let _coordinator = start_coordinator(port, &data, &["--max-failures", "3"]);
    let small = crate::local_render::SMALL;
    let job = submit(port, small);
    let c = client(port);
    let mut leased = Vec::new();
    for attempt in 1..=3 {
        let grant = lease(&c, "mallory").unwrap_or_else(|| panic!("mallory was refused before failure {attempt}"));
        leased.push(grant.unit.index);
        let path = format!("/v1/jobs/{job}/units/{}", grant.unit.index);
        let a = c.put_bytes_as(&path, b"not an EXR file at all", Some("mallory")).expect("put");
        assert_eq!(a.status, 422, "{}", error_text(&a));
        let s = status(port, &job);
        let blocked = s["blocked_workers"].as_array().expect("blocked_workers").len();
        assert_eq!(blocked, (attempt == 3) as usize, "after failure {attempt}: {s}");
    }
    assert_eq!(leased, [0, 0, 0], "a rejected upload frees the unit at once (no wait for the ttl)");
    assert!(lease(&c, "mallory").is_none(), "a blocked worker gets no more of this job's units");
    let s = status(port, &job);
    let blocked = &s["blocked_workers"][0];
    assert_eq!(blocked["worker"], "mallory", "{s}");
    assert_eq!(blocked["failures"], 3, "{s}");
    assert!(blocked["reason"].as_str().expect("reason").contains("chunk rejected"), "{s}");

    let _worker = start_worker_with(port, FAST_WORKER);
    wait_done(port, &job, Duration::from_secs(120));
    assert_each_unit_merged_once(&data, &job, 36, 9);
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, small));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The blocked-worker list lived only in memory: after a SIGKILL and a
/// restart of `lux serve` a blocked worker was trusted again and could send
/// `--max-failures` more garbage uploads. Now it is still blocked, with the
/// same failures and reason, and a worker with one rejected upload keeps its count.
#[test]
fn blocked_workers_stay_blocked_after_the_coordinator_is_killed() {
    let dir = temp_dir("blocked-restart");
    let data = dir.join("data");
    let port = free_port();
    let flags = ["--max-failures", "2"];
    let mut coordinator = start_coordinator(port, &data, &flags);
    let job = submit(port, crate::local_render::SMALL);
    let c = client(port);
    let garbage = |worker: &str| {
        let grant = lease(&c, worker).unwrap_or_else(|| panic!("{worker} was refused a lease"));
        let a = c
            .put_bytes_as(&format!("/v1/jobs/{job}/units/{}", grant.unit.index), b"garbage", Some(worker))
            .expect("put");
        assert_eq!(a.status, 422, "{}", error_text(&a));
    };
    garbage("mallory");
    garbage("mallory");
    garbage("flaky");
    let before = status(port, &job)["blocked_workers"].clone();
    assert_eq!(before.as_array().map(Vec::len), Some(1), "{before}");
    assert_eq!(before[0]["worker"], "mallory");

    coordinator.0.kill().expect("SIGKILL coordinator");
    coordinator.0.wait().expect("reap");
    coordinator = start_coordinator(port, &data, &flags);
    assert_eq!(status(port, &job)["blocked_workers"], before, "the same workers, failures and reasons");
    assert!(lease(&c, "mallory").is_none(), "a blocked worker gets no units after the restart");
    garbage("flaky");
    let after = status(port, &job)["blocked_workers"].clone();
    let names: Vec<&str> = after.as_array().expect("list").iter().filter_map(|b| b["worker"].as_str()).collect();
    assert_eq!(names, ["flaky", "mallory"], "flaky's first failure survived the restart: {after}");
    drop(coordinator);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A size-limited tmpfs mounted for the test, unmounted when dropped.
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    /// None when this process may not mount (not root, or no CAP_SYS_ADMIN).
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).expect("mount point");
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// Fills the file system under `dir` with `path` until a write fails with ENOSPC.
fn fill_disk(path: &Path) {
    use std::io::Write;
    let mut f = std::fs::File::create(path).expect("filler");
    let block = vec![0xa5u8; 4096];
    loop {
        match f.write_all(&block).and_then(|_| f.sync_all()) {
            Ok(()) => {}
            Err(e) if e.raw_os_error() == Some(28) => return,
            Err(e) => panic!("filling the disk: {e}"),
        }
    }
}

/// The data disk fills mid-render (a 24 MiB tmpfs filled to the last page):
/// uploads get 507 with a message saying so, the job shows phase `paused`
/// with the reason, no accumulator changes or breaks and no temporary file
/// is left; once the filler is deleted the job resumes by itself and the
/// movie equals the uninterrupted render. Needs root (to mount); without it
/// the test says so and does nothing.
#[test]
fn full_disk_pauses_the_job_and_it_resumes_when_space_is_freed() {
    let dir = temp_dir("diskfull");
    let Some(mount) = Tmpfs::mount(&dir.join("disk"), "24m") else {
        eprintln!("SKIPPED full_disk_pauses_the_job…: cannot mount a tmpfs here (needs root)");
        return;
    };
    let data = mount.0.join("data");
    let port = free_port();
    let _coordinator = start_coordinator(port, &data, &["--lease-ttl-s", "2"]);
    let job = submit(port, BIGGER);
    let c = client(port);
    let mut worker = Some(start_worker_with(port, FAST_WORKER));
    wait_for("a few merged units", Duration::from_secs(60), || status(port, &job)["units_done"].as_u64() >= Some(5));

    fill_disk(&mount.0.join("filler"));
    wait_for("the job to pause", Duration::from_secs(60), || status(port, &job)["phase"] == "paused");
    let s = status(port, &job);
    assert!(s["paused_reason"].as_str().expect("paused_reason").contains("disk is full"), "{s}");
    // Stop the worker (it would retry its upload) and look at the store at rest.
    drop(worker.take());
    let before = crate::cluster::snapshot_dir(&data);
    let merged = merged_units(&data, &job);
    // A missing unit whose tile already holds a unit, so its upload would
    // be kept beside it (or fold into its accumulators): every file there
    // must survive the refused write whole.
    let missing = (0..96u32).find(|u| !merged.contains(u) && merged.contains(&(u % 12))).expect("a missing unit");
    let spec: JobSpec =
        serde_json::from_slice(&c.get(&format!("/v1/jobs/{job}/spec")).expect("spec").body).expect("json");
    let unit = spec.validate().expect("valid").units()[missing as usize];
    let grant = LeaseGrant { lease_id: "none".into(), job_id: job.clone(), unit, shard_bins: 60, ttl_seconds: 1.0 };
    let chunk = trace(&c, &grant);
    let a = c.put_bytes(&format!("/v1/jobs/{job}/units/{missing}"), &chunk).expect("put");
    assert_eq!(a.status, 507, "{}", error_text(&a));
    assert!(error_text(&a).contains("disk is full"), "{}", error_text(&a));
    assert_eq!(crate::cluster::snapshot_dir(&data), before, "a refused upload changed the store");
    assert!(temp_files(&data).is_empty(), "temporary files left: {:?}", temp_files(&data));
    for ((shard, tile), _) in accumulator_units(&data, &job) {
        let bytes = std::fs::read(data.join("jobs").join(&job).join("acc").join(&shard).join(&tile)).expect("read");
        lux_coordinator::store::Accumulator::decode(&bytes).expect("every accumulator is whole");
    }
    assert_eq!(status(port, &job)["phase"], "paused");

    std::fs::remove_file(mount.0.join("filler")).expect("free the space");
    let a = c.put_bytes(&format!("/v1/jobs/{job}/units/{missing}"), &chunk).expect("put");
    assert_eq!(a.status, 200, "after freeing space: {}", error_text(&a));
    assert_eq!(status(port, &job)["phase"], "rendering", "one successful write resumes the job");
    worker = Some(start_worker_with(port, FAST_WORKER));
    wait_done(port, &job, Duration::from_secs(120));
    assert_each_unit_merged_once(&data, &job, 96, 12);
    assert!(temp_files(&data).is_empty());
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, BIGGER));
    drop(worker);
    drop(_coordinator);
    drop(mount);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A full data disk during finalisation failed the job ("finalisation
/// failed: … No space left on device") although its store was whole. Now:
/// a complete job whose finalisation meets a full disk (a 24 MiB tmpfs
/// filled to its last 64 KiB, then the coordinator restarted so it
/// finalises the job left complete) is `paused` with the reason, its
/// half-written outputs are removed and its accumulators kept whole; once
/// the filler is deleted it finalises by itself, reaching `done` with the
/// uninterrupted movie. Needs root (to mount); without it the test says so
/// and does nothing.
#[test]
fn full_disk_during_finalisation_pauses_the_job_and_it_finishes_when_space_is_freed() {
    let dir = temp_dir("diskfull-finalize");
    let Some(mount) = Tmpfs::mount(&dir.join("disk"), "24m") else {
        eprintln!("SKIPPED full_disk_during_finalisation…: cannot mount a tmpfs here (needs root)");
        return;
    };
    let data = mount.0.join("data");
    let port = free_port();
    let small = crate::local_render::SMALL;
    let mut coordinator = start_coordinator(port, &data, &[]);
    let job = submit(port, small);
    let worker = start_worker_with(port, FAST_WORKER);
    wait_done(port, &job, Duration::from_secs(120));
    drop(worker);
    coordinator.0.kill().expect("SIGKILL coordinator");
    coordinator.0.wait().expect("reap");
    // The job's outputs never happened: the next start finalises it again.
    let out = data.join("jobs").join(&job).join("out");
    std::fs::remove_dir_all(&out).expect("remove outputs");
    let filler = mount.0.join("filler");
    fill_disk(&filler);
    // Room for the lock file and little else: the outputs need far more.
    let filled = std::fs::metadata(&filler).expect("filler").len();
    std::fs::OpenOptions::new().write(true).open(&filler).expect("open").set_len(filled - 64 * 1024).expect("trim");
    let stored = crate::cluster::snapshot_dir(&data.join("jobs").join(&job).join("acc"));

    coordinator = start_coordinator(port, &data, &[]);
    wait_for("the job to pause", Duration::from_secs(60), || {
        let s = status(port, &job);
        assert_ne!(s["phase"], "failed", "a full disk during finalisation failed the job: {s}");
        s["phase"] == "paused"
    });
    let s = status(port, &job);
    assert_eq!(s["paused_reason"], "data disk full during finalisation; waiting for space", "{s}");
    assert_eq!(s["units_done"], s["units_total"], "{s}");
    assert!(s["error"].is_null(), "{s}");
    assert!(!out.exists(), "half-written outputs left: {:?}", std::fs::read_dir(&out).map(|d| d.count()));
    assert!(temp_files(&data).is_empty(), "temporary files left: {:?}", temp_files(&data));
    assert_eq!(
        crate::cluster::snapshot_dir(&data.join("jobs").join(&job).join("acc")),
        stored,
        "the accumulators are kept as they were"
    );
    let a = client(port).get(&format!("/v1/jobs/{job}/outputs")).expect("outputs");
    assert_eq!(a.status, 409, "no outputs while paused: {}", error_text(&a));

    std::fs::remove_file(&filler).expect("free the space");
    wait_done(port, &job, Duration::from_secs(60));
    fetch(port, &job, &dir.join("fetched"));
    assert_same_movie(&read_volume(&dir.join("fetched")), &local_reference(&dir, small));
    drop(coordinator);
    drop(mount);
    let _ = std::fs::remove_dir_all(&dir);
}
