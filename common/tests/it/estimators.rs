//! Brute force, next-event estimation and NEE with light-vertex connections agree (ARCHITECTURE.md, invariant 1).

use crate::support::{
    MapAssets, WINDOWS, closed_box, full_frame, largest_z, mean_and_error, settings, statistics_in, window_statistics,
};
use glam::DVec3;
use lux_common::estimator::Estimator;
use lux_common::render::render_unit;
use lux_common::scene::{MaterialSpec, Scene, gilded_room_spec, sha256_hex};
use lux_common::settings::RenderSettingsSpec;

/// Six windows of the default 200 bins, finer than [`WINDOWS`] after the
/// first arrival (bin ~100), where light by way of a second and third
/// surface arrives: a connection deposited at the wrong optical length
/// moves energy between them.
const FINE_WINDOWS: [(usize, usize); 6] = [(0, 100), (100, 110), (110, 120), (120, 135), (135, 150), (150, 200)];

/// Per-batch statistics of a 40×30 render of `scene`: the energy of each
/// channel in each of `windows`.
fn batch_statistics(
    scene: &Scene,
    estimator: Estimator,
    batches: u64,
    batch_spp: u64,
    windows: &[(usize, usize)],
) -> Vec<Vec<f64>> {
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
            statistics_in(windows, &curve, batch_spp)
        })
        .collect()
}

/// The default scene with its emitter 10 % brighter: what the agreement
/// tests must tell apart.
fn brighter_gilded_room() -> Scene {
    let mut brighter = gilded_room_spec();
    let emitter =
        brighter.objects.iter_mut().find(|o| matches!(o.material, MaterialSpec::Emitter { .. })).expect("emitter");
    emitter.material = MaterialSpec::Emitter { radiance: (DVec3::new(50.0, 38.0, 18.0) * 1.1).to_array() };
    brighter.validate().expect("valid")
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
    let brute = batch_statistics(&scene, Estimator::Brute, 64, 16, &WINDOWS);
    let nee = batch_statistics(&scene, Estimator::Nee, 64, 4, &WINDOWS);
    let z = largest_z(&brute, &nee);
    assert!(z < 4.5, "brute and NEE differ: largest |z| = {z:.2}");

    let nee_brighter = batch_statistics(&brighter_gilded_room(), Estimator::Nee, 64, 4, &WINDOWS);
    let z = largest_z(&brute, &nee_brighter);
    assert!(z > 4.5, "a 10 % brighter emitter went unnoticed: largest |z| = {z:.2}");
}

/// Emitters on triangles, quads and spheres in one scene, picked by power:
/// NEE (area sampling converted to solid angle on the mesh and quad, the
/// cone on the sphere, MIS pdfs including the pick probability) agrees with
/// brute force, which samples no light. The closed box of quads with a
/// two-triangle ceiling light, a quad light on a wall and the box's sphere
/// light; 20 × 20 at 32 batches each (brute 16 spp, NEE 4 spp); |z| < 4.5
/// over the 12 window statistics as in the default-scene test (with 31
/// degrees of freedom the family's false-alarm rate is ≈ 2e-3).
#[test]
fn brute_and_nee_agree_with_mesh_quad_and_sphere_lights() {
    let obj = b"v 0.35 0.99 0.35\nv 0.65 0.99 0.35\nv 0.65 0.99 0.65\nv 0.35 0.99 0.65\nf 1 2 3 4\n".to_vec();
    let mut spec = closed_box().spec().clone();
    let extra = format!(
        r#"[{{"shape": {{"type": "mesh", "file": "light.obj", "sha256": "{}"}}, "material": {{"type": "emitter", "radiance": [8, 7, 6]}}}},
            {{"shape": {{"type": "quad", "corner": [0.01, 0.3, 0.3], "edge_u": [0, 0.2, 0], "edge_v": [0, 0, 0.2]}}, "material": {{"type": "emitter", "radiance": [2, 3, 4]}}}}]"#,
        sha256_hex(&obj)
    );
    spec.objects.extend(serde_json::from_str::<Vec<lux_common::scene::ObjectSpec>>(&extra).expect("objects"));
    let mut assets = MapAssets::default();
    assets.0.insert("light.obj".into(), obj);
    let scene = spec.validate_with(&assets).expect("valid");
    assert_eq!(scene.lights().len(), 3);
    let stats = |scene: &Scene, estimator, spp: u64| -> Vec<Vec<f64>> {
        let s = settings(RenderSettingsSpec { width: 20, height: 20, spp: 32 * spp, estimator, ..Default::default() });
        (0..32)
            .map(|b| {
                let curve = render_unit(scene, &s, &full_frame(&s, b * spp, spp)).expect("render").sum_over_pixels();
                window_statistics(&curve, spp)
            })
            .collect()
    };
    let brute = stats(&scene, Estimator::Brute, 16);
    let z = largest_z(&brute, &stats(&scene, Estimator::Nee, 4));
    assert!(z < 4.5, "brute and NEE differ with three kinds of light: largest |z| = {z:.2}");
    // Light paths start uniformly by area on each kind of light (`Shape::sample_area`).
    let z = largest_z(&brute, &stats(&scene, Estimator::Connect, 4));
    assert!(z < 4.5, "brute and connect differ with three kinds of light: largest |z| = {z:.2}");
    // Power: the mesh light 30 % brighter is caught (it holds a smaller share
    // of the light than the default scene's one emitter, hence 30 %, not 10 %).
    let mut brighter = spec.clone();
    let mesh_light = brighter.objects.len() - 2;
    brighter.objects[mesh_light].material = MaterialSpec::Emitter { radiance: [10.4, 9.1, 7.8] };
    let z = largest_z(&brute, &stats(&brighter.validate_with(&assets).expect("valid"), Estimator::Nee, 4));
    assert!(z > 4.5, "a 30 % brighter mesh light went unnoticed: largest |z| = {z:.2}");
}

