//! The BVH against the linear scan it replaced, on random rays in every shipped scene.

use crate::support::{MapAssets, scenes_dir};
use crate::terrain::{large_scene_json, terrain_ply};
use glam::DVec3;
use lux_common::isa::Isa;
use lux_common::ray::Ray;
use lux_common::sampler::SampleStream;
use lux_common::sampling::square_to_uniform_sphere;
use lux_common::scene::{Scene, SceneSpec, sha256_hex};
use lux_common::scene_file::load;
use std::collections::BTreeMap;

/// Rays from points spread over the scene's bounds (and from the camera),
/// uniform directions: closest hits agree exactly in distance (a different
/// primitive only at an exact tie, counted), any-hit agrees with a random
/// skipped object and a random bound.
fn agree(scene: &Scene, rays: u64, lo: DVec3, hi: DVec3, min_hits: u64) -> u64 {
    let aggregate = scene.aggregate();
    let eye = DVec3::from_array(scene.spec().camera.look_from);
    let objects = scene.objects().len() as f64;
    let mut ties = 0;
    let mut hits = 0;
    for i in 0..rays {
        let mut s = SampleStream::new(77, i, 0);
        let (u, w) = (s.next_2d(), s.next_f64());
        let origin = if i % 4 == 0 { eye } else { lo + (hi - lo) * DVec3::new(u.x, u.y, w) };
        let ray = Ray { origin, dir: square_to_uniform_sphere(s.next_2d()) };
        let t_max = if i % 3 == 0 { f64::INFINITY } else { s.next_f64() * (hi - lo).length() };
        let fast = aggregate.closest_hit_bvh(&ray, t_max);
        let slow = aggregate.closest_hit_linear(&ray, t_max);
        if aggregate.scans() {
            // The small-scene scan (spheres batched) answers exactly as the oracle, ties included.
            assert_eq!(aggregate.closest_hit(&ray, t_max), slow, "ray {i}");
        }
        match (fast, slow) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                hits += 1;
                assert_eq!(a.t_m, b.t_m, "ray {i}: {a:?} vs {b:?}");
                if (a.object, a.primitive) != (b.object, b.primitive) {
                    ties += 1;
                }
            }
            other => panic!("ray {i}: {other:?}"),
        }
        let skip = (s.next_f64() * objects) as u32;
        let any = aggregate.any_hit_linear(&ray, t_max, skip);
        assert_eq!(aggregate.any_hit_bvh(&ray, t_max, skip), any, "ray {i}");
        assert_eq!(aggregate.any_hit(&ray, t_max, skip), any, "ray {i}");
    }
    // Enough hits that the comparison means something (many rays are short or leave the scene).
    assert!(hits >= min_hits, "only {hits} of {rays} rays hit");
    ties
}

#[test]
fn bvh_equals_linear_scan_in_the_gilded_room_and_floor_scene() {
    let room = Scene::gilded_room();
    agree(&room, 20_000, DVec3::new(-0.27, 0.0, -0.55), DVec3::new(0.27, 0.55, 0.85), 4_000);
    let text = std::fs::read_to_string(scenes_dir().join("floor-and-light.json")).expect("shipped");
    agree(&SceneSpec::parse(&text).expect("valid"), 20_000, DVec3::splat(-1.0), DVec3::splat(1.0), 2_000);
}

#[test]
fn bvh_equals_linear_scan_in_the_cornell_box() {
    for file in ["cornell-box.xml", "cornell-box.json"] {
        let loaded = load(&scenes_dir().join(file), &BTreeMap::new()).expect("shipped scene loads");
        let scene = loaded.scene.validate_with(&loaded.assets()).expect("valid");
        let ties = agree(&scene, 20_000, DVec3::splat(-1.0), DVec3::new(1.0, 1.0, 3.9), 4_000);
        // Ties only where two triangles share the hit point (their common edge).
        assert!(ties < 20, "{file}: {ties} ties");
    }
}

/// The shipped large scene names the generated terrain by hash; its BVH
/// (1 M triangles) agrees with the scan on fewer rays (each scan is 1 M tests).
#[test]
fn bvh_equals_linear_scan_in_the_large_mesh_scene() {
    let ply = terrain_ply(708);
    let sha = sha256_hex(&ply);
    let shipped = std::fs::read_to_string(scenes_dir().join("large-mesh.json")).expect("shipped");
    assert_eq!(shipped, large_scene_json(&sha), "scenes/large-mesh.json must name the generated terrain");
    let mut assets = MapAssets::default();
    assets.0.insert("meshes/terrain.ply".into(), ply);
    let scene = SceneSpec::parse_with(&shipped, &assets).expect("valid");
    let lux_common::shape::Shape::Mesh(mesh) = &scene.objects()[0].shape else { panic!("a mesh") };
    assert_eq!(mesh.triangle_count(), 1_002_528);
    agree(&scene, 300, DVec3::new(-1.0, -0.2, -1.0), DVec3::new(1.0, 1.2, 2.2), 20);
}

/// The traversal runs as its own function for the widest instruction set
/// (`Isa::run_apart`): every copy this CPU has answers as the baseline's,
/// bit for bit, hit and distance, on the Cornell box's meshes.
#[test]
fn every_copy_of_the_traversal_answers_as_the_baseline() {
    let loaded = load(&scenes_dir().join("cornell-box.xml"), &BTreeMap::new()).expect("shipped scene loads");
    let scene = loaded.scene.validate_with(&loaded.assets()).expect("valid");
    assert!(!scene.aggregate().scans(), "the Cornell box is traversed");
    let baseline = scene.aggregate().clone().with_traversal_isa(Isa::Baseline);
    let wider: Vec<Isa> = [Isa::avx2(), Isa::avx512()].into_iter().flatten().collect();
    if wider.is_empty() {
        eprintln!("this CPU has no AVX2 and FMA: one copy of the traversal, nothing to compare");
        return;
    }
    let (lo, hi) = (DVec3::splat(-1.0), DVec3::new(1.0, 1.0, 3.9));
    let mut hits = 0;
    for isa in wider {
        let wide = scene.aggregate().clone().with_traversal_isa(isa);
        for i in 0..5_000u64 {
            let mut s = SampleStream::new(78, i, 0);
            let (u, w) = (s.next_2d(), s.next_f64());
            let ray =
                Ray { origin: lo + (hi - lo) * DVec3::new(u.x, u.y, w), dir: square_to_uniform_sphere(s.next_2d()) };
            let want = baseline.closest_hit_bvh(&ray, f64::INFINITY);
            hits += u64::from(want.is_some());
            assert_eq!(wide.closest_hit_bvh(&ray, f64::INFINITY), want, "{}: ray {i}", isa.name());
            let t_max = s.next_f64() * 2.0;
            assert_eq!(
                wide.any_hit_bvh(&ray, t_max, 0),
                baseline.any_hit_bvh(&ray, t_max, 0),
                "{}: ray {i}",
                isa.name()
            );
        }
    }
    assert!(hits > 1_000, "only {hits} hits");
}
