//! Arbitrary bytes as a PLY mesh file: reading answers a typed error or a
//! mesh whose every index is in range and every value finite, never panics.

#![no_main]

use libfuzzer_sys::fuzz_target;
use lux_common::mesh::{Mesh, MeshData, MeshFormat};
use lux_common::transform::Transform;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = MeshData::read(MeshFormat::Ply, data) {
        let n = mesh.positions.len();
        assert!(mesh.triangles.iter().flatten().all(|&i| (i as usize) < n));
        assert!(mesh.positions.iter().all(|p| p.is_finite()));
        // What a scene does with it next.
        if let Some(placed) = Mesh::new(&mesh, &Transform::IDENTITY, false) {
            assert!(placed.area_m2() > 0.0);
        }
    }
});