/// NEE and NEE with light-vertex connections agree on the default scene,
/// whose emitter hangs 1 cm under the ceiling (the spot the connections
/// are for), 64 batches × 4 spp each at 40 × 30; |z| < 4.5 over the 18
/// statistics (family false-alarm rate ≈ 6e-4 with 63 degrees of freedom).
/// Power: a 10 % brighter emitter under `connect` is caught.
#[test]
fn nee_and_connect_agree_on_default_scene() {
    let scene = Scene::gilded_room();
    let nee = batch_statistics(&scene, Estimator::Nee, 64, 4, &FINE_WINDOWS);
    let connect = batch_statistics(&scene, Estimator::Connect, 64, 4, &FINE_WINDOWS);
    let z = largest_z(&nee, &connect);
    assert!(z < 4.5, "NEE and connect differ: largest |z| = {z:.2}");

    let z = largest_z(&nee, &batch_statistics(&brighter_gilded_room(), Estimator::Connect, 64, 4, &FINE_WINDOWS));
    assert!(z > 4.5, "a 10 % brighter emitter went unnoticed under connect: largest |z| = {z:.2}");
}

/// The same in the closed box, with the glass sphere (no connection is
/// made from inside it), fuzzy metal and quad walls the default scene
/// lacks; 20 × 20, 48 batches × 4 spp each, 600 bins of 100 ps (every
/// arrival inside). The camera sees the light 0.6 m away (bin ~20), so
/// the windows are bins 0–20, 20–30, 30–45, 45–70 and 70–600; |z| < 4.5
/// over the 15 statistics.
#[test]
fn nee_and_connect_agree_in_the_closed_box() {
    let scene = closed_box();
    let windows = [(0, 20), (20, 30), (30, 45), (45, 70), (70, 600)];
    let stats = |estimator| -> Vec<Vec<f64>> {
        let s = settings(RenderSettingsSpec {
            width: 20,
            height: 20,
            spp: 48 * 4,
            bins: 600,
            dt_ps: 100.0,
            estimator,
            ..Default::default()
        });
        (0..48)
            .map(|b| {
                let curve = render_unit(&scene, &s, &full_frame(&s, b * 4, 4)).expect("render").sum_over_pixels();
                statistics_in(&windows, &curve, 4)
            })
            .collect()
    };
    let z = largest_z(&stats(Estimator::Nee), &stats(Estimator::Connect));
    assert!(z < 4.5, "NEE and connect differ in the closed box: largest |z| = {z:.2}");
}

/// What the connections are for: on the default scene the light that
/// reaches the camera after the first arrival (bins 120–199) is far less
/// noisy with them at the same samples per pixel. The batches' spread of
/// that energy must be at most 0.8 of NEE's. Measured with these fixed
/// seeds: 0.62; with `connection_pdf` returning zero (no connection
/// counts, NEE's weights as before), 1.09, and this test fails. Each spread,
/// from 64 batches, is known to ~9 %.
#[test]
fn connect_lowers_the_noise_of_light_from_the_spot_above_the_emitter() {
    let scene = Scene::gilded_room();
    let spread = |estimator| {
        let late: Vec<f64> =
            batch_statistics(&scene, estimator, 64, 4, &FINE_WINDOWS).iter().map(|s| s[9..].iter().sum()).collect();
        mean_and_error(&late).1
    };
    let ratio = spread(Estimator::Connect) / spread(Estimator::Nee);
    assert!(ratio < 0.8, "connect's spread is {ratio:.3} of NEE's");
}
