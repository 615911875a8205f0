//! The local render: coordinator and worker in one process, through the same store as a cluster (traced units are merged
//! directly, without the chunk round trip; a volume that fits in memory is merged there and written at checkpoints).

use crate::finalize::{ExrPrecision, FinalReport, KeptWhileTracing, MergedVolume, MovieEncoder, VolumeMeasure};
use crate::job::JobSpec;
use crate::state::{Coordinator, CoordinatorConfig, Registry};
use crate::store::Store;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lux_common::histogram::TileHistogram;
use lux_common::job::Unit;
use lux_common::render::render_unit_reusing;
use lux_common::scene::AssetResolver;
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How often, at most, a render whose volume is merged in memory writes it
/// to the store (`--checkpoint-seconds`): what a SIGKILL can cost it in
/// tracing to redo. Each write is the tiles merged since the last one, so
/// over a render the whole volume once (when every unit is a whole tile).
pub const DEFAULT_CHECKPOINT_SECONDS: u64 = 60;

/// The largest volume of several time-bin shards that `lux render` merges
/// in memory (`--volume-memory-mib`; W × H × bins × 12 bytes of f32 RGB
/// when each unit is a whole tile, else × 24 of f64 sums:
/// `MergedVolume::bytes_for`); it must also be at most half the memory
/// available to the process when the render starts (the machine's, or its
/// container's). A one-shard volume (at most the 256 MiB finalisation holds
/// anyway) always is. The toy's workload, 640 × 480 × 200 bins, is 0.74 GB.
pub const DEFAULT_VOLUME_MEMORY_MIB: u64 = 4096;

#[derive(Debug, Clone)]
pub struct LocalOptions {
    pub out: PathBuf,
    /// The store; a re-run with the same job resumes from it.
    pub data: PathBuf,
    pub precision: ExrPrecision,
    pub movie: MovieEncoder,
    pub progress_bar: bool,
    /// Set (by SIGINT) to stop after the unit in hand: the render returns
    /// [`Interrupted`] with every traced unit merged.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Trace a short pilot first and print how long tracing will take
    /// (`lux_common::estimate`) on stderr.
    pub estimate: bool,
    /// While the volume is merged in memory (a fresh render that fits it),
    /// the store is written at most this often, and when tracing stops
    /// before the end (Ctrl-C, an error); zero writes it after every unit.
    /// A larger or resumed render merges every unit into the store.
    pub checkpoint_interval: Duration,
    /// The most memory a volume of several shards may take to be merged
    /// in memory ([`DEFAULT_VOLUME_MEMORY_MIB`]); it is also held to half
    /// the memory available. Zero keeps only one-shard volumes in memory.
    pub volume_memory_bytes: u64,
    /// The store outlives a finished render (`--data`, `--keep-store`), so
    /// a volume merged in memory is written whole before finalising; else
    /// it is not written at the end at all (the store is about to go).
    pub keep_store: bool,
}

