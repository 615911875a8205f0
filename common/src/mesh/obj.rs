//! Wavefront OBJ through `tobj`: every object and group of the file merged
//! into one mesh (as Mitsuba's `obj` shape does), polygons fanned into triangles.

use super::{MeshData, MeshError};
use glam::DVec3;

pub(super) fn read(bytes: &[u8]) -> Result<MeshData, MeshError> {
    let options = tobj::LoadOptions { single_index: true, triangulate: true, ignore_points: true, ignore_lines: true };
    let mut reader = std::io::BufReader::new(bytes);
    // Materials are the scene file's business: a `mtllib` line is not followed.
    let (models, _) = tobj::load_obj_buf(&mut reader, &options, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| MeshError::Obj(e.to_string()))?;
    let mut data = MeshData::default();
    let with_normals = models.iter().all(|m| !m.mesh.normals.is_empty());
    for model in &models {
        let m = &model.mesh;
        let base = data.positions.len();
        let vertices = m.positions.len() / 3;
        if base + vertices > super::MAX_VERTICES {
            return Err(MeshError::TooLarge { what: "vertices", count: base + vertices, limit: super::MAX_VERTICES });
        }
        data.positions.extend(m.positions.chunks_exact(3).map(|p| DVec3::new(p[0], p[1], p[2])));
        if with_normals {
            if m.normals.len() != m.positions.len() {
                return Err(MeshError::NormalCount { normals: m.normals.len() / 3, vertices });
            }
            data.normals.extend(m.normals.chunks_exact(3).map(|n| DVec3::new(n[0], n[1], n[2])));
        }
        for (face, t) in m.indices.chunks_exact(3).enumerate() {
            let mut tri = [0u32; 3];
            for (k, &i) in t.iter().enumerate() {
                if i as usize >= vertices {
                    return Err(MeshError::BadIndex { face, index: i as i64, vertices });
                }
                tri[k] = (base + i as usize) as u32;
            }
            data.triangles.push(tri);
        }
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::super::{MeshData, MeshFormat};

    #[test]
    fn quad_with_normals_is_two_triangles() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n";
        let mesh = MeshData::read(MeshFormat::Obj, text.as_bytes()).expect("valid");
        assert_eq!(mesh.triangles.len(), 2);
        assert_eq!(mesh.normals.len(), mesh.positions.len());
    }

    #[test]
    fn bad_input_is_refused() {
        for text in ["v 0 0 0\nf 1 2 3\n", "", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"] {
            assert!(MeshData::read(MeshFormat::Obj, text.as_bytes()).is_err(), "{text:?}");
        }
    }
}
