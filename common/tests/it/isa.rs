//! The tracer's copies (baseline, AVX2 with FMA, AVX-512) trace the same histograms.

use crate::support::{full_frame, scenes_dir, settings};
use lux_common::estimator::Estimator;
use lux_common::isa::Isa;
use lux_common::render::render_unit_on;
use lux_common::sampler::Sampler;
use lux_common::scene::Scene;
use lux_common::scene_file::load;
use lux_common::settings::RenderSettingsSpec;
use std::collections::BTreeMap;

#[test]
fn copies_are_named_as_they_name_themselves() {
    assert_eq!(Isa::named("baseline"), Ok(Isa::Baseline));
    assert_eq!(Isa::named(Isa::best().name()), Ok(Isa::best()));
    let err = Isa::named("sse9").expect_err("no such set");
    assert!(err.contains("sse9") && err.contains("baseline, avx2 or avx512"), "{err}");
}

/// Regression guard for the dispatch: each wider copy this CPU can run (AVX2
/// with FMA, AVX-512) gives the baseline's sums bit for bit, for each
/// estimator and sampler, in the gilded room (the sphere batch) and the
/// Cornell box (quads and meshes: the BVH). On a CPU without AVX2 and FMA
/// there is one copy, and the test says so rather than compare it with itself.
#[test]
fn every_copy_traces_the_baselines_histograms() {
    let wider: Vec<Isa> = [Isa::avx2(), Isa::avx512()].into_iter().flatten().collect();
    if wider.is_empty() {
        eprintln!("this CPU has no AVX2 and FMA: one copy of the tracer, nothing to compare");
        return;
    }
    if Isa::avx512().is_none() {
        eprintln!("this CPU has no AVX-512: only the AVX2 copy is compared");
    }
    let loaded = load(&scenes_dir().join("cornell-box.xml"), &BTreeMap::new()).expect("shipped scene loads");
    let cornell = loaded.scene.validate_with(&loaded.assets()).expect("valid");
    // The Cornell box's own window (its light arrives after the default 8 ns).
    let cornell_window = loaded.defaults.apply_to(&RenderSettingsSpec::default());
    let scenes = [
        ("gilded room", Scene::gilded_room(), RenderSettingsSpec::default()),
        ("Cornell box", cornell, cornell_window),
    ];
    let runs = [
        (Estimator::Nee, Sampler::Sobol),
        (Estimator::Brute, Sampler::Independent),
        (Estimator::Connect, Sampler::Sobol),
    ];
    for (name, scene, base) in &scenes {
        for (estimator, sampler) in runs {
            let s = settings(RenderSettingsSpec { width: 32, height: 24, spp: 8, estimator, sampler, ..base.clone() });
            let unit = full_frame(&s, 0, 8);
            let base = render_unit_on(scene, &s, &unit, Isa::Baseline).expect("render");
            for &isa in &wider {
                let wide = render_unit_on(scene, &s, &unit, isa).expect("render");
                let label = format!("{name}, {estimator:?}, {sampler:?}, {}", isa.name());
                assert!(base.data().iter().any(|&v| v > 0.0), "{label}: the unit caught light");
                let differ = base.data().iter().zip(wide.data()).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
                assert_eq!(differ, 0, "{label}: {differ} of {} sums differ", base.data().len());
                assert_eq!(base.dropped, wide.dropped, "{label}");
            }
        }
    }
}