/// A render stopped by [`LocalOptions::stop`]; the store keeps what was merged.
#[derive(Debug, thiserror::Error)]
#[error("interrupted: {kept} of {total} units kept; run the same command again to resume")]
pub struct Interrupted {
    pub kept: usize,
    pub total: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct LocalSummary {
    pub job_id: String,
    pub units_total: usize,
    /// Units found already merged (a resumed render).
    pub units_resumed: usize,
    pub camera_paths_traced: u64,
    pub render_seconds: f64,
    /// Of `render_seconds`, the time spent in `render_unit` (tracing alone):
    /// the rest is this process's fixed cost per render.
    pub trace_seconds: f64,
    pub finalize_seconds: f64,
    pub paths_per_second: f64,
    /// The pilot's prediction of `render_seconds`, when it ran (see [`LocalOptions::estimate`]).
    pub estimated_render_seconds: Option<f64>,
    pub peak_rss_bytes: Option<u64>,
    pub out: PathBuf,
    pub report: FinalReport,
}

/// Renders `spec` into `options.out`, resuming whatever the store already holds.
pub fn render_local(
    spec: &JobSpec,
    assets: &dyn AssetResolver,
    options: &LocalOptions,
) -> anyhow::Result<LocalSummary> {
    // Refused before anything is written, unless the store already has the job (a resume).
    let resuming = options.data.join("jobs").join(crate::job::Job::id_of(spec)).exists();
    if !resuming {
        let limits = crate::state::admission::AdmissionLimits {
            unit_memory_budget_bytes: CoordinatorConfig::default().unit_memory_budget_bytes,
            shard_budget_bytes: crate::store::DEFAULT_SHARD_BUDGET_BYTES,
        };
        crate::state::admission::admit(spec, &limits, &options.data, assets).map_err(crate::cli::Refused)?;
    }
    // Held for the whole render: a second render into this store is refused.
    let _lock = crate::store::lock::StoreLock::acquire(&options.data, "lux render")?;
    let store =
        Store::open(&options.data).with_context(|| format!("opening the store at {}", options.data.display()))?;
    // The store keeps its own copy of each mesh, by hash, as a coordinator does.
    for mesh in spec.scene.mesh_refs() {
        store.assets().put(&assets.mesh_bytes(mesh)?)?;
    }
    let registry = Registry::open(store).context("loading the store's jobs")?;
    let coordinator =
        Coordinator::new(registry, CoordinatorConfig { exr_precision: options.precision, ..Default::default() });
    let (entry, _) = coordinator.submit(spec)?;
    let job = &entry.store;
    let missing = job.missing_units();
    let (done_before, total) = job.progress();
    tracing::info!(job = %job.job.id, units = total, resumed = done_before, "rendering locally");
    let estimate = match options.estimate && !missing.is_empty() {
        true => {
            let paths = missing.iter().map(|u| u.tile.pixel_count() as u64 * u.samples.count).sum();
            let estimate = lux_common::estimate::estimate_trace(job.job.valid(), paths)?;
            eprintln!("{}", estimate.describe());
            Some(estimate)
        }
        false => None,
    };

    let bar = if options.progress_bar { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} units, ETA {eta} {msg}")
            .expect("valid template"),
    );
    bar.set_position(done_before as u64);
    let started = Instant::now();
    let (mut paths, mut trace_seconds) = (0u64, 0.0);
    // Tracing (all cores) overlaps with merging the previous unit on a
    // second thread; the channel holds one traced unit, so memory stays at
    // about two tiles. The histogram is merged as is, rounded as its chunk
    // would be: encoding and decoding a ZIP'd EXR per unit was most of this
    // process's fixed cost and changed nothing in the store.
    // A fresh render whose volume fits in memory merges into it instead,
    // finalises from it, and writes the store only at checkpoints: merging
    // every unit into the store (LZ4 and a write of its tile each time) took
    // 12 % of a 160 × 120 render's CPU from the tracer, and reading a
    // 6-shard volume back about half of its finalisation.
    // A larger fresh render of one unit per tile measures each tile for the
    // movie's exposure as it merges it, so finalisation reads the store
    // once, not twice (the first read was 1.9 s of the toy's workload).
    let available = available_memory_bytes().map_or(u64::MAX, |bytes| bytes / 2);
    let budget_bytes = options.volume_memory_bytes.min(available);
    let volume = MergedVolume::for_job(job, budget_bytes);
    tracing::debug!(
        volume_bytes = MergedVolume::bytes_for(job),
        budget_bytes,
        shards = job.shard_count(),
        in_memory = volume.is_some(),
        "where the volume is merged"
    );
    let measure = if volume.is_none() { VolumeMeasure::while_tracing(job) } else { None };
    // Each merged histogram comes back for a later unit to trace into:
    // faulting in a fresh 20 MB histogram per unit was a third of a small
    // render's page faults (README, "Histograms traced into again").
    let (recycle, recycled) = std::sync::mpsc::channel::<TileHistogram>();
    let kept = std::thread::scope(|scope| -> anyhow::Result<KeptWhileTracing> {
        let (sender, receiver) = std::sync::mpsc::sync_channel::<(Unit, TileHistogram)>(1);
        let ingester = scope.spawn(|| -> anyhow::Result<KeptWhileTracing> {
            let (mut volume, mut measure) = (volume, measure);
            let mut written = Instant::now();
            let merged = receiver.into_iter().try_for_each(|(unit, mut hist)| -> anyhow::Result<()> {
                match &mut volume {
                    Some(v) => {
                        job.round_traced(unit.index, &mut hist)?;
                        v.add(unit.index, &hist);
                        tracing::debug!(unit = unit.index, "unit merged in memory");
                        if written.elapsed() >= options.checkpoint_interval {
                            v.checkpoint(job)?;
                            written = Instant::now();
                        }
                    }
                    None => {
                        coordinator.merge_traced(&job.job.id, unit.index, &mut hist)?;
                        if let Some(m) = &mut measure {
                            m.add_traced(&unit, &hist);
                        }
                    }
                }
                bar.inc(1);
                let _ = recycle.send(hist); // the tracer may have stopped
                Ok(())
            });
            // Tracing ended: written unless the volume is whole and the
            // store goes with the finished render. On an error, what was
            // merged is written too, so a rerun resumes from it.
            if let Some(v) = &mut volume
                && (merged.is_err() || !v.holds_all() || options.keep_store)
            {
                let written = v.checkpoint(job);
                match (&merged, written) {
                    (Ok(()), written) => tracing::debug!(tiles = written?, "volume written to the store"),
                    (Err(_), Err(e)) => tracing::warn!(error = %e, "could not write the merged units to the store"),
                    (Err(_), Ok(_)) => {} // the merge's own error is returned
                }
            }
            merged.map(|()| KeptWhileTracing { volume, measure })
        });
        for unit in &missing {
            if options.stop.as_ref().is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
                break;
            }
            let traced = Instant::now();
            let memory = recycled.try_recv().unwrap_or_else(|_| TileHistogram::unallocated());
            let hist = render_unit_reusing(&job.job.scene, &job.job.settings, unit, memory)?;
            trace_seconds += traced.elapsed().as_secs_f64();
            paths += unit.tile.pixel_count() as u64 * unit.samples.count;
            if sender.send((*unit, hist)).is_err() {
                break; // the ingester failed; its error is returned below
            }
        }
        drop(sender);
        ingester.join().map_err(|_| anyhow::anyhow!("the ingest thread panicked"))?
    })?;
    // The histograms kept for reuse go before finalisation needs the memory.
    drop((recycle, recycled));
    let render_seconds = started.elapsed().as_secs_f64();
    let traced_all = job.is_complete() || kept.volume.as_ref().is_some_and(MergedVolume::holds_all);
    if !traced_all && options.stop.as_ref().is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
        bar.abandon();
        return Err(Interrupted { kept: job.progress().0, total }.into());
    }
    bar.set_message("finalising");
    // A store already complete (a rerun after a crash in finalisation, or of
    // a finished render) has no upload left to complete it.
    entry.begin_finalizing();
    let (peak_rss, finalize_time) = (std::cell::Cell::new(None), std::cell::Cell::new(0.0));
    let report = entry.finalize_into(&options.out, kept, options.precision, options.movie, |_, finalize_seconds| {
        peak_rss.set(peak_rss_bytes());
        finalize_time.set(finalize_seconds);
        serde_json::json!({
            "timings": { "render_seconds": render_seconds, "finalize_seconds": finalize_seconds },
            "local": {
                "units_resumed": done_before,
                "camera_paths_traced_this_run": paths,
                "estimated_render_seconds": estimate.map(|e| e.seconds),
            },
            "peak_rss_bytes": peak_rss.get(),
        })
    })?;
    bar.finish_and_clear();
    let finalize_seconds = finalize_time.get();
    Ok(LocalSummary {
        job_id: job.job.id.clone(),
        units_total: total,
        units_resumed: done_before,
        camera_paths_traced: paths,
        render_seconds,
        trace_seconds,
        finalize_seconds,
        paths_per_second: if render_seconds > 0.0 { paths as f64 / render_seconds } else { 0.0 },
        estimated_render_seconds: estimate.map(|e| e.seconds),
        peak_rss_bytes: peak_rss.get(),
        out: options.out.clone(),
        report,
    })
}

/// The memory this process could still take: the machine's `MemAvailable`,
/// and, inside a container with a memory limit (cgroup v2), what is left of
/// that limit (a container sees the host's `MemAvailable`).
fn available_memory_bytes() -> Option<u64> {
    let read = |path: &str| std::fs::read_to_string(path).ok();
    let meminfo = read("/proc/meminfo")?;
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let machine = line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024;
    let number = |text: Option<String>| text.and_then(|t| t.trim().parse::<u64>().ok());
    // "max" (no limit) parses as no number.
    let limit = number(read("/sys/fs/cgroup/memory.max"));
    let used = number(read("/sys/fs/cgroup/memory.current")).unwrap_or(0);
    Some(limit.map_or(machine, |limit| machine.min(limit.saturating_sub(used))))
}

/// Peak resident set size of this process (Linux `VmHWM`).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
