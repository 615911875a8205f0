//! The JSON scene format (camera, objects: shape + material), and its
//! validation into a [`Scene`].

use super::assets::{AssetResolver, MeshRef, NoAssets};
use super::{Object, Scene};
use crate::filter::PixelFilter;
use crate::material::{Material, Rgb, Sides};
use crate::mesh::{Mesh, MeshData, MeshFormat};
use crate::shape::{Disk, Quad, Shape, Sphere};
use crate::transform::Transform;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A scene as written in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub camera: CameraSpec,
    pub objects: Vec<ObjectSpec>,
}

/// A pinhole camera. The field of view is either `vfov_deg` (vertical) or
/// `fov` (along a named axis, resolved against the image's aspect ratio).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Pinhole position, metres.
    pub look_from: [f64; 3],
    pub look_at: [f64; 3],
    pub up: [f64; 3],
    /// Vertical field of view, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vfov_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov: Option<FieldOfView>,
    /// Distance of the near clip plane in front of the pinhole, metres.
    /// Primary rays start on that plane and their optical length counts from
    /// there (as mitransient counts it); absent is 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near_clip_m: Option<f64>,
    /// How a pixel integrates the image plane (box when absent, and then not
    /// written). A camera property here, as a film's in Mitsuba.
    #[serde(default, skip_serializing_if = "PixelFilter::is_box")]
    pub filter: PixelFilter,
}

/// A field of view along one image axis (Mitsuba's `fov` and `fov_axis`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldOfView {
    pub axis: FovAxis,
    pub deg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FovAxis {
    X,
    Y,
    Diagonal,
    /// The shorter image edge.
    Smaller,
    /// The longer image edge.
    Larger,
}

impl FieldOfView {
    /// The vertical field of view, degrees, for an image of this aspect (width / height).
    pub fn vertical_deg(&self, aspect: f64) -> f64 {
        let t = (self.deg.to_radians() * 0.5).tan();
        let vertical_tan = match self.axis {
            FovAxis::Y => t,
            FovAxis::X => t / aspect,
            FovAxis::Diagonal => t / (1.0 + aspect * aspect).sqrt(),
            FovAxis::Smaller if aspect >= 1.0 => t,
            FovAxis::Smaller => t / aspect,
            FovAxis::Larger if aspect >= 1.0 => t / aspect,
            FovAxis::Larger => t,
        };
        2.0 * vertical_tan.atan().to_degrees()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub shape: ShapeSpec,
    pub material: MaterialSpec,
}

/// A 4 × 4 affine matrix, row-major (last row 0 0 0 1), object to world.
pub type MatrixRows = [[f64; 4]; 4];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Centre and radius in metres.
    Sphere { center: [f64; 3], radius: f64 },
    /// The parallelogram corner + a·edge_u + b·edge_v, a, b in [0, 1];
    /// it faces (and an emitting quad emits) along edge_u × edge_v.
    Quad { corner: [f64; 3], edge_u: [f64; 3], edge_v: [f64; 3] },
    /// The unit disk x² + y² ≤ 1 in the z = 0 plane, facing +z, placed by `to_world`.
    Disk { to_world: MatrixRows },
    /// The cube [−1, 1]³ as 12 outward-facing triangles, placed by `to_world`.
    Cube { to_world: MatrixRows },
    /// A triangle mesh file (OBJ or PLY, by extension), placed by
    /// `to_world` (identity when absent). Shading interpolates the file's
    /// vertex normals unless `face_normals` (or the file has none).
    Mesh {
        #[serde(flatten)]
        file: MeshRef,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        face_normals: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        to_world: Option<MatrixRows>,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum MaterialSpec {
    /// Two-sided unless `one_sided` (then black seen from behind its normal).
    Lambertian {
        albedo: [f64; 3],
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        one_sided: bool,
    },
    /// fuzz 0 is a perfect mirror.
    Metal {
        albedo: [f64; 3],
        fuzz: f64,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        one_sided: bool,
    },
    /// `ior` inside; `ext_ior` outside (1 when absent).
    Dielectric {
        ior: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        ext_ior: Option<f64>,
    },
    /// Radiance, W·sr⁻¹·m⁻² per channel, from the side the normal faces.
    /// Black to light arriving (it does not reflect).
    Emitter { radiance: [f64; 3] },
}

/// Why a scene was rejected. `path` names the field (`objects[3].shape.radius`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("scene JSON at {path} (line {line}, column {column}): {reason}")]
    Syntax { path: String, line: usize, column: usize, reason: String },
}

pub(super) fn invalid(path: impl Into<String>, reason: impl Into<String>) -> SceneError {
    SceneError::Invalid { path: path.into(), reason: reason.into() }
}

/// Most objects a scene may hold (a mesh is one object of many triangles).
pub const MAX_OBJECTS: usize = 100_000;
/// Most triangles over all meshes of a scene.
pub const MAX_SCENE_TRIANGLES: usize = crate::mesh::MAX_TRIANGLES;

impl SceneSpec {
    /// Parses and validates a scene file's text (meshes are refused: use
    /// [`SceneSpec::parse_with`] with a resolver).
    pub fn parse(json: &str) -> Result<Scene, SceneError> {
        SceneSpec::from_json(json)?.validate()
    }

