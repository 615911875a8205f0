//! A path ended at the horizon (past the window's end and the pulse's tail, itself or by its distance to the emitters) loses no light in the window.
//!
//! The integrator stops a path once its optical length passes
//! `PathSettings::horizon_m`, or once that length plus its distance to
//! every emitter's bounding sphere does, and skips a shadow ray or
//! connection whose light would arrive past it. That must not change one
//! bit of the volume: the same paths traced to their end (an infinite
//! horizon) deposit the same values, for every estimator, pulse and kernel
//! (the Gaussian's table and its direct sum), for lights of every shape, in
//! windows that cut most paths and in one that ends before any light can
//! arrive. And the comparison can fail: a horizon at the window's end,
//! without the pulse's tail, loses light.

use crate::support::{closed_box, settings};
use glam::DVec3;
use lux_common::estimator::{Estimator, PathSettings};
use lux_common::integrator::trace_path;
use lux_common::pulse::arrival_s;
use lux_common::pulse_kernel::DepositKernel;
use lux_common::sampler::SampleStream;
use lux_common::scene::{Scene, SceneSpec};
use lux_common::settings::{PulseShape, RenderSettings, RenderSettingsSpec};

/// What `paths` camera paths deposit into one pixel's bins × RGB, and how
/// many deposits they made.
struct Traced {
    volume: Vec<f64>,
    deposits: u64,
}

fn trace(scene: &Scene, s: &RenderSettings, path: &PathSettings, paths: u64) -> Traced {
    let kernel = DepositKernel::new(*s.pulse(), *s.bins());
    let camera = scene.camera(4.0 / 3.0);
    let mut volume = vec![0.0; s.bins().count() as usize * 3];
    let mut deposits = 0;
    for i in 0..paths {
        let mut stream = SampleStream::with_sampler(s.sampler(), 21, i, 0);
        let jitter = stream.next_2d();
        let ray = camera.ray(jitter.x, jitter.y);
        trace_path(scene, ray, &mut stream, path, |length_m, radiance: DVec3| {
            deposits += 1;
            kernel.deposit(arrival_s(length_m), radiance, &mut volume);
        });
    }
    Traced { volume, deposits }
}

/// (t0, bins, dt) in picoseconds: the default 8 ns; a window ending at
/// 4.5 ns, a few centimetres of path after the gilded room's first light
/// (3.78 ns) and half a metre after the closed box's; one that ends before
/// the pulse is emitted.
const WINDOWS: [(f64, u32, f64); 3] = [(0.0, 200, 40.0), (3500.0, 50, 20.0), (-2000.0, 10, 40.0)];

/// A floor and a back wall lit by a quad, a disk and a cube, and with
/// `spheres` small sphere lights as well: past four emitters the scene
/// bounds them by one sphere holding them all.
fn lights_of_every_shape(spheres: usize) -> Scene {
    let mut objects = vec![
        r#"{"shape": {"type": "quad", "corner": [-1, 0, -1], "edge_u": [0, 0, 2], "edge_v": [2, 0, 0]}, "material": {"type": "lambertian", "albedo": [0.8, 0.8, 0.8]}}"#.to_string(),
        r#"{"shape": {"type": "quad", "corner": [-1, 0, -0.5], "edge_u": [2, 0, 0], "edge_v": [0, 1, 0]}, "material": {"type": "lambertian", "albedo": [0.6, 0.7, 0.8]}}"#.to_string(),
        r#"{"shape": {"type": "quad", "corner": [-0.3, 0.6, -0.3], "edge_u": [0.2, 0, 0], "edge_v": [0, 0, 0.2]}, "material": {"type": "emitter", "radiance": [20, 20, 20]}}"#.to_string(),
        r#"{"shape": {"type": "disk", "to_world": [[0.08, 0, 0, 0.3], [0, 0.08, 0, 0.3], [0, 0, 0.08, -0.45], [0, 0, 0, 1]]}, "material": {"type": "emitter", "radiance": [10, 30, 10]}}"#.to_string(),
        r#"{"shape": {"type": "cube", "to_world": [[0.04, 0, 0, 0], [0, 0.04, 0, 0.2], [0, 0, 0.04, -0.2], [0, 0, 0, 1]]}, "material": {"type": "emitter", "radiance": [30, 10, 10]}}"#.to_string(),
    ];
    for k in 0..spheres {
        objects.push(format!(
            r#"{{"shape": {{"type": "sphere", "center": [{}, 0.1, 0.1], "radius": 0.02}}, "material": {{"type": "emitter", "radiance": [40, 40, 10]}}}}"#,
            -0.4 + 0.2 * k as f64
        ));
    }
    let json = format!(
        r#"{{"camera": {{"look_from": [0, 0.3, 0.8], "look_at": [0, 0.25, 0], "up": [0, 1, 0], "vfov_deg": 60}}, "objects": [{}]}}"#,
        objects.join(",")
    );
    SceneSpec::parse(&json).expect("valid scene")
}

