//! Writes one rendered unit as an EXR chunk, for checking the format with other
//! OpenEXR readers: `cargo run -p lux-common --example write_chunk -- OUT.exr`.
//! Prints a JSON line describing what the file must contain. With `small` as
//! a second argument it writes a chunk of an 8×4 tile with 6 bins in 2 parts
//! (a seed the chunk fuzz target mutates quickly; see `fuzz/`).

use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::render::render_unit;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;

fn main() {
    let path = std::env::args().nth(1).expect("usage: write_chunk OUT.exr [small]");
    let small = std::env::args().nth(2).is_some_and(|a| a == "small");
    // The small chunk's 6 bins start just before the direct light arrives (3.78 ns).
    let (tile, bins, shard_bins, t0_ps) = if small {
        (TileRect { x0: 32, y0: 16, width: 8, height: 4 }, 6, 4, 3700.0)
    } else {
        (TileRect { x0: 32, y0: 16, width: 40, height: 24 }, 120, 50, 0.0)
    };
    let settings = RenderSettingsSpec { width: 96, height: 72, spp: 8, bins, t0_ps, ..Default::default() }
        .validate()
        .expect("valid settings");
    let unit = Unit { index: 5, tile, samples: SampleRange { start: 4, count: 4 } };
    let hist = render_unit(&Scene::gilded_room(), &settings, &unit).expect("render");
    let info = ChunkInfo { job_id: "example-job".into(), unit, frame_width: 96, frame_height: 72, bins };
    std::fs::write(&path, encode_chunk(&hist, &info, shard_bins).expect("encode")).expect("write");
    let total: f64 = hist.data().iter().map(|&v| v as f32 as f64).sum();
    println!(
        "{}",
        serde_json::json!({
            "parts": bins.div_ceil(shard_bins), "shard_bins": shard_bins, "bins": bins,
            "data_window": [unit.tile.x0, unit.tile.y0, unit.tile.x0 + unit.tile.width - 1, unit.tile.y0 + unit.tile.height - 1],
            "display_window": [0, 0, 95, 71],
            "job": "example-job", "unit": 5, "sample_start": 4, "sample_count": 4,
            "sum": total,
        })
    );
}
