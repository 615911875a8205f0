//! Physics against geometry and closed forms (ARCHITECTURE.md, invariant 1).

use crate::support::{closed_box, full_frame, mean_and_error, settings};
use glam::DVec3;
use lux_common::SPEED_OF_LIGHT_M_PER_S as C;
use lux_common::estimator::Estimator;
use lux_common::render::{render_unit, render_unit_steady};
use lux_common::scene::{Scene, SceneSpec};
use lux_common::settings::{PulseShape, RenderSettingsSpec};

/// With a delta pulse, nothing arrives before the bin of
/// (|camera − light centre| − r) / c, which ARCHITECTURE.md ("The default scene") gives as bin 94, and
/// each pixel that sees the emitter first lights up in the bin of its own
/// camera → emitter distance.
#[test]
fn direct_light_arrives_in_the_geometric_bin() {
    let scene = Scene::gilded_room();
    let s = settings(RenderSettingsSpec { width: 64, height: 48, spp: 4, sigma_ps: 0.0, ..Default::default() });
    let hist = render_unit(&scene, &s, &full_frame(&s, 0, 4)).expect("render");

    let camera_pos = DVec3::new(0.0, 0.27, 0.85);
    let light_center = DVec3::new(0.0, 0.50, -0.30);
    let nearest_m = (camera_pos - light_center).length() - 0.04;
    let dt = s.bins().dt_s();
    let expected = (nearest_m / C / dt).floor() as usize;
    assert_eq!(expected, 94, "ARCHITECTURE.md's first lit bin");

    let curve = hist.sum_over_pixels();
    let first_lit = curve.iter().position(|rgb| rgb.iter().any(|&v| v > 0.0)).expect("some light");
    assert_eq!(first_lit, expected);

    // Per pixel: the first lit bin lies between the bins of the shortest and
    // longest camera → emitter distance over the pixel's footprint (a 9×9
    // grid including its corners; ±1 bin for what the grid misses).
    let camera = scene.camera(64.0 / 48.0);
    let emitter = scene.lights()[0];
    let mut seen = 0;
    for y in 0..48u32 {
        for x in 0..64u32 {
            let mut lengths = Vec::new();
            for i in 0..=8 {
                for j in 0..=8 {
                    let ray = camera.ray((x as f64 + i as f64 / 8.0) / 64.0, (y as f64 + j as f64 / 8.0) / 48.0);
                    if let Some(hit) = scene.intersect(&ray, f64::INFINITY) {
                        if hit.object == emitter {
                            lengths.push(hit.hit.t_m);
                        }
                    }
                }
            }
            if lengths.len() < 81 {
                continue; // only pixels that see the emitter over their whole footprint
            }
            seen += 1;
            let lo = lengths.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = lengths.iter().cloned().fold(0.0, f64::max);
            let first = (0..s.bins().count()).find(|&k| hist.get(x, y, k, 0) > 0.0).expect("lit pixel") as i64;
            let (lo_bin, hi_bin) = ((lo / C / dt).floor() as i64, (hi / C / dt).floor() as i64);
            assert!(
                first >= lo_bin - 1 && first <= hi_bin + 1,
                "pixel ({x},{y}): first lit bin {first}, geometry {lo_bin}..={hi_bin}"
            );
            assert!(first >= expected as i64);
        }
    }
    assert!(seen >= 4, "the emitter covers several pixels at 64×48 ({seen})");
}

