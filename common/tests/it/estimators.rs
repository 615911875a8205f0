//! Brute force and next-event estimation agree on the default scene (issue 2, check 4).

use crate::support::{full_frame, largest_z, settings, window_statistics};
use glam::DVec3;
use lux_common::estimator::Estimator;
use lux_common::render::render_unit;
use lux_common::scene::{MaterialSpec, Scene, gilded_room_spec};
use lux_common::settings::RenderSettingsSpec;

/// Per-batch statistics of a 40×30 render of the default scene: the energy
/// of each channel in four time windows (bins 0–99, 100–119, 120–149,
/// 150–199): before and through the direct arrival, the first bounces, the
/// late tail.
fn batch_statistics(scene: &Scene, estimator: Estimator, batches: u64, batch_spp: u64) -> Vec<Vec<f64>> {
    let s = settings(RenderSettingsSpec {
        width: 40,
        height: 30,
        spp: batches * batch_spp,
        estimator,
        ..Default::default()
    });
    (0..batches)
        .map(|b| {
            let curve =
                render_unit(scene, &s, &full_frame(&s, b * batch_spp, batch_spp)).expect("render").sum_over_pixels();
            window_statistics(&curve, batch_spp)
        })
        .collect()
}

/// Sample counts: brute 64 batches × 16 spp, NEE 64 batches × 4 spp, at
/// 40×30 (brute needs more: few of its paths find the 4 cm emitter).
/// Threshold |z| < 4.5 for each of the 12 statistics: with 63 degrees of
/// freedom a true-null |t| exceeds 4.5 with probability ≈ 3e-5, so ≈ 4e-4
/// for the family. The second half shows the test has power: the same
/// comparison against a scene whose emitter is 10 % brighter fails.
#[test]
fn brute_and_nee_agree_on_default_scene() {
    let scene = Scene::gilded_room();
    let brute = batch_statistics(&scene, Estimator::Brute, 64, 16);
    let nee = batch_statistics(&scene, Estimator::Nee, 64, 4);
    let z = largest_z(&brute, &nee);
    assert!(z < 4.5, "brute and NEE differ: largest |z| = {z:.2}");

    let mut brighter = gilded_room_spec();
    let emitter =
        brighter.objects.iter_mut().find(|o| matches!(o.material, MaterialSpec::Emitter { .. })).expect("emitter");
    let radiance = DVec3::new(50.0, 38.0, 18.0) * 1.1;
    emitter.material = MaterialSpec::Emitter { radiance: radiance.to_array() };
    let nee_brighter = batch_statistics(&brighter.validate().expect("valid"), Estimator::Nee, 64, 4);
    let z = largest_z(&brute, &nee_brighter);
    assert!(z > 4.5, "a 10 % brighter emitter went unnoticed: largest |z| = {z:.2}");
}
