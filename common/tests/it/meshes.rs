//! Meshes in renders: a quad and the same quad as two triangles, a
//! tessellated sphere against the analytic one, and the shipped Cornell box
//! (XML against its JSON twin, and its first lit bin against geometry).

use crate::support::{MapAssets, digest, full_frame, scenes_dir, settings};
use glam::DVec3;
use lux_common::SPEED_OF_LIGHT_M_PER_S as C;
use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::render::render_unit;
use lux_common::scene::{SceneSpec, sha256_hex};
use lux_common::scene_file::load;
use lux_common::settings::{PulseShape, RenderSettingsSpec};
use std::collections::BTreeMap;

const CAMERA: &str =
    r#""camera": {"look_from": [0, 0.4, 1.2], "look_at": [0, 0.1, 0], "up": [0, 1, 0], "vfov_deg": 50}"#;
const LIGHT: &str = r#"{"shape": {"type": "sphere", "center": [0.1, 0.8, 0.2], "radius": 0.08}, "material": {"type": "emitter", "radiance": [30, 25, 20]}}"#;

fn with_hash(file: &str, bytes: &[u8]) -> String {
    format!(r#""file": "{file}", "sha256": "{}""#, sha256_hex(bytes))
}

/// The floor as a quad and as an OBJ of the same two triangles: the same
/// paths, so the images agree to rounding (the hit points differ in their
/// last bits: 1e-9 of the brightest bin's value).
#[test]
fn a_quad_and_its_two_triangles_give_the_same_image() {
    let obj = b"v -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nf 1 2 3\nf 1 3 4\n".to_vec();
    let quad = format!(
        r#"{{{CAMERA}, "objects": [{{"shape": {{"type": "quad", "corner": [-1, 0, -1], "edge_u": [0, 0, 2], "edge_v": [2, 0, 0]}},
            "material": {{"type": "lambertian", "albedo": [0.7, 0.6, 0.5]}}}}, {LIGHT}]}}"#
    );
    let mesh = format!(
        r#"{{{CAMERA}, "objects": [{{"shape": {{"type": "mesh", {}}}, "material": {{"type": "lambertian", "albedo": [0.7, 0.6, 0.5]}}}}, {LIGHT}]}}"#,
        with_hash("floor.obj", &obj)
    );
    let mut assets = MapAssets::default();
    assets.0.insert("floor.obj".into(), obj);
    let s = settings(RenderSettingsSpec { width: 48, height: 36, spp: 8, ..Default::default() });
    let a = render_unit(&SceneSpec::parse(&quad).expect("valid"), &s, &full_frame(&s, 0, 8)).expect("render");
    let b =
        render_unit(&SceneSpec::parse_with(&mesh, &assets).expect("valid"), &s, &full_frame(&s, 0, 8)).expect("render");
    let peak = a.data().iter().cloned().fold(0.0, f64::max);
    assert!(peak > 0.0);
    let worst = a.data().iter().zip(b.data()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(worst <= 1e-9 * peak, "largest difference {worst} against a peak of {peak}");
}

/// A UV sphere of radius r with exact vertex normals, as binary PLY.
fn uv_sphere_ply(r: f64, rings: u32, segments: u32) -> Vec<u8> {
    let mut vertices = Vec::new();
    for i in 0..=rings {
        let theta = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = std::f64::consts::TAU * j as f64 / segments as f64;
            let n = DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
            vertices.push(n);
        }
    }
    let mut faces = Vec::new();
    let at = |i: u32, j: u32| (i * segments + j % segments) as i32;
    for i in 0..rings {
        for j in 0..segments {
            // Counter-clockwise from outside.
            faces.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            faces.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
         property double nx\nproperty double ny\nproperty double nz\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        vertices.len(),
        faces.len()
    )
    .into_bytes();
    for n in &vertices {
        for c in (*n * r).to_array().into_iter().chain(n.to_array()) {
            out.extend(c.to_le_bytes());
        }
    }
    for f in &faces {
        out.push(3);
        for v in f {
            out.extend(v.to_le_bytes());
        }
    }
    out
}

/// Total energy and first lit bin of a diffuse sphere (analytic, or a mesh)
/// lit by a small sphere light, 48 × 36 at 16 spp, delta pulse, 1500 bins of 10 ps.
fn sphere_render(shape: &str, assets: &MapAssets) -> (f64, usize) {
    let json = format!(
        r#"{{{CAMERA}, "objects": [{{"shape": {shape}, "material": {{"type": "lambertian", "albedo": [0.8, 0.8, 0.8]}}}}, {LIGHT}]}}"#
    );
    let scene = SceneSpec::parse_with(&json, assets).expect("valid");
    let s = settings(RenderSettingsSpec {
        width: 48,
        height: 36,
        spp: 16,
        bins: 1500,
        dt_ps: 10.0,
        pulse: PulseShape::Delta,
        ..Default::default()
    });
    let hist = render_unit(&scene, &s, &full_frame(&s, 0, 16)).expect("render");
    let curve = hist.sum_over_pixels();
    let first = curve.iter().position(|rgb| rgb.iter().any(|&v| v > 0.0)).expect("lit");
    (curve.iter().flatten().sum(), first)
}

