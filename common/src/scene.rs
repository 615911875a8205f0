//! Scenes: the JSON file format, its validation into an internal scene, and the built-in gilded room.

use crate::aggregate::Aggregate;
use crate::camera::Camera;
use crate::material::{Material, Rgb};
use crate::ray::Ray;
use crate::shape::{Quad, Shape, ShapeHit, Sphere};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A scene as written in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub camera: CameraSpec,
    pub objects: Vec<ObjectSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Pinhole position, metres.
    pub look_from: [f64; 3],
    pub look_at: [f64; 3],
    pub up: [f64; 3],
    /// Vertical field of view, degrees.
    pub vfov_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub shape: ShapeSpec,
    pub material: MaterialSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Centre and radius in metres.
    Sphere { center: [f64; 3], radius: f64 },
    /// The parallelogram corner + a·edge_u + b·edge_v, a, b in [0, 1];
    /// it faces (and an emitting quad emits) along edge_u × edge_v.
    Quad { corner: [f64; 3], edge_u: [f64; 3], edge_v: [f64; 3] },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum MaterialSpec {
    Lambertian {
        albedo: [f64; 3],
    },
    /// fuzz 0 is a perfect mirror.
    Metal {
        albedo: [f64; 3],
        fuzz: f64,
    },
    Dielectric {
        ior: f64,
    },
    /// Radiance, W·sr⁻¹·m⁻² per channel.
    Emitter {
        radiance: [f64; 3],
    },
}

/// Why a scene was rejected. `path` names the field (`objects[3].shape.radius`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("scene JSON at {path} (line {line}, column {column}): {reason}")]
    Syntax { path: String, line: usize, column: usize, reason: String },
}

fn invalid(path: impl Into<String>, reason: impl Into<String>) -> SceneError {
    SceneError::Invalid { path: path.into(), reason: reason.into() }
}

/// Most objects a scene may hold (intersection is a linear scan).
pub const MAX_OBJECTS: usize = 10_000;

/// One validated object.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: Option<String>,
    pub shape: Shape,
    pub material: Material,
}

/// A validated scene: every object well formed, the camera well posed.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    spec: SceneSpec,
    objects: Vec<Object>,
    /// Indices into `objects` of the emitters.
    lights: Vec<u32>,
    /// The shapes again, in the layout the hit loops want.
    aggregate: Aggregate,
}

/// Where a ray meets the scene.
#[derive(Debug, Clone, Copy)]
pub struct SceneHit {
    pub object: u32,
    pub hit: ShapeHit,
}

impl SceneSpec {
    /// Parses and validates a scene file's text.
    pub fn parse(json: &str) -> Result<Scene, SceneError> {
        let de = &mut serde_json::Deserializer::from_str(json);
        let spec: SceneSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            SceneError::Syntax { path, line: inner.line(), column: inner.column(), reason: inner.to_string() }
        })?;
        spec.validate()
    }

    pub fn validate(&self) -> Result<Scene, SceneError> {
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
        if !(c.vfov_deg > 0.0 && c.vfov_deg < 180.0) {
            return Err(invalid("camera.vfov_deg", format!("must be in (0, 180) degrees, got {}", c.vfov_deg)));
        }
        if self.objects.is_empty() {
            return Err(invalid("objects", "must hold at least one object"));
        }
        if self.objects.len() > MAX_OBJECTS {
            return Err(invalid("objects", format!("at most {MAX_OBJECTS} objects, got {}", self.objects.len())));
        }
        let mut objects = Vec::with_capacity(self.objects.len());
        let mut lights = Vec::new();
        for (i, o) in self.objects.iter().enumerate() {
            let at = |field: &str| format!("objects[{i}].{field}");
            let shape = match &o.shape {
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
            };
            let material = match &o.material {
                MaterialSpec::Lambertian { albedo } => {
                    Material::Lambertian { albedo: reflectance(&at("material.albedo"), *albedo)? }
                }
                MaterialSpec::Metal { albedo, fuzz } => {
                    let albedo = reflectance(&at("material.albedo"), *albedo)?;
                    if !(0.0..=1.0).contains(fuzz) {
                        return Err(invalid(at("material.fuzz"), format!("must be in [0, 1], got {fuzz}")));
                    }
                    Material::Metal { albedo, fuzz: *fuzz }
                }
                MaterialSpec::Dielectric { ior } => {
                    if !(ior.is_finite() && *ior >= 1.0 && *ior <= 10.0) {
                        return Err(invalid(at("material.ior"), format!("must be in [1, 10], got {ior}")));
                    }
                    Material::Dielectric { ior: *ior }
                }
                MaterialSpec::Emitter { radiance } => {
                    let radiance = vector(&at("material.radiance"), *radiance)?;
                    if radiance.min_element() < 0.0 {
                        return Err(invalid(
                            at("material.radiance"),
                            format!("must be ≥ 0, got {:?}", radiance.to_array()),
                        ));
                    }
                    lights.push(i as u32);
                    Material::Emitter { radiance }
                }
            };
            objects.push(Object { name: o.name.clone(), shape, material });
        }
        let aggregate = Aggregate::new(objects.iter().map(|o| &o.shape));
        Ok(Scene { spec: self.clone(), objects, lights, aggregate })
    }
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

