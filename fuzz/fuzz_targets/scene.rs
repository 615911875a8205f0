//! Arbitrary bytes as a scene file and as a job spec (scene + settings +
//! tiling): parsing and validation answer an error or a scene, never panic.

#![no_main]

use libfuzzer_sys::fuzz_target;
use lux_common::job::JobSpec;
use lux_common::scene::SceneSpec;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(scene) = SceneSpec::parse(text) {
            // What the planner and the integrator ask of every valid scene.
            let _ = scene.earliest_arrival_s();
            let _ = scene.camera(4.0 / 3.0);
        }
    }
    if let Ok(spec) = serde_json::from_slice::<JobSpec>(data) {
        if let Ok(valid) = spec.validate() {
            let _ = valid.tile_count();
            let _ = valid.settings.empty_leading_bins(valid.scene.earliest_arrival_s());
        }
    }
});