#[test]
fn paths_ended_at_the_horizon_deposit_the_same_bits() {
    let scenes = [
        ("gilded room", Scene::gilded_room()),
        ("closed box", closed_box()),
        ("three lights of other shapes", lights_of_every_shape(0)),
        ("five lights", lights_of_every_shape(2)),
    ];
    for (name, scene) in scenes {
        for estimator in [Estimator::Nee, Estimator::Connect, Estimator::Brute] {
            // σ 0.05 ps against 20–40 ps bins is the direct sum's Gaussian, not the table's.
            for (pulse, sigma_ps) in [
                (PulseShape::Gaussian, 50.0),
                (PulseShape::Gaussian, 0.05),
                (PulseShape::Box, 50.0),
                (PulseShape::Delta, 0.0),
            ] {
                for (t0_ps, bins, dt_ps) in WINDOWS {
                    let s = settings(RenderSettingsSpec {
                        estimator,
                        pulse,
                        sigma_ps,
                        t0_ps,
                        bins,
                        dt_ps,
                        ..Default::default()
                    });
                    let case = format!("{name}, {estimator:?}, {pulse:?} σ {sigma_ps} ps, window from {t0_ps} ps");
                    // Brute force finds the closed box's 5 cm light by chance only.
                    let paths = if estimator == Estimator::Brute { 30_000 } else { 3000 };
                    let cut = trace(&scene, &s, s.path(), paths);
                    let whole = trace(&scene, &s, &PathSettings { horizon_m: f64::INFINITY, ..*s.path() }, paths);
                    assert!(
                        cut.volume.iter().zip(&whole.volume).all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{case}: the horizon changed the volume"
                    );
                    // The horizon must have cut something, or this compares nothing.
                    assert!(cut.deposits < whole.deposits, "{case}: no deposit was cut ({})", cut.deposits);
                    if t0_ps < 0.0 {
                        assert_eq!(cut.deposits, 0, "{case}: light past a window that ends before emission");
                    } else {
                        assert!(whole.volume.iter().any(|&v| v > 0.0), "{case}: the window holds no light");
                    }
                }
            }
        }
    }
}

/// The margin is needed: a horizon at the window's end, without the
/// pulse's 8σ tail, drops light that the tail carries back into the window.
#[test]
fn a_horizon_without_the_pulses_tail_loses_light() {
    let (t0_ps, bins, dt_ps) = WINDOWS[1];
    let s = settings(RenderSettingsSpec { t0_ps, bins, dt_ps, ..Default::default() });
    let scene = Scene::gilded_room();
    let end_m = s.bins().end_s() * lux_common::SPEED_OF_LIGHT_M_PER_S;
    assert!(s.path().horizon_m > end_m + 0.1, "the 50 ps pulse's tail is 400 ps, 0.12 m");
    let short = trace(&scene, &s, &PathSettings { horizon_m: end_m, ..*s.path() }, 3000);
    let right = trace(&scene, &s, s.path(), 3000);
    let last_bins = |t: &Traced| t.volume[t.volume.len() - 30..].iter().sum::<f64>();
    assert!(
        last_bins(&short) < last_bins(&right),
        "the window's last bins: {} without the tail, {} with it",
        last_bins(&short),
        last_bins(&right)
    );
}
