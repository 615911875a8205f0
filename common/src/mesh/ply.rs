//! Stanford PLY (ASCII, binary little and big endian) through `ply-rs-bw`:
//! `vertex` x, y, z (and nx, ny, nz when present), `face` vertex_indices (or
//! vertex_index) polygons fanned into triangles; other elements are skipped.

use super::{MAX_TRIANGLES, MAX_VERTICES, MeshData, MeshError};
use glam::DVec3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{Property, PropertyAccess};
use std::io::BufRead;

#[derive(Debug, Default)]
struct Vertex {
    p: [f64; 3],
    n: [f64; 3],
    has_normal: u8,
}

#[derive(Debug, Default)]
struct Face(Vec<i64>);

#[derive(Debug)]
struct Skip;

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Vertex::default()
    }
    fn set_property(&mut self, name: &str, property: Property) {
        let Some(v) = scalar(&property) else { return };
        match name {
            "x" => self.p[0] = v,
            "y" => self.p[1] = v,
            "z" => self.p[2] = v,
            "nx" => (self.n[0], self.has_normal) = (v, self.has_normal | 1),
            "ny" => (self.n[1], self.has_normal) = (v, self.has_normal | 2),
            "nz" => (self.n[2], self.has_normal) = (v, self.has_normal | 4),
            _ => {}
        }
    }
}

impl PropertyAccess for Face {
    fn new() -> Self {
        Face::default()
    }
    fn set_property(&mut self, name: &str, property: Property) {
        if name != "vertex_indices" && name != "vertex_index" {
            return;
        }
        self.0 = match property {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return,
        };
    }
}

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

fn ply_error(e: std::io::Error) -> MeshError {
    MeshError::Ply(e.to_string())
}

pub(super) fn read(bytes: &[u8]) -> Result<MeshData, MeshError> {
    let mut reader = std::io::BufReader::new(bytes);
    let header = Parser::<Skip>::new().read_header(&mut reader).map_err(ply_error)?;
    let mut data = MeshData::default();
    let mut saw_vertices = false;
    let mut normal_bits = 7u8;
    for (name, element) in &header.elements {
        // Counts come from the file: refuse absurd ones before reading.
        let limit = if name == "face" { MAX_TRIANGLES } else { MAX_VERTICES };
        if element.count > limit {
            return Err(MeshError::TooLarge { what: "PLY element count", count: element.count, limit });
        }
        match name.as_str() {
            "vertex" => {
                let vertices = Parser::<Vertex>::new()
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(ply_error)?;
                for v in &vertices {
                    normal_bits &= v.has_normal;
                }
                data.positions = vertices.iter().map(|v| DVec3::from_array(v.p)).collect();
                if normal_bits == 7 && !vertices.is_empty() {
                    data.normals = vertices.iter().map(|v| DVec3::from_array(v.n)).collect();
                }
                saw_vertices = true;
            }
            "face" => {
                if !saw_vertices {
                    return Err(MeshError::Ply("the face element precedes the vertex element".into()));
                }
                let faces =
                    Parser::<Face>::new().read_payload_for_element(&mut reader, element, &header).map_err(ply_error)?;
                let n = data.positions.len();
                for (face, f) in faces.iter().enumerate() {
                    if let Some(&index) = f.0.iter().find(|&&i| i < 0 || i as usize >= n) {
                        return Err(MeshError::BadIndex { face, index, vertices: n });
                    }
                    for k in 1..f.0.len().saturating_sub(1) {
                        data.triangles.push([f.0[0] as u32, f.0[k] as u32, f.0[k + 1] as u32]);
                        if data.triangles.len() > MAX_TRIANGLES {
                            return Err(MeshError::TooLarge {
                                what: "triangles",
                                count: data.triangles.len(),
                                limit: MAX_TRIANGLES,
                            });
                        }
                    }
                }
            }
            _ => {
                Parser::<Skip>::new().read_payload_for_element(&mut reader, element, &header).map_err(ply_error)?;
            }
        }
    }
    let _ = reader.fill_buf();
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::super::{MeshData, MeshFormat};

    const HEADER: &str = "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                          element face 1\nproperty list uchar int vertex_indices\nend_header\n";

    fn binary(big_endian: bool) -> Vec<u8> {
        let format = if big_endian { "binary_big_endian" } else { "binary_little_endian" };
        let mut bytes = format!("ply\nformat {format} 1.0\n{HEADER}").into_bytes();
        for p in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]] {
            for x in p {
                bytes.extend(if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
            }
        }
        bytes.push(4);
        for i in 0i32..4 {
            bytes.extend(if big_endian { i.to_be_bytes() } else { i.to_le_bytes() });
        }
        bytes
    }

    #[test]
    fn ascii_and_both_binaries_agree() {
        let ascii = format!("ply\nformat ascii 1.0\n{HEADER}0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
        let a = MeshData::read(MeshFormat::Ply, ascii.as_bytes()).expect("ascii");
        assert_eq!(a.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(MeshData::read(MeshFormat::Ply, &binary(false)).expect("le"), a);
        assert_eq!(MeshData::read(MeshFormat::Ply, &binary(true)).expect("be"), a);
    }

    #[test]
    fn bad_input_is_refused() {
        let ascii = format!("ply\nformat ascii 1.0\n{HEADER}0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 9\n");
        let e = MeshData::read(MeshFormat::Ply, ascii.as_bytes()).expect_err("bad index");
        assert!(e.to_string().contains("vertex 9"), "{e}");
        let mut truncated = binary(false);
        truncated.truncate(truncated.len() - 3);
        assert!(MeshData::read(MeshFormat::Ply, &truncated).is_err());
        let absurd = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nend_header\n";
        assert!(MeshData::read(MeshFormat::Ply, absurd.as_bytes()).is_err());
    }
}