/// The tessellated sphere converges to the analytic one: the energy error
/// falls as the mesh is refined (3 % at 16 × 8) and is below 5e-4 at
/// 256 × 128: the inscribed polygon's area falls short by (2π/256)²/6 ≈
/// 1e-4, and the same seed keeps the two renders' paths nearly the same, so
/// noise adds little (measured: 2.7e-5). The first lit bin is the same.
#[test]
fn a_tessellated_sphere_converges_to_the_analytic_sphere() {
    let (exact_energy, exact_first) =
        sphere_render(r#"{"type": "sphere", "center": [0, 0.1, 0], "radius": 0.25}"#, &MapAssets::default());
    let mut errors = Vec::new();
    for (rings, segments) in [(8, 16), (128, 256)] {
        let ply = uv_sphere_ply(0.25, rings, segments);
        let shape = format!(
            r#"{{"type": "mesh", {}, "to_world": [[1, 0, 0, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1]]}}"#,
            with_hash("sphere.ply", &ply)
        );
        let mut assets = MapAssets::default();
        assets.0.insert("sphere.ply".into(), ply);
        let (energy, first) = sphere_render(&shape, &assets);
        errors.push((energy / exact_energy - 1.0).abs());
        if rings == 128 {
            assert_eq!(first, exact_first, "first lit bin");
        }
    }
    eprintln!("tessellated sphere energy errors (16 × 8, 256 × 128): {errors:?}");
    assert!(errors[1] < errors[0], "refining must reduce the error: {errors:?}");
    assert!(errors[1] < 5e-4, "{errors:?}");
}

/// The Cornell box from its XML and from its JSON twin: the same bits.
#[test]
fn cornell_box_renders_the_same_from_xml_and_json() {
    let mut digests = Vec::new();
    for file in ["cornell-box.xml", "cornell-box.json"] {
        let loaded = load(&scenes_dir().join(file), &BTreeMap::new()).expect("loads");
        let scene = loaded.scene.validate_with(&loaded.assets()).expect("valid");
        let s = settings(RenderSettingsSpec { width: 24, height: 24, spp: 2, ..Default::default() });
        digests.push(digest(render_unit(&scene, &s, &full_frame(&s, 0, 2)).expect("render").data()));
    }
    assert_eq!(digests[0], digests[1]);
}

/// With the file's own settings (256², 300 bins of 0.02 m of optical path
/// from 3 m, delta pulse), the first lit bin is the one of the shortest
/// path: straight to the light's nearest point (0, 0.99, 0.25), its length
/// counted from the near clip plane (mitransient's convention). Traced:
/// the 32 rows around the light's near edge at 8 spp (that edge's first
/// bin is a strip a fifth of a pixel tall).
#[test]
fn cornell_box_first_lit_bin_is_the_analytic_one() {
    let loaded = load(&scenes_dir().join("cornell-box.xml"), &BTreeMap::new()).expect("loads");
    let scene = loaded.scene.validate_with(&loaded.assets()).expect("valid");
    let spec = loaded.defaults.apply_to(&RenderSettingsSpec { spp: 8, ..Default::default() });
    assert_eq!((spec.width, spec.height, spec.bins, spec.pulse), (256, 256, 300, PulseShape::Delta));
    let s = settings(RenderSettingsSpec { spp: 8, ..spec });
    let eye = DVec3::new(0.0, 0.0, 3.9);
    let v = DVec3::new(0.0, 0.99, 0.25) - eye;
    let opl = v.length() - 0.01 * v.length() / -v.z;
    let expected = ((opl - 3.0) / 0.02).floor() as usize;
    assert_eq!(expected, 38);
    let t0_opl = s.bins().t0_s() * C;
    assert!((t0_opl - 3.0).abs() < 1e-12);
    let unit = Unit {
        index: 0,
        tile: TileRect { x0: 0, y0: 16, width: 256, height: 32 },
        samples: SampleRange { start: 0, count: 8 },
    };
    let hist = render_unit(&scene, &s, &unit).expect("render");
    let curve = hist.sum_over_pixels();
    let first = curve.iter().position(|rgb| rgb.iter().any(|&v| v > 0.0)).expect("lit");
    assert_eq!(first, expected);
}
