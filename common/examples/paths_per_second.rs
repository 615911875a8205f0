//! Camera paths per second for the default scene (640 × 480 × 200 bins unless told):
//! `cargo run --release -p lux-common --example paths_per_second -- [brute|nee|connect] [SPP] [REPEATS] [sobol|independent] [WIDTH HEIGHT] [encode]`.
//! Prints one line per repeat and the median, for comparison with the original toy.
//! `LUX_BENCH_SCENE=FILE` (.json or Mitsuba .xml, meshes beside it) traces that scene instead of the gilded room;
//! `LUX_BENCH_ISA=baseline` runs the tracer's baseline copy where the CPU
//! would take a wider one (`avx2`, `avx512`: `lux_common::isa`);
//! `LUX_BENCH_TILE=N` plans tiles of N pixels instead of 64.
//! Each repeat times tracing (`render_unit` over all the tiles, one unit
//! per tile) and, separately, the allocation and zeroing of the tiles'
//! histograms; with `encode` also the chunk encoding a local render does
//! after each unit, so the fixed per-render costs can be told from per-path ones.

use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::estimator::Estimator;
use lux_common::histogram::TileHistogram;
use lux_common::isa::Isa;
use lux_common::job::{PlanShape, plan_units};
use lux_common::render::render_unit_on;
use lux_common::sampler::Sampler;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let estimator = match args.get(1).map(String::as_str) {
        Some("nee") => Estimator::Nee,
        Some("connect") => Estimator::Connect,
        _ => Estimator::Brute,
    };
    let spp: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(16);
    let repeats: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let sampler = match args.get(4).map(String::as_str) {
        Some("independent") => Sampler::Independent,
        _ => Sampler::Sobol,
    };
    let width: u32 = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(640);
    let height: u32 = args.get(6).and_then(|s| s.parse().ok()).unwrap_or(480);
    let encode = args.iter().any(|a| a == "encode");
    let settings = RenderSettingsSpec { width, height, spp, estimator, sampler, ..Default::default() }
        .validate()
        .expect("valid settings");
    // LUX_BENCH_SCENE=FILE: another scene (e.g. the mitransient benchmark's
    // room.json, or scenes/cornell-box.json with its meshes), loaded as
    // `lux render --scene` loads it.
    let scene = match std::env::var_os("LUX_BENCH_SCENE") {
        Some(path) => {
            let loaded = lux_common::scene_file::load(std::path::Path::new(&path), &Default::default())
                .unwrap_or_else(|e| panic!("LUX_BENCH_SCENE: {e}"));
            loaded.scene.validate_with(&loaded.assets()).expect("a loaded scene is valid")
        }
        None => Scene::gilded_room(),
    };
    let isa = match std::env::var("LUX_BENCH_ISA") {
        Ok(name) => Isa::named(&name).expect("LUX_BENCH_ISA"),
        Err(_) => Isa::best(),
    };
    let tile_size = std::env::var("LUX_BENCH_TILE").map_or(64, |t| t.parse().expect("LUX_BENCH_TILE"));
    let units = plan_units(width, height, spp, PlanShape { tile_size, batch_spp: spp });
    let paths = width as f64 * height as f64 * spp as f64;
    let mut rates = Vec::new();
    for run in 0..repeats {
        let start = Instant::now();
        for unit in &units {
            std::hint::black_box(TileHistogram::new(unit.tile, settings.bins().count()));
        }
        let alloc_s = start.elapsed().as_secs_f64();
        let (mut trace_s, mut encode_s) = (0.0, 0.0);
        let mut dropped = 0;
        for unit in &units {
            let traced = Instant::now();
            let hist = render_unit_on(&scene, &settings, unit, isa).expect("render");
            trace_s += traced.elapsed().as_secs_f64();
            dropped += hist.dropped;
            if encode {
                let encoded = Instant::now();
                let info = ChunkInfo {
                    job_id: "bench".into(),
                    unit: *unit,
                    frame_width: width,
                    frame_height: height,
                    bins: settings.bins().count(),
                };
                std::hint::black_box(encode_chunk(&hist, &info, 50).expect("encode"));
                encode_s += encoded.elapsed().as_secs_f64();
            }
        }
        rates.push(paths / trace_s);
        println!(
            "run {run}: {estimator:?} {sampler:?} {width}x{height} {spp} spp, {}: trace {trace_s:.3} s, {:.3} M paths/s \
             ({dropped} dropped); histogram allocation {alloc_s:.3} s; chunk encoding {encode_s:.3} s",
            isa.name(),
            paths / trace_s / 1e6
        );
    }
    rates.sort_by(f64::total_cmp);
    println!("median: {:.3} M paths/s on {} threads", rates[rates.len() / 2] / 1e6, rayon::current_num_threads());
}
