//! Load generator: many simulated workers' lease / heartbeat / upload
//! traffic against one `lux serve` on loopback (RELIABILITY.md, "Load").
//!
//! ```text
//! cargo build --release -p lux-coordinator --bin lux --example load
//! target/release/examples/load [--workers 200] [--seconds 60] [--max-leases 20000] [--lux target/release/lux]
//! target/release/examples/load --workers 100 --frame 1920x1080x200 --trace-ms 850 [--spp 256] [--chunk-spp 4]
//! ```
//!
//! It starts a coordinator on a fresh data directory, submits one job of
//! 65 536 tiny units (256×256 in 8×8 tiles × 64 batches of 1 spp, 4 bins),
//! and precomputes a valid (all-zero) EXR chunk for the first `max-leases`
//! units so tracing is not the bottleneck. Each simulated worker loops
//! lease → heartbeat → upload until `seconds` have passed or `max-leases`
//! leases were granted, then everything stops by itself. It prints leases
//! per second, p50/p99 latency per request kind, the coordinator's RSS at
//! start, middle and end (and the peak of samples every 250 ms), and checks
//! that every upload answered "merged" is counted by the coordinator.
//!
//! With `--frame WxHxBINS --trace-ms T [--spp S] [--chunk-spp C]` it instead
//! submits a real movie (64-pixel tiles, S spp, default 256, `batch_spp` left
//! to its default) and asks whether one coordinator keeps the workers busy:
//! each unit's chunk is traced first at C spp (default 4; the values are
//! sums, only their size and noise differ from S spp) and labelled as the
//! unit, and each simulated worker sleeps T ms between its lease and its
//! upload, as a 2-core worker would spend tracing the unit. It prints the
//! busy fraction: the workers' simulated tracing time over workers × wall
//! time. The simulated workers share this machine with the coordinator.

use lux_api::wire::{LeaseGrant, LeaseRequest, UploadReply, UploadStatus};
use lux_api::{Answer, Client, error_text};
use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::histogram::TileHistogram;
use lux_common::job::JobSpec;
use lux_common::render::render_unit;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Records an unexpected answer (the first few are printed at the end).
fn note_error(errors: &Mutex<Vec<String>>, t0: Instant, kind: &str, answer: &Result<Answer, lux_api::TransportError>) {
    let at = t0.elapsed().as_secs_f64();
    let text = match answer {
        Ok(a) => format!("{at:.1} s: {kind}: HTTP {}: {}", a.status, error_text(a)),
        Err(e) => format!("{at:.1} s: {kind}: {e}"),
    };
    errors.lock().expect("lock").push(text);
}

#[derive(Debug, Default)]
struct Latencies {
    lease: Vec<Duration>,
    heartbeat: Vec<Duration>,
    upload: Vec<Duration>,
}

struct Coordinator(Child);

impl Drop for Coordinator {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A number field of /proc/PID/status (`VmRSS` in KiB, `Threads`).
fn proc_status(pid: u32, field: &str) -> u64 {
    let prefix = format!("{field}:");
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| l.strip_prefix(&prefix).map(|v| v.trim().trim_end_matches(" kB").to_string()))
        })
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0)
}

fn rss_kib(pid: u32) -> u64 {
    proc_status(pid, "VmRSS")
}