/// ARCHITECTURE.md, "The default scene": with the 50 ps Gaussian, the frame's summed energy
/// curve crosses 1 % of its peak at bin 91 and peaks at bin 95 (figures from
/// an independent renderer). 80×60 at 16 spp with NEE; the peak is the
/// directly seen emitter, whose samples are noise-free in time.
#[test]
fn energy_curve_matches_independent_renderer() {
    let scene = Scene::gilded_room();
    let s = settings(RenderSettingsSpec { width: 80, height: 60, spp: 16, ..Default::default() });
    let hist = render_unit(&scene, &s, &full_frame(&s, 0, 16)).expect("render");
    let energy: Vec<f64> = hist.sum_over_pixels().iter().map(|rgb| rgb.iter().sum()).collect();
    let (peak_bin, peak) =
        energy.iter().enumerate().fold((0, 0.0), |best, (k, &e)| if e > best.1 { (k, e) } else { best });
    assert_eq!(peak_bin, 95);
    let crossing = energy.iter().position(|&e| e >= 0.01 * peak).expect("crossing");
    assert_eq!(crossing, 91);
}

/// The sum over bins of a transient render equals the
/// steady-state render of the same paths, for each estimator and pulse.
/// Tolerance 1e-10 relative: the two differ only by f64 summation order and
/// the Gaussian's 1.2e-15 of mass beyond ±8σ.
#[test]
fn sum_over_bins_equals_steady_state() {
    let scene = closed_box();
    for estimator in [Estimator::Nee, Estimator::Connect, Estimator::Brute] {
        for pulse in [PulseShape::Gaussian, PulseShape::Box, PulseShape::Delta] {
            let s = settings(RenderSettingsSpec {
                width: 24,
                height: 18,
                spp: 8,
                bins: 600,
                dt_ps: 100.0,
                pulse,
                estimator,
                ..Default::default()
            });
            let unit = full_frame(&s, 0, 8);
            let transient = render_unit(&scene, &s, &unit).expect("render").sum_over_bins();
            let steady = render_unit_steady(&scene, &s, &unit).expect("render");
            let mut lit = 0;
            for (t, st) in transient.iter().zip(&steady) {
                for c in 0..3 {
                    assert!(
                        (t[c] - st[c]).abs() <= 1e-10 * st[c].abs().max(1e-300),
                        "{estimator:?} {pulse:?}: {} vs {}",
                        t[c],
                        st[c]
                    );
                    lit += (st[c] > 0.0) as usize;
                }
            }
            // Brute force at 8 spp finds the 5 cm light in few pixels; a tenth
            // of the values lit is enough to make the comparison meaningful.
            assert!(lit > steady.len() * 3 / 10, "{estimator:?}: too few lit values ({lit})");
        }
    }
}

/// A sphere light of radius r and radiance Le whose centre is at distance d
/// from a Lambertian floor point, fully above its horizon, gives irradiance
/// E = π·Le·(r/d)²·cos θ, so the floor's outgoing radiance is ρ·Le·(r/d)²·cos θ.
struct FloorUnderSphere {
    albedo: f64,
    radiance: f64,
    center: DVec3,
    radius: f64,
}

impl FloorUnderSphere {
    fn scene(&self) -> Scene {
        let json = format!(
            r#"{{"camera": {{"look_from": [0, 1.5, 2.5], "look_at": [0, 0, 0], "up": [0, 1, 0], "vfov_deg": 40}},
                "objects": [
                  {{"shape": {{"type": "quad", "corner": [-10, 0, -10], "edge_u": [0, 0, 20], "edge_v": [20, 0, 0]}}, "material": {{"type": "lambertian", "albedo": [{a}, {a}, {a}]}}}},
                  {{"shape": {{"type": "sphere", "center": {c:?}, "radius": {r}}}, "material": {{"type": "emitter", "radiance": [{l}, {l}, {l}]}}}}
                ]}}"#,
            a = self.albedo,
            c = self.center.to_array(),
            r = self.radius,
            l = self.radiance
        );
        SceneSpec::parse(&json).expect("valid")
    }

    fn radiance_at(&self, p: DVec3) -> f64 {
        let to = self.center - p;
        let d = to.length();
        self.albedo * self.radiance * (self.radius / d).powi(2) * (to.y / d)
    }
}