    /// Parses and validates, reading meshes through `assets`.
    pub fn parse_with(json: &str, assets: &dyn AssetResolver) -> Result<Scene, SceneError> {
        SceneSpec::from_json(json)?.validate_with(assets)
    }

    /// Parses without validating.
    pub fn from_json(json: &str) -> Result<SceneSpec, SceneError> {
        let de = &mut serde_json::Deserializer::from_str(json);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            SceneError::Syntax { path, line: inner.line(), column: inner.column(), reason: inner.to_string() }
        })
    }

    /// Validates a scene without meshes.
    pub fn validate(&self) -> Result<Scene, SceneError> {
        self.validate_with(&NoAssets)
    }

    /// Every mesh file the scene names, in object order.
    pub fn mesh_refs(&self) -> Vec<&MeshRef> {
        self.objects
            .iter()
            .filter_map(|o| match &o.shape {
                ShapeSpec::Mesh { file, .. } => Some(file),
                _ => None,
            })
            .collect()
    }

    pub fn validate_with(&self, assets: &dyn AssetResolver) -> Result<Scene, SceneError> {
        let c = &self.camera;
        let look_from = vector("camera.look_from", c.look_from)?;
        let look_at = vector("camera.look_at", c.look_at)?;
        let up = vector("camera.up", c.up)?;
        let forward = look_at - look_from;
        if !(forward.length() > 0.0) {
            return Err(invalid("camera.look_at", "must differ from camera.look_from"));
        }
        if !(forward.normalize().cross(up).length() > 1e-9) {
            return Err(invalid("camera.up", "must be non-zero and not parallel to the view direction"));
        }
        match (c.vfov_deg, c.fov) {
            (Some(v), None) if v > 0.0 && v < 180.0 => {}
            (Some(v), None) => {
                return Err(invalid("camera.vfov_deg", format!("must be in (0, 180) degrees, got {v}")));
            }
            (None, Some(f)) if f.deg > 0.0 && f.deg < 180.0 => {}
            (None, Some(f)) => {
                return Err(invalid("camera.fov.deg", format!("must be in (0, 180) degrees, got {}", f.deg)));
            }
            _ => return Err(invalid("camera", "give exactly one of vfov_deg and fov")),
        }
        if let Some(near) = c.near_clip_m {
            if !(near.is_finite() && near >= 0.0) {
                return Err(invalid("camera.near_clip_m", format!("must be ≥ 0 metres, got {near}")));
            }
        }
        if let Err(reason) = c.filter.check() {
            return Err(invalid("camera.filter", reason));
        }
        if self.objects.is_empty() {
            return Err(invalid("objects", "must hold at least one object"));
        }
        if self.objects.len() > MAX_OBJECTS {
            return Err(invalid("objects", format!("at most {MAX_OBJECTS} objects, got {}", self.objects.len())));
        }
        let mut objects = Vec::with_capacity(self.objects.len());
        let mut triangles = 0usize;
        for (i, o) in self.objects.iter().enumerate() {
            let at = |field: &str| format!("objects[{i}].{field}");
            let shape = shape(&o.shape, &at, assets)?;
            if let Shape::Mesh(m) = &shape {
                triangles += m.triangle_count();
                if triangles > MAX_SCENE_TRIANGLES {
                    return Err(invalid(at("shape"), format!("the scene exceeds {MAX_SCENE_TRIANGLES} triangles")));
                }
            }
            let material = material(&o.material, &at)?;
            if let (Material::Emitter { .. }, Shape::Mesh(m)) = (&material, &shape) {
                if m.has_vertex_normals() {
                    // The emitting side would follow the interpolated normal.
                    return Err(invalid(
                        at("shape.face_normals"),
                        "an emitting mesh must use face normals (set face_normals: true)",
                    ));
                }
            }
            objects.push(Object { name: o.name.clone(), shape, material });
        }
        Ok(Scene::from_objects(self.clone(), objects))
    }
}

fn transform(path: &str, rows: &MatrixRows) -> Result<Transform, SceneError> {
    Transform::from_rows(*rows)
        .ok_or_else(|| invalid(path, "must be a finite, invertible affine matrix (last row 0 0 0 1)"))
}

