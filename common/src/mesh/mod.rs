//! Triangle meshes: file bytes (OBJ, PLY) to validated indexed triangles, placed in the world.

mod obj;
mod ply;
pub mod triangle;

use crate::ray::Ray;
use crate::transform::Transform;
use glam::{DVec2, DVec3};

pub use triangle::TriangleRay;

/// Most triangles one mesh may hold (a 10 M-triangle scene is the design size).
pub const MAX_TRIANGLES: usize = 16_000_000;
/// Most vertices one mesh may hold.
pub const MAX_VERTICES: usize = 3 * MAX_TRIANGLES;

/// The mesh file formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
}

impl MeshFormat {
    /// From a file name's extension (case-insensitive): `.obj` or `.ply`.
    pub fn from_file_name(name: &str) -> Option<MeshFormat> {
        let lower = name.to_ascii_lowercase();
        if lower.ends_with(".obj") {
            Some(MeshFormat::Obj)
        } else if lower.ends_with(".ply") {
            Some(MeshFormat::Ply)
        } else {
            None
        }
    }
}

/// Why mesh bytes were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("OBJ: {0}")]
    Obj(String),
    #[error("PLY: {0}")]
    Ply(String),
    #[error("the mesh has no triangles")]
    Empty,
    #[error("{what}: {count} exceeds the limit of {limit}")]
    TooLarge { what: &'static str, count: usize, limit: usize },
    #[error("face {face} refers to vertex {index}, but there are {vertices} vertices")]
    BadIndex { face: usize, index: i64, vertices: usize },
    #[error("vertex {vertex}: {what} is not finite")]
    NotFinite { vertex: usize, what: &'static str },
    #[error("the file has {normals} normals for {vertices} vertices")]
    NormalCount { normals: usize, vertices: usize },
}

/// An indexed triangle mesh as read from a file, in the file's coordinates.
/// Every index is in range and every value finite.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshData {
    pub positions: Vec<DVec3>,
    /// One per vertex, or empty when the file has none.
    pub normals: Vec<DVec3>,
    /// Counter-clockwise seen from the front (the side the face normal points to).
    pub triangles: Vec<[u32; 3]>,
}

impl MeshData {
    /// Reads and validates a mesh file's bytes.
    pub fn read(format: MeshFormat, bytes: &[u8]) -> Result<MeshData, MeshError> {
        let data = match format {
            MeshFormat::Obj => obj::read(bytes)?,
            MeshFormat::Ply => ply::read(bytes)?,
        };
        data.validated()
    }

    fn validated(self) -> Result<MeshData, MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if self.triangles.len() > MAX_TRIANGLES {
            return Err(MeshError::TooLarge { what: "triangles", count: self.triangles.len(), limit: MAX_TRIANGLES });
        }
        if self.positions.len() > MAX_VERTICES {
            return Err(MeshError::TooLarge { what: "vertices", count: self.positions.len(), limit: MAX_VERTICES });
        }
        if !self.normals.is_empty() && self.normals.len() != self.positions.len() {
            return Err(MeshError::NormalCount { normals: self.normals.len(), vertices: self.positions.len() });
        }
        let n = self.positions.len();
        for (face, t) in self.triangles.iter().enumerate() {
            if let Some(&index) = t.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::BadIndex { face, index: index as i64, vertices: n });
            }
        }
        for (vertex, p) in self.positions.iter().enumerate() {
            if !p.is_finite() {
                return Err(MeshError::NotFinite { vertex, what: "position" });
            }
        }
        for (vertex, p) in self.normals.iter().enumerate() {
            if !p.is_finite() {
                return Err(MeshError::NotFinite { vertex, what: "normal" });
            }
        }
        Ok(self)
    }
}

/// A mesh placed in the world: positions transformed, degenerate triangles
/// dropped, and (when the shading asks for it) unit vertex normals.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    positions: Vec<DVec3>,
    /// Empty: face normals.
    normals: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    /// Running sums of triangle areas (m²), for sampling by area.
    area_cdf: Vec<f64>,
    area_m2: f64,
    bounds_min: DVec3,
    bounds_max: DVec3,
}