/// An analytic one-bounce scene. Each floor pixel's
/// steady radiance matches the closed form averaged over the pixel footprint
/// (8×8 midpoint quadrature; its error is below 1e-5 relative for this smooth
/// integrand) within 5 standard errors estimated from 64 independent batches (Student t with 63 dof: p ≈ 5e-6 per pixel, ~0.2 % over the ~360 pixel checks),
/// for both estimators. Then its arrival times: with a delta pulse and 10 ps
/// bins (an 80 ns window, past the longest such path), a pixel's light spans the bins between the shortest and longest
/// camera → floor → visible-light-surface lengths over its footprint.
#[test]
fn sphere_light_over_lambertian_quad_matches_closed_form() {
    let setup = FloorUnderSphere { albedo: 0.5, radiance: 10.0, center: DVec3::new(0.2, 0.6, -0.3), radius: 0.2 };
    let scene = setup.scene();
    let (w, h) = (16u32, 12u32);
    let camera = scene.camera(w as f64 / h as f64);
    let footprint = |x: u32, y: u32, n: u32, edges: bool| -> Option<Vec<DVec3>> {
        let mut points = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (fi, fj) = if edges {
                    (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64)
                } else {
                    ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64)
                };
                let ray = camera.ray((x as f64 + fi) / w as f64, (y as f64 + fj) / h as f64);
                let hit = scene.intersect(&ray, f64::INFINITY)?;
                if hit.object != 0 {
                    return None;
                }
                points.push(hit.hit.point);
            }
        }
        Some(points)
    };

    // Pixels next to the light's silhouette are skipped: a jittered camera
    // ray may graze the emitter where no quadrature point does. "Clear" means
    // a 12×12 grid over the pixel grown by half a pixel each side sees floor only.
    let clear_of_light = |x: u32, y: u32| {
        (0..12).all(|i| {
            (0..12).all(|j| {
                let (fi, fj) = (-0.5 + 2.0 * i as f64 / 11.0, -0.5 + 2.0 * j as f64 / 11.0);
                let ray = camera.ray((x as f64 + fi) / w as f64, (y as f64 + fj) / h as f64);
                scene.intersect(&ray, f64::INFINITY).is_none_or(|hit| hit.object == 0)
            })
        })
    };

    for (estimator, batch_spp) in [(Estimator::Nee, 16), (Estimator::Brute, 1024)] {
        let s =
            settings(RenderSettingsSpec { width: w, height: h, spp: 64 * batch_spp, estimator, ..Default::default() });
        let batches: Vec<Vec<[f64; 3]>> = (0..64)
            .map(|b| render_unit_steady(&scene, &s, &full_frame(&s, b * batch_spp, batch_spp)).expect("render"))
            .collect();
        let mut checked = 0;
        for y in 0..h {
            for x in 0..w {
                let Some(points) = footprint(x, y, 8, false) else { continue };
                if !clear_of_light(x, y) {
                    continue;
                }
                // Brute force sees the light only when a cosine-sampled
                // direction hits it, with probability ≈ (r/d)²·cos θ; where
                // a batch expects fewer than 10 such hits its spread is no
                // estimate of its error, so those pixels are not judged.
                let hit_probability = points
                    .iter()
                    .map(|&p| {
                        let to = setup.center - p;
                        (setup.radius / to.length()).powi(2) * to.y / to.length()
                    })
                    .fold(f64::INFINITY, f64::min);
                if estimator == Estimator::Brute && hit_probability * (batch_spp as f64) < 10.0 {
                    continue;
                }
                let analytic = points.iter().map(|&p| setup.radiance_at(p)).sum::<f64>() / points.len() as f64;
                let i = (y * w + x) as usize;
                let per_batch: Vec<f64> = batches.iter().map(|b| b[i][0] / batch_spp as f64).collect();
                let (mean, err) = mean_and_error(&per_batch);
                assert!(
                    (mean - analytic).abs() < 5.0 * err + 1e-5 * analytic,
                    "{estimator:?} pixel ({x},{y}): {mean} ± {err}, closed form {analytic}"
                );
                checked += 1;
            }
        }
        let required = if estimator == Estimator::Nee { 150 } else { 40 };
        assert!(checked > required, "{estimator:?}: only {checked} pixels checked");
    }

    let s = settings(RenderSettingsSpec {
        width: w,
        height: h,
        spp: 16,
        bins: 8000,
        dt_ps: 10.0,
        sigma_ps: 0.0,
        ..Default::default()
    });
    let hist = render_unit(&scene, &s, &full_frame(&s, 0, 16)).expect("render");
    let dt = s.bins().dt_s();
    let origin = camera.origin();
    for y in 0..h {
        for x in 0..w {
            let Some(points) = footprint(x, y, 9, true) else { continue };
            if !clear_of_light(x, y) {
                continue;
            }
            let shortest = points.iter().map(|&p| (p - origin).length() + (setup.center - p).length() - setup.radius);
            let longest = points.iter().map(|&p| {
                let d = (setup.center - p).length();
                (p - origin).length() + (d * d - setup.radius * setup.radius).sqrt()
            });
            let lo = (shortest.fold(f64::INFINITY, f64::min) / C / dt).floor() as i64;
            let hi = (longest.fold(0.0, f64::max) / C / dt).floor() as i64;
            let lit: Vec<i64> =
                (0..s.bins().count()).filter(|&k| hist.get(x, y, k, 0) > 0.0).map(|k| k as i64).collect();
            let (Some(&first), Some(&last)) = (lit.first(), lit.last()) else { panic!("pixel ({x},{y}) is dark") };
            assert!(
                first >= lo - 1 && last <= hi + 1,
                "pixel ({x},{y}): light in bins {first}..={last}, geometry {lo}..={hi}"
            );
        }
    }
}