fn shape(spec: &ShapeSpec, at: &dyn Fn(&str) -> String, assets: &dyn AssetResolver) -> Result<Shape, SceneError> {
    Ok(match spec {
        ShapeSpec::Sphere { center, radius } => {
            let center = vector(&at("shape.center"), *center)?;
            if !(radius.is_finite() && *radius > 0.0) {
                return Err(invalid(at("shape.radius"), format!("must be > 0, got {radius}")));
            }
            Shape::Sphere(Sphere { center, radius: *radius })
        }
        ShapeSpec::Quad { corner, edge_u, edge_v } => {
            let corner = vector(&at("shape.corner"), *corner)?;
            let edge_u = vector(&at("shape.edge_u"), *edge_u)?;
            let edge_v = vector(&at("shape.edge_v"), *edge_v)?;
            Shape::Quad(
                Quad::new(corner, edge_u, edge_v)
                    .ok_or_else(|| invalid(at("shape.edge_v"), "edges must be non-zero and not parallel"))?,
            )
        }
        ShapeSpec::Disk { to_world } => {
            let t = transform(&at("shape.to_world"), to_world)?;
            Shape::Disk(Disk::new(t).ok_or_else(|| invalid(at("shape.to_world"), "flattens the disk"))?)
        }
        ShapeSpec::Cube { to_world } => {
            let t = transform(&at("shape.to_world"), to_world)?;
            Shape::Mesh(Arc::new(
                Mesh::new(&cube_mesh(), &t, true).ok_or_else(|| invalid(at("shape.to_world"), "flattens the cube"))?,
            ))
        }
        ShapeSpec::Mesh { file, face_normals, to_world } => {
            let path = at("shape.file");
            file.check().map_err(|e| invalid(&path, e.to_string()))?;
            let format = MeshFormat::from_file_name(&file.file)
                .ok_or_else(|| invalid(&path, format!("{:?}: the name must end in .obj or .ply", file.file)))?;
            let t = match to_world {
                Some(rows) => transform(&at("shape.to_world"), rows)?,
                None => Transform::IDENTITY,
            };
            let bytes = assets.mesh_bytes(file).map_err(|e| invalid(&path, e.to_string()))?;
            let data = MeshData::read(format, &bytes).map_err(|e| invalid(&path, format!("{:?}: {e}", file.file)))?;
            Shape::Mesh(Arc::new(
                Mesh::new(&data, &t, *face_normals)
                    .ok_or_else(|| invalid(&path, format!("{:?}: every triangle has zero area", file.file)))?,
            ))
        }
    })
}

/// Mitsuba's cube: [−1, 1]³, two triangles a face, counter-clockwise seen from outside.
pub fn cube_mesh() -> MeshData {
    let positions: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            )
        })
        .collect();
    // Faces as corner quadruples (counter-clockwise from outside).
    let faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let triangles = faces.iter().flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]]).collect();
    MeshData { positions, normals: Vec::new(), triangles }
}

fn material(spec: &MaterialSpec, at: &dyn Fn(&str) -> String) -> Result<Material, SceneError> {
    let sides = |one_sided: bool| if one_sided { Sides::Front } else { Sides::Both };
    Ok(match spec {
        MaterialSpec::Lambertian { albedo, one_sided } => {
            Material::Lambertian { albedo: reflectance(&at("material.albedo"), *albedo)?, sides: sides(*one_sided) }
        }
        MaterialSpec::Metal { albedo, fuzz, one_sided } => {
            let albedo = reflectance(&at("material.albedo"), *albedo)?;
            if !(0.0..=1.0).contains(fuzz) {
                return Err(invalid(at("material.fuzz"), format!("must be in [0, 1], got {fuzz}")));
            }
            Material::Metal { albedo, fuzz: *fuzz, sides: sides(*one_sided) }
        }
        MaterialSpec::Dielectric { ior, ext_ior } => {
            for (field, v) in [("material.ior", Some(*ior)), ("material.ext_ior", *ext_ior)] {
                if let Some(v) = v {
                    if !(v.is_finite() && (1.0..=10.0).contains(&v)) {
                        return Err(invalid(at(field), format!("must be in [1, 10], got {v}")));
                    }
                }
            }
            Material::Dielectric { ior: ior / ext_ior.unwrap_or(1.0) }
        }
        MaterialSpec::Emitter { radiance } => {
            let radiance = vector(&at("material.radiance"), *radiance)?;
            if radiance.min_element() < 0.0 {
                return Err(invalid(at("material.radiance"), format!("must be ≥ 0, got {:?}", radiance.to_array())));
            }
            Material::Emitter { radiance }
        }
    })
}

fn vector(path: &str, v: [f64; 3]) -> Result<DVec3, SceneError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(DVec3::from_array(v))
    } else {
        Err(invalid(path, format!("must be finite, got {v:?}")))
    }
}

fn reflectance(path: &str, v: [f64; 3]) -> Result<Rgb, SceneError> {
    if v.iter().all(|x| (0.0..=1.0).contains(x)) {
        Ok(DVec3::from_array(v))
    } else {
        Err(invalid(path, format!("each channel must be in [0, 1], got {v:?}")))
    }
}
