//! The Sobol sampler converges to the same transient render as the independent one.

use crate::support::{full_frame, largest_z, settings, window_statistics};
use lux_common::render::render_unit;
use lux_common::sampler::Sampler;
use lux_common::scene::Scene;
use lux_common::settings::RenderSettingsSpec;

/// Per-replicate statistics of a 40×30 NEE render of the default scene at
/// `spp`: the energy of each channel in four time windows (bins 0–99,
/// 100–119, 120–149, 150–199). Replicate r uses seed 1000 + r, so for the
/// Sobol sampler each replicate is an independent randomisation (batches of
/// one seed would not be independent: they share one scrambled sequence).
fn replicate_statistics(sampler: Sampler, replicates: u64, spp: u64) -> Vec<Vec<f64>> {
    let scene = Scene::gilded_room();
    (0..replicates)
        .map(|r| {
            let s = settings(RenderSettingsSpec {
                width: 40,
                height: 30,
                spp,
                seed: 1000 + r,
                sampler,
                ..Default::default()
            });
            let curve = render_unit(&scene, &s, &full_frame(&s, 0, spp)).expect("render").sum_over_pixels();
            window_statistics(&curve, spp)
        })
        .collect()
}

/// 48 replicates × 8 spp per sampler. Threshold |z| < 4.5 for each of the
/// 12 statistics (Welch's z from the replicate spreads): with 47 degrees of
/// freedom a true-null |t| exceeds 4.5 with probability ≈ 5e-5, so ≈ 6e-4
/// for the family. The test can fail: the same Sobol statistics scaled by
/// 1.05 (a 5 % bias) are rejected.
#[test]
fn sobol_and_independent_agree_on_default_scene() {
    let independent = replicate_statistics(Sampler::Independent, 48, 8);
    let sobol = replicate_statistics(Sampler::Sobol, 48, 8);
    let agree = largest_z(&independent, &sobol);
    assert!(agree < 4.5, "largest |z| {agree}");
    let biased: Vec<Vec<f64>> = sobol.iter().map(|s| s.iter().map(|v| v * 1.05).collect()).collect();
    let power = largest_z(&independent, &biased);
    assert!(power > 4.5, "a 5 % bias should be detected; largest |z| {power}");
}
