//! Writes the ≥ 1 M-triangle scene: `scenes/meshes/terrain.ply` (708 × 708
//! quads, 1 002 528 triangles, binary PLY) and `scenes/large-mesh.json`
//! naming it by hash. The mesh is not committed (it is 18 MB); run
//! `cargo run --release -p lux-common --example make_large_mesh [n]` first.

#[path = "../tests/it/terrain.rs"]
mod terrain;

fn main() -> std::io::Result<()> {
    let n: u32 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(708);
    let ply = terrain::terrain_ply(n);
    let sha = lux_common::scene::sha256_hex(&ply);
    std::fs::create_dir_all("scenes/meshes")?;
    std::fs::write("scenes/meshes/terrain.ply", &ply)?;
    std::fs::write("scenes/large-mesh.json", terrain::large_scene_json(&sha))?;
    println!("scenes/meshes/terrain.ply: {} triangles, {} bytes, sha256 {sha}", 2 * n as u64 * n as u64, ply.len());
    Ok(())
}
