//! How long `lux render` spends merging traced units into the volume it keeps in memory (`MergedVolume::add`), outside the tracer.
//!
//! `cargo run --release -p lux-coordinator --example merge_volume -- [WIDTH HEIGHT BINS BATCHES REPEATS]`
//! (default 640 480 200 1 3: the original toy's frame, one unit per tile).
//! The histograms are filled once with f32-representable values (as
//! `round_traced` leaves them), not traced; each repeat merges every unit
//! into a fresh volume on one thread, as the render's ingester does, so the
//! volume's first-touch page faults are in the figure. Prints each repeat's
//! seconds, of which the kernel's (the faults, from `/proc/thread-self/stat`),
//! and the medians.

use lux_common::histogram::TileHistogram;
use lux_coordinator::finalize::MergedVolume;
use lux_coordinator::job::JobSpec;
use lux_coordinator::store::Store;
use std::time::Instant;

#[path = "shared/thread_cpu.rs"]
mod thread_cpu;
use thread_cpu::ThreadCpu;

fn main() {
    let arg = |i: usize, default: u64| std::env::args().nth(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let (width, height, bins, batches, repeats) = (arg(1, 640), arg(2, 480), arg(3, 200), arg(4, 1), arg(5, 3));
    let dir = std::env::temp_dir().join(format!("lux-merge-volume-{}", std::process::id()));
    let store = Store::open(&dir).expect("store");
    let mut spec = JobSpec::default();
    spec.settings.width = width as u32;
    spec.settings.height = height as u32;
    spec.settings.bins = bins as u32;
    spec.settings.spp = batches;
    spec.batch_spp = Some(1);
    let job = store.create_job(&spec).expect("job");
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let hists: Vec<TileHistogram> = job
        .units()
        .iter()
        .map(|u| {
            let mut hist = TileHistogram::new(u.tile, bins as u32);
            for v in hist.data_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *v = ((state >> 40) as f32 * 1e-6) as f64;
            }
            hist
        })
        .collect();
    let (mut seconds, mut kernel_seconds) = (Vec::new(), Vec::new());
    for repeat in 0..repeats {
        let mut volume = MergedVolume::for_job(&job, u64::MAX).expect("a fresh job's volume");
        let (started, cpu_before) = (Instant::now(), ThreadCpu::now());
        for (unit, hist) in job.units().iter().zip(&hists) {
            volume.add(unit.index, hist);
        }
        let s = started.elapsed().as_secs_f64();
        let cpu = ThreadCpu::now();
        let (user, kernel) = (cpu.user - cpu_before.user, cpu.kernel - cpu_before.kernel);
        assert!(volume.holds_all());
        println!(
            "repeat {repeat}: {} units merged in {s:.3} s (CPU: {user:.2} s user, {kernel:.2} s kernel)",
            hists.len()
        );
        seconds.push(s);
        kernel_seconds.push(kernel);
        drop(volume);
    }
    seconds.sort_by(f64::total_cmp);
    kernel_seconds.sort_by(f64::total_cmp);
    println!(
        "median: {:.3} s for {} units of {width}×{height}×{bins}, of which {:.2} s in the kernel",
        seconds[seconds.len() / 2],
        hists.len(),
        kernel_seconds[kernel_seconds.len() / 2]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