impl Scene {
    /// The spec this scene was validated from.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Object indices of the emitters.
    pub fn lights(&self) -> &[u32] {
        &self.lights
    }

    /// The camera for an image of this aspect ratio (width / height).
    pub fn camera(&self, aspect: f64) -> Camera {
        let c = &self.spec.camera;
        Camera::new(
            DVec3::from_array(c.look_from),
            DVec3::from_array(c.look_at),
            DVec3::from_array(c.up),
            c.vfov_deg,
            aspect,
        )
    }

    /// Nearest hit along the ray with distance in (0, t_max_m).
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max_m: f64) -> Option<SceneHit> {
        let hit = self.aggregate.closest_hit(ray, t_max_m)?;
        let shape = &self.objects[hit.object as usize].shape;
        Some(SceneHit { object: hit.object, hit: shape.surface_at(ray, hit.t_m, hit.primitive) })
    }

    /// Whether anything other than object `target` lies along the ray within
    /// (0, t_max_m). The target (the light a shadow ray aims at) is skipped
    /// rather than clipped by distance: near a sphere's silhouette its hit
    /// distance is ill-conditioned, and a convex light cannot hide its own
    /// sampled point.
    #[inline]
    pub fn occluded(&self, ray: &Ray, t_max_m: f64, target: u32) -> bool {
        self.aggregate.any_hit(ray, t_max_m, target)
    }

    /// A lower bound on any path's arrival time: the straight distance from
    /// the pinhole to the nearest emitter surface, over c (a path is never
    /// shorter than that, and glass only lengthens it). Quads and disks use
    /// the distance to their plane, meshes to their bounding box: neither is
    /// larger than to the shape.
    pub fn earliest_arrival_s(&self) -> f64 {
        let eye = DVec3::from_array(self.spec.camera.look_from);
        let nearest = self
            .lights
            .iter()
            .map(|&i| self.objects[i as usize].shape.distance_lower_bound_m(eye))
            .fold(f64::INFINITY, f64::min);
        nearest / crate::SPEED_OF_LIGHT_M_PER_S
    }

    /// The default scene, the gilded room of the original toy (ARCHITECTURE.md, "The default scene").
    pub fn gilded_room() -> Scene {
        gilded_room_spec().validate().expect("the built-in scene is valid")
    }
}