/// Light inside glass travels n times its geometric length of optical path.
/// An emitter wall 2 m from the camera seen straight through a glass sphere
/// (n = 1.5, radius 0.5 m, centred on the axis): the central pixel's light
/// arrives after (2 + (n − 1)·2r)/c = 2.5 m/c, not 2 m/c. With a delta pulse
/// and 1 ps bins (0.3 mm of light) over 6–9 ns, which holds both candidate
/// times, the first lit bin must be that bin, ±1 for the off-axis spread of a
/// 0.05° pixel.
#[test]
fn dielectric_delays_light_by_its_optical_path() {
    let json = r#"{"camera": {"look_from": [0, 0, 0], "look_at": [0, 0, -1], "up": [0, 1, 0], "vfov_deg": 0.5},
        "objects": [
          {"shape": {"type": "quad", "corner": [-5, -5, -2], "edge_u": [10, 0, 0], "edge_v": [0, 10, 0]}, "material": {"type": "emitter", "radiance": [1, 1, 1]}},
          {"shape": {"type": "sphere", "center": [0, 0, -1], "radius": 0.5}, "material": {"type": "dielectric", "ior": 1.5}}
        ]}"#;
    let scene = SceneSpec::parse(json).expect("valid");
    let s = settings(RenderSettingsSpec {
        width: 11,
        height: 11,
        spp: 64,
        bins: 3000,
        dt_ps: 1.0,
        t0_ps: 6000.0,
        sigma_ps: 0.0,
        ..Default::default()
    });
    let hist = render_unit(&scene, &s, &full_frame(&s, 0, 64)).expect("render");
    let first = (0..s.bins().count()).find(|&k| hist.get(5, 5, k, 0) > 0.0).expect("the centre pixel is lit") as i64;
    let expected = ((2.5 / C - s.bins().t0_s()) / s.bins().dt_s()).floor() as i64;
    let vacuum = ((2.0 / C - s.bins().t0_s()) / s.bins().dt_s()).floor() as i64;
    assert!(
        (first - expected).abs() <= 1,
        "first lit bin {first}, optical path gives {expected} (vacuum would be {vacuum})"
    );
}