fn percentile(v: &mut [Duration], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable();
    v[((v.len() - 1) as f64 * p).round() as usize].as_secs_f64() * 1e3
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let workers: usize = flag("--workers").map_or(Ok(200), |v| v.parse())?;
    let seconds: f64 = flag("--seconds").map_or(Ok(60.0), |v| v.parse())?;
    let max_leases: u64 = flag("--max-leases").map_or(Ok(20_000), |v| v.parse())?;
    let lux = match flag("--lux") {
        Some(p) => PathBuf::from(p),
        None => std::env::current_exe()?.parent().and_then(|p| p.parent()).map(|p| p.join("lux")).expect("exe dir"),
    };
    anyhow::ensure!(lux.exists(), "no lux binary at {} (build it, or pass --lux PATH)", lux.display());

    let data = std::env::temp_dir().join(format!("lux-load-{}", std::process::id()));
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let base = format!("http://127.0.0.1:{port}");
    let coordinator = Coordinator(
        Command::new(&lux)
            .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--lease-ttl-s", "30", "--data"])
            .arg(&data)
            .env("LUX_LOG", "warn")
            .stderr(Stdio::inherit())
            .spawn()?,
    );
    let pid = coordinator.0.id();
    let client = Client::new(&base, None);
    let started = Instant::now();
    while client.get("/healthz").map(|a| a.status).ok() != Some(200) {
        anyhow::ensure!(started.elapsed() < Duration::from_secs(30), "coordinator did not start");
        std::thread::sleep(Duration::from_millis(50));
    }

    let frame = flag("--frame")
        .map(|f| -> anyhow::Result<[u32; 3]> {
            let n: Vec<u32> = f.split('x').map(str::parse).collect::<Result<_, _>>()?;
            n.try_into().map_err(|_| anyhow::anyhow!("--frame is WIDTHxHEIGHTxBINS, not {f}"))
        })
        .transpose()?;
    let trace = Duration::from_secs_f64(flag("--trace-ms").map_or(Ok(0.0), |v| v.parse::<f64>())? / 1e3);
    let chunk_spp: u64 = flag("--chunk-spp").map_or(Ok(4), |v| v.parse())?;
    let spec = match frame {
        None => {
            let mut spec = JobSpec { tile: 8, batch_spp: Some(1), ..Default::default() };
            spec.settings.width = 256;
            spec.settings.height = 256;
            spec.settings.spp = 64;
            spec.settings.bins = 4;
            spec.settings.dt_ps = 1000.0;
            spec
        }
        Some([width, height, bins]) => {
            let mut spec = JobSpec::default();
            (spec.settings.width, spec.settings.height, spec.settings.bins) = (width, height, bins);
            spec.settings.spp = flag("--spp").map_or(Ok(256), |v| v.parse())?;
            spec
        }
    };
    let answer = client.post_json("/v1/jobs", &spec)?;
    anyhow::ensure!(answer.status == 201, "submit: {}", error_text(&answer));
    let job: serde_json::Value = serde_json::from_slice(&answer.body)?;
    let job_id = job["id"].as_str().expect("id").to_string();
    let valid = spec.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let units = valid.units();
    let precomputed = (max_leases as usize + workers).min(units.len());
    // The parts a real worker's chunk has (its lease says so): the store's shards at the default budget.
    let shard_bins =
        lux_common::budget::JobRequirements::of(&valid, lux_coordinator::store::DEFAULT_SHARD_BUDGET_BYTES).shard_bins;
    let chunks: Arc<Vec<Vec<u8>>> = Arc::new(if frame.is_none() {
        eprintln!("job {job_id}: {} units; precomputing {precomputed} zero chunks…", units.len());
        units[..precomputed]
            .iter()
            .map(|u| {
                let info = ChunkInfo { job_id: job_id.clone(), unit: *u, frame_width: 256, frame_height: 256, bins: 4 };
                encode_chunk(&TileHistogram::new(u.tile, 4), &info, 4).expect("encode")
            })
            .collect()
    } else {
        eprintln!(
            "job {job_id}: {} units of {} spp; tracing {precomputed} chunks at {chunk_spp} spp…",
            units.len(),
            valid.plan.batch_spp
        );
        units[..precomputed]
            .iter()
            .map(|u| {
                let mut short = *u;
                short.samples.count = chunk_spp.min(u.samples.count);
                let hist = render_unit(&valid.scene, &valid.settings, &short).expect("render");
                encode_chunk(&hist, &ChunkInfo::for_unit(&job_id, *u, &valid.settings), shard_bins).expect("encode")
            })
            .collect()
    });
    let chunk_mb = chunks.iter().map(Vec::len).sum::<usize>() as f64 / 1e6 / chunks.len().max(1) as f64;
    let rss_start = rss_kib(pid);

    let stop = Arc::new(AtomicBool::new(false));
    let granted = Arc::new(AtomicU64::new(0));
    let merged = Arc::new(AtomicU64::new(0));
    let errors = Arc::new(Mutex::new(Vec::<String>::new()));
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let t0 = Instant::now();
    let threads: Vec<_> = (0..workers)
        .map(|w| {
            let (base, job_id, chunks) = (base.clone(), job_id.clone(), chunks.clone());
            let (stop, granted, merged, errors) = (stop.clone(), granted.clone(), merged.clone(), errors.clone());
            std::thread::Builder::new().stack_size(256 << 10).spawn(move || {
                let client = Client::new(&base, None);
                let name = format!("load-{w}");
                let mut lat = Latencies::default();
                let mut busy = Duration::ZERO;
                while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
                    if granted.load(Ordering::Relaxed) >= max_leases {
                        break;
                    }
                    let t = Instant::now();
                    let a = client.post_json("/v1/leases", &LeaseRequest::named(name.clone()));
                    lat.lease.push(t.elapsed());
                    let grant: LeaseGrant = match a {
                        Ok(a) if a.status == 200 => serde_json::from_slice(&a.body).expect("grant"),
                        Ok(a) if a.status == 204 => break,
                        other => {
                            note_error(&errors, t0, "lease", &other);
                            continue;
                        }
                    };
                    granted.fetch_add(1, Ordering::Relaxed);
                    let t = Instant::now();
                    let hb =
                        client.post_json(&format!("/v1/leases/{}/heartbeat", grant.lease_id), &serde_json::json!({}));
                    lat.heartbeat.push(t.elapsed());
                    if !matches!(hb, Ok(ref a) if a.status == 200) {
                        note_error(&errors, t0, "heartbeat", &hb);
                    }
                    std::thread::sleep(trace);
                    busy += trace;
                    let Some(chunk) = chunks.get(grant.unit.index as usize) else {
                        errors
                            .lock()
                            .expect("lock")
                            .push(format!("no precomputed chunk for unit {}", grant.unit.index));
                        continue;
                    };
                    let t = Instant::now();
                    let up = client.put_bytes_as(
                        &format!("/v1/jobs/{job_id}/units/{}", grant.unit.index),
                        chunk,
                        Some(name.as_str()),
                    );
                    lat.upload.push(t.elapsed());
                    match up {
                        Ok(ref a) if a.status == 200 => {
                            if serde_json::from_slice::<UploadReply>(&a.body).map(|r| r.status).ok()
                                == Some(UploadStatus::Merged)
                            {
                                merged.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                        other => note_error(&errors, t0, "upload", &other),
                    }
                }
                (lat, busy)
            })
        })
        .collect::<Result<_, _>>()?;

    let mut rss_samples = vec![(0.0, rss_start)];
    let mut max_threads = proc_status(pid, "Threads");
    while threads.iter().any(|t| !t.is_finished()) {
        std::thread::sleep(Duration::from_millis(250));
        rss_samples.push((t0.elapsed().as_secs_f64(), rss_kib(pid)));
        max_threads = max_threads.max(proc_status(pid, "Threads"));
    }
    stop.store(true, Ordering::Relaxed);
    let mut all = Latencies::default();
    let mut busy = Duration::ZERO;
    for t in threads {
        let (l, b) = t.join().expect("worker thread");
        busy += b;
        all.lease.extend(l.lease);
        all.heartbeat.extend(l.heartbeat);
        all.upload.extend(l.upload);
    }
    let secs = t0.elapsed().as_secs_f64();
    let rss_end = rss_kib(pid);
    let rss_at = |f: f64| rss_samples[((rss_samples.len() - 1) as f64 * f) as usize].1 as f64 / 1024.0;
    let rss_peak = rss_samples.iter().map(|s| s.1).max().unwrap_or(0);
    let status: serde_json::Value = serde_json::from_slice(&client.get(&format!("/v1/jobs/{job_id}"))?.body)?;
    let leases = granted.load(Ordering::Relaxed);
    let requests = all.lease.len() + all.heartbeat.len() + all.upload.len();
    println!("{workers} simulated workers, {secs:.1} s, coordinator pid {pid}");
    let errors = errors.lock().expect("lock");
    println!(
        "leases granted {leases} ({:.0}/s); requests served {requests} ({:.0}/s); unexpected answers {}",
        leases as f64 / secs,
        requests as f64 / secs,
        errors.len()
    );
    for e in errors.iter().take(8) {
        println!("  {e}");
    }
    for (kind, v) in [("lease", &mut all.lease), ("heartbeat", &mut all.heartbeat), ("upload", &mut all.upload)] {
        println!("{kind:>9}: n={:<7} p50 {:>7.2} ms  p99 {:>7.2} ms", v.len(), percentile(v, 0.5), percentile(v, 0.99));
    }
    println!(
        "coordinator RSS: start {:.1} MiB, 25% {:.1}, middle {:.1}, 75% {:.1}, end {:.1} MiB; peak of {} samples {:.1} MiB",
        rss_start as f64 / 1024.0,
        rss_at(0.25),
        rss_at(0.5),
        rss_at(0.75),
        rss_end as f64 / 1024.0,
        rss_samples.len(),
        rss_peak as f64 / 1024.0
    );
    println!("coordinator threads: at most {max_threads} (tokio workers + blocking ingest threads, capped at 512)");
    if frame.is_some() {
        println!(
            "chunks of {chunk_mb:.2} MB; simulated tracing {:.0} ms per unit; busy fraction {:.1} % \
             ({:.1} of {workers} workers' time); {:.1} units/s merged, {:.0} MB/s of chunks",
            trace.as_secs_f64() * 1e3,
            busy.as_secs_f64() / (workers as f64 * secs) * 100.0,
            busy.as_secs_f64() / secs,
            merged.load(Ordering::Relaxed) as f64 / secs,
            merged.load(Ordering::Relaxed) as f64 * chunk_mb / secs
        );
    }
    if frame.is_some() && status["units_done"] == status["units_total"] {
        // Finalisation reads the store back: part of what the store's format costs.
        let t = Instant::now();
        let mut phase = status["phase"].clone();
        while phase != "done" && phase != "failed" && t.elapsed() < Duration::from_secs(900) {
            std::thread::sleep(Duration::from_millis(100));
            phase =
                serde_json::from_slice::<serde_json::Value>(&client.get(&format!("/v1/jobs/{job_id}"))?.body)?["phase"]
                    .clone();
        }
        println!("finalisation: phase {phase} {:.1} s after the last upload", t.elapsed().as_secs_f64());
    }
    let done = status["units_done"].as_u64().unwrap_or(0);
    println!("uploads answered merged: {}; coordinator units_done: {done}", merged.load(Ordering::Relaxed));
    anyhow::ensure!(done == merged.load(Ordering::Relaxed), "the coordinator lost or double-counted uploads");
    drop(coordinator);
    let _ = std::fs::remove_dir_all(&data);
    Ok(())
}