/// The gilded room as a spec (also shipped as `scenes/gilded-room.json`).
pub fn gilded_room_spec() -> SceneSpec {
    let cream = [0.82, 0.76, 0.62];
    let sphere = |name: &str, center: [f64; 3], radius: f64, material: MaterialSpec| ObjectSpec {
        name: Some(name.into()),
        shape: ShapeSpec::Sphere { center, radius },
        material,
    };
    let lambert = |albedo| MaterialSpec::Lambertian { albedo };
    SceneSpec {
        camera: CameraSpec {
            look_from: [0.0, 0.27, 0.85],
            look_at: [0.0, 0.27, 0.0],
            up: [0.0, 1.0, 0.0],
            vfov_deg: 40.0,
        },
        objects: vec![
            sphere("floor", [0.0, -1000.0, 0.0], 1000.0, lambert(cream)),
            sphere("ceiling", [0.0, 1000.55, 0.0], 1000.0, lambert(cream)),
            sphere("back wall", [0.0, 0.0, -1000.55], 1000.0, lambert(cream)),
            sphere("left wall", [-1000.275, 0.0, 0.0], 1000.0, lambert([0.55, 0.25, 0.10])),
            sphere("right wall", [1000.275, 0.0, 0.0], 1000.0, lambert([0.50, 0.35, 0.10])),
            sphere(
                "gold sphere",
                [-0.10, 0.10, -0.30],
                0.10,
                MaterialSpec::Metal { albedo: [1.00, 0.78, 0.35], fuzz: 0.02 },
            ),
            sphere("satin-gold sphere", [0.13, 0.08, -0.20], 0.08, lambert([0.78, 0.58, 0.22])),
            sphere("emitter", [0.0, 0.50, -0.30], 0.04, MaterialSpec::Emitter { radiance: [50.0, 38.0, 18.0] }),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_object(obj: &str) -> String {
        format!(
            r#"{{"camera": {{"look_from": [0,0,1], "look_at": [0,0,0], "up": [0,1,0], "vfov_deg": 40}},
                "objects": [{{"shape": {{"type": "sphere", "center": [0,0,0], "radius": 1}}, "material": {{"type": "lambertian", "albedo": [0.5,0.5,0.5]}}}}, {obj}]}}"#
        )
    }

    fn error_of(json: &str) -> String {
        SceneSpec::parse(json).expect_err("must be rejected").to_string()
    }

    #[test]
    fn shipped_file_is_the_built_in_scene() {
        let text = include_str!("../../scenes/gilded-room.json");
        assert_eq!(SceneSpec::parse(text).expect("valid"), Scene::gilded_room());
    }

    #[test]
    fn shipped_example_scene_is_valid() {
        let scene = SceneSpec::parse(include_str!("../../scenes/floor-and-light.json")).expect("valid");
        assert_eq!((scene.objects().len(), scene.lights().len()), (2, 1));
    }

    #[test]
    fn negative_radius_names_field() {
        let e = error_of(&with_object(
            r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": -0.1}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
        ));
        assert_eq!(e, "objects[1].shape.radius: must be > 0, got -0.1");
    }

    #[test]
    fn bad_values_name_their_fields() {
        let cases = [
            (
                r#"{"shape": {"type": "quad", "corner": [0,0,0], "edge_u": [1,0,0], "edge_v": [2,0,0]}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
                "objects[1].shape.edge_v",
            ),
            (
                r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": 1}, "material": {"type": "lambertian", "albedo": [1.5,1,1]}}"#,
                "objects[1].material.albedo",
            ),
            (
                r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": 1}, "material": {"type": "metal", "albedo": [1,1,1], "fuzz": 2}}"#,
                "objects[1].material.fuzz",
            ),
            (
                r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": 1}, "material": {"type": "dielectric", "ior": 0.5}}"#,
                "objects[1].material.ior",
            ),
            (
                r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": 1}, "material": {"type": "emitter", "radiance": [-1,0,0]}}"#,
                "objects[1].material.radiance",
            ),
        ];
        for (obj, field) in cases {
            let e = error_of(&with_object(obj));
            assert!(e.starts_with(&format!("{field}: ")), "{e}");
        }
    }

    #[test]
    fn type_errors_name_their_path() {
        let e = error_of(&with_object(
            r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": "big"}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
        ));
        // Internally tagged enums are buffered by serde, so the path stops at
        // the shape; the message names the offending value.
        assert!(e.contains("objects[1].shape") && e.contains("\"big\""), "{e}");
        let e = error_of(&with_object(
            r#"{"shape": {"type": "cube"}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
        ));
        assert!(e.contains("objects[1].shape") && e.contains("cube"), "{e}");
        let e = error_of(r#"{"camera": {"look_from": [0,0,1]}"#);
        assert!(e.contains("line 1"), "{e}");
    }

    #[test]
    fn camera_is_checked() {
        let good = with_object(
            r#"{"shape": {"type": "sphere", "center": [0,0,0], "radius": 1}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
        );
        assert!(SceneSpec::parse(&good).is_ok());
        let e = error_of(&good.replace(r#""up": [0,1,0]"#, r#""up": [0,0,1]"#));
        assert!(e.starts_with("camera.up: "), "{e}");
        let e = error_of(&good.replace(r#""vfov_deg": 40"#, r#""vfov_deg": 180"#));
        assert!(e.starts_with("camera.vfov_deg: "), "{e}");
    }
}
