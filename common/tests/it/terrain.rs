//! The large mesh scene's terrain: an n × n grid of quads (2n² triangles)
//! over [−1, 1]² displaced by a polynomial height field, as binary
//! little-endian PLY. Arithmetic only (no libm), so the bytes, and their
//! SHA-256, are the same on every machine. Shared by the tests and by the
//! `make_large_mesh` example.

/// Height above y = 0 at (x, z), metres: a saddle and a monkey saddle.
pub fn height_m(x: f64, z: f64) -> f64 {
    0.08 * (x * x - z * z) + 0.05 * (x * x * x - 3.0 * x * z * z)
}

/// The terrain PLY with `n` quads along each edge.
pub fn terrain_ply(n: u32) -> Vec<u8> {
    let vertices = (n + 1) * (n + 1);
    let faces = 2 * n * n;
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment lux terrain {n}\nelement vertex {vertices}\n\
         property float x\nproperty float y\nproperty float z\nelement face {faces}\n\
         property list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    out.reserve(vertices as usize * 12 + faces as usize * 13);
    for j in 0..=n {
        for i in 0..=n {
            let x = -1.0 + 2.0 * i as f64 / n as f64;
            let z = -1.0 + 2.0 * j as f64 / n as f64;
            for c in [x, height_m(x, z), z] {
                out.extend((c as f32).to_le_bytes());
            }
        }
    }
    let index = |i: u32, j: u32| (j * (n + 1) + i) as i32;
    for j in 0..n {
        for i in 0..n {
            // Counter-clockwise seen from above (+y).
            for tri in [
                [index(i, j), index(i, j + 1), index(i + 1, j + 1)],
                [index(i, j), index(i + 1, j + 1), index(i + 1, j)],
            ] {
                out.push(3);
                for v in tri {
                    out.extend(v.to_le_bytes());
                }
            }
        }
    }
    out
}

/// The large scene's JSON, naming the terrain by `sha256`.
pub fn large_scene_json(sha256: &str) -> String {
    format!(
        r#"{{
  "camera": {{ "look_from": [0.0, 1.1, 2.2], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "vfov_deg": 45.0 }},
  "objects": [
    {{ "name": "terrain",
      "shape": {{ "type": "mesh", "file": "meshes/terrain.ply", "sha256": "{sha256}" }},
      "material": {{ "type": "lambertian", "albedo": [0.6, 0.55, 0.45] }} }},
    {{ "name": "sun",
      "shape": {{ "type": "sphere", "center": [0.3, 1.2, 0.2], "radius": 0.1 }},
      "material": {{ "type": "emitter", "radiance": [40.0, 36.0, 30.0] }} }}
  ]
}}
"#
    )
}
