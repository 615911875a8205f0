//! Camera paths per second for the default scene at 640 × 480 × 200 bins:
//! `cargo run --release -p lux-common --example paths_per_second -- [brute|nee] [SPP] [REPEATS] [sobol|independent]`.
//! Prints one line per repeat and the median, for comparison with the original toy.

use lux_common::estimator::Estimator;
use lux_common::job::{PlanShape, plan_units};
use lux_common::render::render_unit;
use lux_common::sampler::Sampler;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let estimator = match args.get(1).map(String::as_str) {
        Some("nee") => Estimator::Nee,
        _ => Estimator::Brute,
    };
    let spp: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(16);
    let repeats: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let sampler = match args.get(4).map(String::as_str) {
        Some("independent") => Sampler::Independent,
        _ => Sampler::Sobol,
    };
    let settings =
        RenderSettingsSpec { spp, estimator, sampler, ..Default::default() }.validate().expect("valid settings");
    let scene = Scene::gilded_room();
    let units = plan_units(640, 480, spp, PlanShape { tile_size: 64, batch_spp: spp });
    let paths = 640.0 * 480.0 * spp as f64;
    let mut rates = Vec::new();
    for run in 0..repeats {
        let start = Instant::now();
        let mut dropped = 0;
        for unit in &units {
            dropped += render_unit(&scene, &settings, unit).expect("render").dropped;
        }
        let secs = start.elapsed().as_secs_f64();
        rates.push(paths / secs);
        println!(
            "run {run}: {estimator:?} {sampler:?} {spp} spp: {secs:.2} s, {:.3} M paths/s ({dropped} dropped)",
            paths / secs / 1e6
        );
    }
    rates.sort_by(f64::total_cmp);
    println!("median: {:.3} M paths/s on {} threads", rates[rates.len() / 2] / 1e6, rayon::current_num_threads());
}
