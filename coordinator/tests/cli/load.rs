//! Load (RELIABILITY.md, "Load"): 100 queued jobs are leased in submission order,
//! and the job API stays responsive meanwhile. The 200-worker load
//! generator is `coordinator/examples/load.rs` (not part of the test run).

use crate::support::*;
use lux_api::error_text;
use lux_api::wire::{LeaseGrant, LeaseRequest};
use lux_common::job::JobSpec;
use std::time::{Duration, Instant};

/// A tiny job: one 8×8 tile, 2 batches of 1 spp (2 units), 4 bins.
fn tiny_job(seed: u64) -> JobSpec {
    let mut spec = JobSpec { tile: 8, batch_spp: Some(1), ..Default::default() };
    spec.settings.width = 8;
    spec.settings.height = 8;
    spec.settings.spp = 2;
    spec.settings.bins = 4;
    spec.settings.dt_ps = 1000.0;
    spec.settings.seed = seed;
    spec
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// 100 jobs queued (and the coordinator SIGKILLed and restarted, so the
/// order comes from the disk): leases go strictly in submission order, each
/// job's units before any younger job's (the queue is priority by age, FIFO),
/// and `GET /v1/jobs/{id}` keeps a p99 under 250 ms while 10 fake workers
/// take all 200 units. 250 ms is a loose bound for a shared 2-core test
/// machine; the measured p99 is printed (a few ms on an idle machine).
#[test]
fn hundred_queued_jobs_lease_in_submission_order_and_gets_stay_fast() {
    let dir = temp_dir("queue100");
    let data = dir.join("data");
    let port = free_port();
    let mut coordinator = start_coordinator(port, &data, &["--lease-ttl-s", "600"]);
    let c = client(port);
    let ids: Vec<String> = (0..100)
        .map(|seed| {
            let a = c.post_json("/v1/jobs", &tiny_job(seed)).expect("submit");
            assert_eq!(a.status, 201, "{}", error_text(&a));
            serde_json::from_slice::<serde_json::Value>(&a.body).expect("json")["id"].as_str().expect("id").to_string()
        })
        .collect();
    coordinator.0.kill().expect("SIGKILL");
    coordinator.0.wait().expect("reap");
    let _coordinator = start_coordinator(port, &data, &["--lease-ttl-s", "600"]);

    let getter = std::thread::spawn({
        let ids = ids.clone();
        move || {
            let c = client(port);
            let mut rng = Rng(100);
            let mut latencies = Vec::new();
            for i in 0..400 {
                let path = if i % 20 == 0 {
                    "/v1/jobs".to_string()
                } else {
                    format!("/v1/jobs/{}", ids[rng.range(0, ids.len() as u64) as usize])
                };
                let t = Instant::now();
                let a = c.get(&path).expect("get");
                latencies.push(t.elapsed());
                assert_eq!(a.status, 200);
            }
            latencies
        }
    });
    let mut order = Vec::new();
    let mut lease_latencies = Vec::new();
    loop {
        let worker = format!("w{}", order.len() % 10);
        let t = Instant::now();
        let a = c.post_json("/v1/leases", &LeaseRequest::named(worker)).expect("lease");
        lease_latencies.push(t.elapsed());
        if a.status == 204 {
            break;
        }
        assert_eq!(a.status, 200, "{}", error_text(&a));
        let grant: LeaseGrant = serde_json::from_slice(&a.body).expect("grant");
        order.push((grant.job_id, grant.unit.index));
    }
    let expected: Vec<(String, u32)> = ids.iter().flat_map(|id| [(id.clone(), 0), (id.clone(), 1)]).collect();
    assert_eq!(order.len(), 200, "every unit of every job leased once");
    assert_eq!(order, expected, "leases out of submission order");

    let mut gets = getter.join().expect("getter");
    gets.sort();
    lease_latencies.sort();
    let (p50, p99) = (percentile(&gets, 0.5), percentile(&gets, 0.99));
    println!(
        "100 queued jobs: GET p50 {:.2} ms p99 {:.2} ms over {} requests; lease p50 {:.2} ms p99 {:.2} ms over {}",
        p50.as_secs_f64() * 1e3,
        p99.as_secs_f64() * 1e3,
        gets.len(),
        percentile(&lease_latencies, 0.5).as_secs_f64() * 1e3,
        percentile(&lease_latencies, 0.99).as_secs_f64() * 1e3,
        lease_latencies.len()
    );
    assert!(p99 < Duration::from_millis(250), "GET p99 {p99:?} with 100 queued jobs");
    let _ = std::fs::remove_dir_all(&dir);
}
