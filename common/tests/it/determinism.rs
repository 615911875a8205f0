//! Sampling is a pure function of (seed, pixel, sample): batch splits, retries,
//! tilings and thread counts do not change any sample (ARCHITECTURE.md, invariant 2).

use crate::support::settings;
use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::histogram::TileHistogram;
use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::render::{render_unit, render_unit_reusing};
use lux_common::sampler::Sampler;
use lux_common::scene::Scene;
use lux_common::settings::{RenderSettings, RenderSettingsSpec};

fn small() -> RenderSettings {
    settings(RenderSettingsSpec { width: 80, height: 60, spp: 64, ..Default::default() })
}

fn unit(tile: TileRect, start: u64, count: u64) -> Unit {
    Unit { index: 0, tile, samples: SampleRange { start, count } }
}

const TILE: TileRect = TileRect { x0: 16, y0: 8, width: 32, height: 24 };

/// One batch of 64 spp equals four batches of 16 summed. The two differ only
/// in f64 summation order: a per-value relative error of a few ulps of the
/// larger sum, so 1e-12 relative is a wide margin.
#[test]
fn one_batch_equals_four_summed() {
    one_batch_equals_four_summed_with(&small());
}

/// The same with the Sobol sampler: its points are a function of the
/// sample's global index, not of the batch it is traced in.
#[test]
fn one_batch_equals_four_summed_with_sobol() {
    one_batch_equals_four_summed_with(&settings(RenderSettingsSpec {
        width: 80,
        height: 60,
        spp: 64,
        sampler: Sampler::Sobol,
        ..Default::default()
    }));
}

fn one_batch_equals_four_summed_with(s: &RenderSettings) {
    let scene = Scene::gilded_room();
    let whole = render_unit(&scene, s, &unit(TILE, 0, 64)).expect("render");
    let mut summed = TileHistogram::new(TILE, s.bins().count());
    for b in 0..4 {
        summed.accumulate(&render_unit(&scene, s, &unit(TILE, b * 16, 16)).expect("render"));
    }
    let mut nonzero = 0;
    for (a, b) in whole.data().iter().zip(summed.data()) {
        assert!((a - b).abs() <= 1e-12 * a.abs().max(b.abs()), "{a} vs {b}");
        nonzero += (*a > 0.0) as usize;
    }
    assert!(nonzero > 10_000, "the tile is lit ({nonzero} values)");
}

/// Rendering a unit twice gives identical histograms and identical chunk bytes.
#[test]
fn rerendering_a_unit_gives_identical_bytes() {
    let scene = Scene::gilded_room();
    let s = small();
    let u = unit(TILE, 16, 8);
    let a = render_unit(&scene, &s, &u).expect("render");
    let b = render_unit(&scene, &s, &u).expect("render");
    assert!(a.data().iter().zip(b.data()).all(|(x, y)| x.to_bits() == y.to_bits()));
    let info = ChunkInfo { job_id: "job-1".into(), unit: u, frame_width: 80, frame_height: 60, bins: 200 };
    let (bytes_a, bytes_b) =
        (encode_chunk(&a, &info, 50).expect("encode"), encode_chunk(&b, &info, 50).expect("encode"));
    assert!(bytes_a == bytes_b, "chunk bytes differ");
}

/// Regression guard for recycled histograms (`lux render` traces each unit
/// into the histogram of one it has merged): a unit traced into the lit
/// histogram of another tile, larger or smaller, gives the sums a fresh
/// histogram gets, bit for bit, its rectangle and its dropped count. A
/// reset that kept the old values (or the old length) would fail here.
#[test]
fn a_unit_traced_into_a_recycled_histogram_equals_a_fresh_one() {
    let scene = Scene::gilded_room();
    let s = small();
    let large = unit(TileRect { x0: 0, y0: 0, width: 48, height: 40 }, 0, 4);
    let small_tile = unit(TILE, 8, 4);
    for (first, second) in [(&large, &small_tile), (&small_tile, &large)] {
        let recycled = render_unit(&scene, &s, first).expect("render");
        assert!(recycled.data().iter().filter(|&&v| v > 0.0).count() > 1000, "the recycled histogram is lit");
        let fresh = render_unit(&scene, &s, second).expect("render");
        let reused = render_unit_reusing(&scene, &s, second, recycled).expect("render");
        assert_eq!((reused.rect(), reused.bins(), reused.dropped), (fresh.rect(), fresh.bins(), fresh.dropped));
        assert_eq!(reused.data().len(), fresh.data().len());
        let differ = fresh.data().iter().zip(reused.data()).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        assert_eq!(differ, 0, "{differ} of {} sums differ", fresh.data().len());
    }
}

/// The thread count does not change a bit: each pixel's samples are summed
/// in order on one thread.
#[test]
fn thread_count_does_not_matter() {
    let scene = Scene::gilded_room();
    let s = small();
    let u = unit(TILE, 0, 4);
    let with_threads = |n| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("pool");
        pool.install(|| render_unit(&scene, &s, &u).expect("render"))
    };
    let one = with_threads(1);
    let three = with_threads(3);
    assert!(one.data().iter().zip(three.data()).all(|(x, y)| x.to_bits() == y.to_bits()));
}

/// A pixel's samples do not depend on the tile it is rendered in.
#[test]
fn tiling_does_not_matter() {
    let scene = Scene::gilded_room();
    let s = small();
    let big = render_unit(&scene, &s, &unit(TILE, 0, 4)).expect("render");
    let small_tile = TileRect { x0: 30, y0: 20, width: 5, height: 3 };
    let part = render_unit(&scene, &s, &unit(small_tile, 0, 4)).expect("render");
    for y in 0..3 {
        for x in 0..5 {
            let a = big.pixel(x + 30 - TILE.x0, y + 20 - TILE.y0);
            let b = part.pixel(x, y);
            assert!(a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
    }
}
