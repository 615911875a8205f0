//! Camera paths per second on the gilded room, the Cornell box and the
//! 1 M-triangle terrain, with the terrain's BVH build time and memory:
//! `cargo run --release -p lux-common --example scene_bench -- [rounds] [spp]`.
//!
//! Each scene renders 320 × 240 at `spp` (default 4) with NEE, in a window
//! of bins that holds its light, on all cores; the rounds alternate the
//! scenes and the median is printed.

#[path = "../tests/it/terrain.rs"]
mod terrain;

use lux_common::aggregate::Aggregate;
use lux_common::isa::Isa;
use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::render::render_unit_on;
use lux_common::scene::{AssetError, AssetResolver, MeshRef, Scene, sha256_hex};
use lux_common::settings::RenderSettingsSpec;
use lux_common::shape::Shape;
use std::collections::BTreeMap;
use std::time::Instant;

struct Bytes(Vec<u8>);

impl AssetResolver for Bytes {
    fn mesh_bytes(&self, mesh: &MeshRef) -> Result<Vec<u8>, AssetError> {
        mesh.verify(self.0.clone())
    }
}

/// `window`'s bins and pulse at 320 × 240 × `spp`.
fn paths_per_second(scene: &Scene, window: &RenderSettingsSpec, spp: u64) -> f64 {
    let s = RenderSettingsSpec { width: 320, height: 240, spp, ..window.clone() }.validate().expect("valid");
    let unit = Unit {
        index: 0,
        tile: TileRect { x0: 0, y0: 0, width: 320, height: 240 },
        samples: SampleRange { start: 0, count: spp },
    };
    // LUX_BENCH_ISA=baseline: the tracer's baseline copy where the CPU would take the AVX2 one.
    let isa = match std::env::var("LUX_BENCH_ISA") {
        Ok(name) => Isa::named(&name).expect("LUX_BENCH_ISA"),
        Err(_) => Isa::best(),
    };
    let start = Instant::now();
    render_unit_on(scene, &s, &unit, isa).expect("render");
    (320 * 240) as f64 * spp as f64 / start.elapsed().as_secs_f64()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let rounds: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(3);
    let spp: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(4);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");

    let ply = terrain::terrain_ply(708);
    let sha = sha256_hex(&ply);
    let t = Instant::now();
    let terrain =
        lux_common::scene::SceneSpec::parse_with(&terrain::large_scene_json(&sha), &Bytes(ply)).expect("valid");
    let load_s = t.elapsed().as_secs_f64();
    let Shape::Mesh(mesh) = &terrain.objects()[0].shape else { unreachable!("the terrain is a mesh") };
    let triangles = mesh.triangle_count();
    let shapes: Vec<Shape> = terrain.objects().iter().map(|o| o.shape.clone()).collect();
    let mut builds = Vec::new();
    let mut bvh_bytes = 0;
    let mut nodes = 0;
    for _ in 0..rounds {
        let t = Instant::now();
        let aggregate = Aggregate::new(&shapes);
        builds.push(t.elapsed().as_secs_f64());
        bvh_bytes = aggregate.bvh().memory_bytes();
        nodes = aggregate.bvh().node_count();
    }
    let mesh_bytes = mesh.memory_bytes();
    println!("terrain: {triangles} triangles; parse + validate (incl. one BVH build) {load_s:.2} s");
    println!(
        "BVH build over {triangles} triangles: median {:.3} s (rounds {builds:.3?}), {nodes} nodes",
        median(builds.clone())
    );
    println!(
        "memory: BVH {:.1} B/triangle, mesh {:.1} B/triangle, total {:.1} B/triangle ({:.1} MiB)",
        bvh_bytes as f64 / triangles as f64,
        mesh_bytes as f64 / triangles as f64,
        (bvh_bytes + mesh_bytes) as f64 / triangles as f64,
        (bvh_bytes + mesh_bytes) as f64 / (1 << 20) as f64
    );

    // Each scene in a window that holds its light: paths are traced only as
    // far as light can still reach the window (the horizon), so in a window
    // that ends before the light arrives they end at once. The gilded room
    // has the default window; the Cornell box its file's film (300 bins from
    // 10 ns); the terrain the default 200 bins from its first light (6.4 ns,
    // the sun seen directly).
    let loaded = lux_common::scene_file::load(&root.join("cornell-box.xml"), &BTreeMap::new()).expect("loads");
    let cornell = loaded.scene.validate_with(&loaded.assets()).expect("valid");
    let cornell_window = loaded.defaults.apply_to(&RenderSettingsSpec::default());
    let gilded = Scene::gilded_room();
    let default_window = RenderSettingsSpec::default();
    let dt_s = default_window.dt_ps * 1e-12;
    let terrain_window = RenderSettingsSpec {
        t0_ps: (terrain.earliest_arrival_s() / dt_s).floor() * default_window.dt_ps,
        ..default_window.clone()
    };
    let scenes = [
        ("gilded room", &gilded, &default_window),
        ("Cornell box", &cornell, &cornell_window),
        ("1 M-triangle terrain", &terrain, &terrain_window),
    ];
    let mut rates: Vec<Vec<f64>> = vec![Vec::new(); scenes.len()];
    for _ in 0..rounds {
        for (k, (_, scene, window)) in scenes.iter().enumerate() {
            rates[k].push(paths_per_second(scene, window, spp));
        }
    }
    // The gilded room's closest-hit queries, BVH against the linear scan it
    // replaced, on the same rays (camera rays spread over the frame).
    let camera = gilded.camera(4.0 / 3.0);
    let rays: Vec<_> =
        (0..400_000u32).map(|i| camera.ray((i % 640) as f64 / 640.0, (i / 640 % 480) as f64 / 480.0)).collect();
    for _ in 0..rounds {
        let t = Instant::now();
        let a = rays.iter().filter(|r| gilded.aggregate().closest_hit_bvh(r, f64::INFINITY).is_some()).count();
        let bvh = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let b = rays.iter().filter(|r| gilded.aggregate().closest_hit_linear(r, f64::INFINITY).is_some()).count();
        let linear = t.elapsed().as_secs_f64();
        assert_eq!(a, b);
        println!(
            "gilded room closest hits, one thread: BVH {:.1} M rays/s, linear scan {:.1} M rays/s",
            rays.len() as f64 / bvh / 1e6,
            rays.len() as f64 / linear / 1e6
        );
    }
    let base = median(rates[0].clone());
    for (k, (name, _, _)) in scenes.iter().enumerate() {
        let m = median(rates[k].clone());
        println!(
            "{name}: {:.3} M paths/s (rounds {:.3?}), {:.0} % of the gilded room",
            m / 1e6,
            rates[k].iter().map(|r| r / 1e6).collect::<Vec<_>>(),
            100.0 * m / base
        );
    }
}