impl Mesh {
    /// Places `data` by `to_world`. With `face_normals` (or a file without
    /// normals) shading uses each triangle's own normal, else the vertex
    /// normals interpolated (transformed by the inverse transpose), as
    /// Mitsuba does. `None` when no triangle has a non-zero area.
    pub fn new(data: &MeshData, to_world: &Transform, face_normals: bool) -> Option<Mesh> {
        let positions: Vec<DVec3> = data.positions.iter().map(|&p| to_world.point(p)).collect();
        let normals: Vec<DVec3> = if face_normals || data.normals.is_empty() {
            Vec::new()
        } else {
            data.normals.iter().map(|&n| to_world.normal(n).normalize_or_zero()).collect()
        };
        let mut triangles = Vec::with_capacity(data.triangles.len());
        let mut area_cdf = Vec::with_capacity(data.triangles.len());
        let mut area_m2 = 0.0;
        for t in &data.triangles {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let area = 0.5 * (b - a).cross(c - a).length();
            if area > 0.0 && area.is_finite() {
                triangles.push(*t);
                area_m2 += area;
                area_cdf.push(area_m2);
            }
        }
        if triangles.is_empty() || !area_m2.is_finite() {
            return None;
        }
        let (bounds_min, bounds_max) =
            positions.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        Some(Mesh { positions, normals, triangles, area_cdf, area_m2, bounds_min, bounds_max })
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    pub fn area_m2(&self) -> f64 {
        self.area_m2
    }
    /// Bytes held: positions, normals, triangles and the area CDF.
    pub fn memory_bytes(&self) -> usize {
        (self.positions.len() + self.normals.len()) * std::mem::size_of::<DVec3>()
            + self.triangles.len() * (std::mem::size_of::<[u32; 3]>() + std::mem::size_of::<f64>())
    }
    pub fn has_vertex_normals(&self) -> bool {
        !self.normals.is_empty()
    }
    /// Axis-aligned bounds of the whole mesh, metres.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        (self.bounds_min, self.bounds_max)
    }

    /// The three corners of triangle `index`.
    #[inline(always)] // in the BVH's traversal (crate::isa::Isa::run_apart)
    pub fn corners(&self, index: u32) -> [DVec3; 3] {
        self.triangles[index as usize].map(|i| self.positions[i as usize])
    }

    /// Distance to triangle `index` along the ray, in (t_min_m, t_max_m).
    #[inline(always)] // in the BVH's traversal (crate::isa::Isa::run_apart)
    pub fn hit_distance(&self, index: u32, ray: &TriangleRay, t_min_m: f64, t_max_m: f64) -> Option<f64> {
        let [a, b, c] = self.corners(index);
        ray.hit(a, b, c, t_min_m, t_max_m).map(|h| h.t_m)
    }

    /// Geometric and shading normals at the hit of triangle `index` at `t_m`.
    pub fn normals_at(&self, index: u32, ray: &Ray, t_m: f64) -> (DVec3, DVec3) {
        let [a, b, c] = self.corners(index);
        let geometric = (b - a).cross(c - a).normalize();
        if self.normals.is_empty() {
            return (geometric, geometric);
        }
        // Barycentrics of the hit point (the intersection's own are not kept).
        let p = ray.at(t_m);
        let n = (b - a).cross(c - a);
        let inv = 1.0 / n.length_squared();
        let w1 = (p - a).cross(c - a).dot(n) * inv;
        let w2 = (b - a).cross(p - a).dot(n) * inv;
        let w0 = 1.0 - w1 - w2;
        let [i0, i1, i2] = self.triangles[index as usize];
        let shading =
            (self.normals[i0 as usize] * w0 + self.normals[i1 as usize] * w1 + self.normals[i2 as usize] * w2)
                .normalize_or_zero();
        (geometric, if shading == DVec3::ZERO { geometric } else { shading })
    }

    /// A point uniformly distributed by area: the triangle chosen by `u.x`
    /// over the area CDF (then reused within it), the point by `u`.
    pub fn sample_point(&self, u: DVec2) -> (DVec3, DVec3) {
        let target = u.x * self.area_m2;
        let i = self.area_cdf.partition_point(|&c| c <= target).min(self.triangles.len() - 1);
        let lo = if i == 0 { 0.0 } else { self.area_cdf[i - 1] };
        let width = self.area_cdf[i] - lo;
        let ux = if width > 0.0 { ((target - lo) / width).clamp(0.0, 1.0) } else { 0.5 };
        let [a, b, c] = self.corners(i as u32);
        // Uniform on the triangle (the square-root parameterisation).
        let su = ux.sqrt();
        let (b1, b2) = (su * (1.0 - u.y), su * u.y);
        let point = a + (b - a) * b1 + (c - a) * b2;
        (point, (b - a).cross(c - a).normalize())
    }
}
