//! How fast one coordinator validates and stores chunks: the work behind
//! `PUT /v1/jobs/{id}/units/{unit}` (check every value, keep the chunk with
//! an fsync'd atomic write, fold a tile's kept chunks into its accumulators
//! when they reach the tile's dense f32 size), without the HTTP transfer.
//!
//! `cargo run --release -p lux-coordinator --example ingest_rate -- [WIDTH HEIGHT BINS BATCHES THREADS]`
//! (default 640 480 200 4 2). Chunks are traced first (not timed) at 1 spp
//! per unit, then ingested by THREADS threads, each taking whole tiles. Prints units/s and
//! the ingest threads' CPU time per unit, then the time to read every
//! shard of every tile back as finalisation does (one thread).

use lux_common::chunk::encode_chunk;
use lux_common::render::render_unit;
use lux_coordinator::job::JobSpec;
use lux_coordinator::store::Store;
use std::time::Instant;

#[path = "shared/thread_cpu.rs"]
mod thread_cpu;
use thread_cpu::ThreadCpu;

fn main() {
    let arg = |i: usize, default: u64| std::env::args().nth(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let (width, height, bins, batches, threads) = (arg(1, 640), arg(2, 480), arg(3, 200), arg(4, 4), arg(5, 2));
    let dir = std::env::temp_dir().join(format!("lux-ingest-{}", std::process::id()));
    let store = Store::open(&dir).expect("store");
    let mut spec = JobSpec { batch_spp: Some(1), ..Default::default() };
    spec.settings.width = width as u32;
    spec.settings.height = height as u32;
    spec.settings.bins = bins as u32;
    spec.settings.spp = batches;
    let job = store.create_job(&spec).expect("job");
    let units = job.units().to_vec();
    eprintln!(
        "tracing {} units of {width}×{height}×{bins} ({} shards of {} bins)…",
        units.len(),
        job.shard_count(),
        job.shard_bins()
    );
    let chunks: Vec<(u32, Vec<u8>)> = units
        .iter()
        .map(|u| {
            let hist = render_unit(&job.job.scene, &job.job.settings, u).expect("render");
            (u.index, encode_chunk(&hist, &job.chunk_info(u), job.shard_bins()).expect("encode"))
        })
        .collect();
    let bytes: usize = chunks.iter().map(|(_, c)| c.len()).sum();
    let tiles = job.job.tile_count() as usize;
    let started = Instant::now();
    let cpu: f64 = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads as usize)
            .map(|t| {
                let (job, chunks) = (&job, &chunks);
                s.spawn(move || {
                    let cpu0 = ThreadCpu::now().total();
                    for (unit, chunk) in chunks.iter().filter(|(u, _)| (*u as usize % tiles) % threads as usize == t) {
                        job.ingest(*unit, chunk).expect("ingest");
                    }
                    ThreadCpu::now().total() - cpu0
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("ingest thread")).sum()
    });
    let secs = started.elapsed().as_secs_f64();
    assert!(job.is_complete());
    println!(
        "ingested {} units ({:.1} MB of chunks, {:.2} MB each) in {secs:.2} s with {threads} threads: {:.1} units/s, {:.1} MB/s",
        chunks.len(),
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / chunks.len() as f64,
        chunks.len() as f64 / secs,
        bytes as f64 / 1e6 / secs
    );
    println!(
        "ingest CPU (user + sys of the ingest threads): {cpu:.2} s, {:.1} ms per unit",
        cpu * 1e3 / chunks.len() as f64
    );
    // What finalisation reads back: every shard of every tile, as the sums of all merged units.
    let started = Instant::now();
    let cpu0 = ThreadCpu::now().total();
    for shard in 0..job.shard_count() {
        for tile in 0..tiles {
            job.read_accumulator(shard, tile).expect("read").expect("every tile was merged");
        }
    }
    println!(
        "read back every shard × tile ({} × {tiles}) in {:.2} s, {:.2} s CPU, on one thread",
        job.shard_count(),
        started.elapsed().as_secs_f64(),
        ThreadCpu::now().total() - cpu0
    );
    let _ = std::fs::remove_dir_all(&dir);
}
