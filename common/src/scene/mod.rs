//! Scenes: a validated scene (objects, lights chosen by power, the
//! aggregate), and the built-in gilded room. The JSON format is `spec`,
//! mesh files come through `assets`.

mod assets;
mod spec;

pub use assets::{AssetError, AssetResolver, FsAssets, MeshRef, NoAssets, sha256_hex};
pub use spec::{
    CameraSpec, FieldOfView, FovAxis, MAX_OBJECTS, MAX_SCENE_TRIANGLES, MaterialSpec, MatrixRows, ObjectSpec,
    SceneError, SceneSpec, ShapeSpec, cube_mesh,
};

use crate::aggregate::Aggregate;
use crate::camera::Camera;
use crate::filter::PixelFilter;
use crate::material::Material;
use crate::ray::Ray;
use crate::shape::{BoundingSphere, Shape, ShapeHit};
use glam::DVec3;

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
    /// Running sums of the emitters' powers over `lights`, normalised to end at 1.
    light_cdf: Vec<f64>,
    /// Per object: the probability that next-event estimation picks it (0
    /// for non-emitters).
    light_pick_pdf: Vec<f64>,
    /// The shapes again, in the layout the hit loops want.
    aggregate: Aggregate,
    /// Spheres holding the emitters (one holding them all past
    /// [`MAX_EMITTER_BOUNDS`]): no path delivers light from a point in
    /// less optical length than its distance to them.
    emitter_bounds: Vec<BoundingSphere>,
}

/// More emitters than this are bounded by one sphere holding them all, so
/// the test of every path vertex against them stays a few operations.
const MAX_EMITTER_BOUNDS: usize = 4;

/// Where a ray meets the scene.
#[derive(Debug, Clone, Copy)]
pub struct SceneHit {
    pub object: u32,
    pub hit: ShapeHit,
}

/// A light chosen for next-event estimation, and the probability of that choice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightChoice {
    pub object: u32,
    pub pdf: f64,
}

impl Scene {
    /// Indexes validated objects: the emitters and their power distribution
    /// (π · mean radiance · area, what a one-sided Lambertian emitter
    /// radiates), and the aggregate.
    fn from_objects(spec: SceneSpec, objects: Vec<Object>) -> Scene {
        let mut lights = Vec::new();
        let mut powers = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            if let Material::Emitter { radiance } = o.material {
                lights.push(i as u32);
                powers.push(std::f64::consts::PI * radiance.element_sum() / 3.0 * o.shape.area_m2());
            }
        }
        let total: f64 = powers.iter().sum();
        let mut light_pick_pdf = vec![0.0; objects.len()];
        let mut light_cdf = Vec::with_capacity(lights.len());
        if total > 0.0 && total.is_finite() {
            let mut acc = 0.0;
            for (&i, p) in lights.iter().zip(&powers) {
                light_pick_pdf[i as usize] = p / total;
                acc += p / total;
                light_cdf.push(acc);
            }
        } else {
            // Every emitter black (or power beyond f64): pick uniformly.
            for (k, &i) in lights.iter().enumerate() {
                light_pick_pdf[i as usize] = 1.0 / lights.len() as f64;
                light_cdf.push((k + 1) as f64 / lights.len() as f64);
            }
        }
        if let Some(last) = light_cdf.last_mut() {
            *last = 1.0;
        }
        let aggregate = Aggregate::new(objects.iter().map(|o| &o.shape));
        let mut emitter_bounds: Vec<BoundingSphere> =
            lights.iter().map(|&i| objects[i as usize].shape.bounding_sphere()).collect();
        if emitter_bounds.len() > MAX_EMITTER_BOUNDS {
            let (lo, hi) = emitter_bounds
                .iter()
                .fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(lo, hi), b| {
                    (lo.min(b.center - b.radius_m), hi.max(b.center + b.radius_m))
                });
            let center = 0.5 * (lo + hi);
            let radius_m = emitter_bounds.iter().map(|b| (b.center - center).length() + b.radius_m).fold(0.0, f64::max);
            emitter_bounds = vec![BoundingSphere { center, radius_m }];
        }
        Scene { spec, objects, lights, light_cdf, light_pick_pdf, aggregate, emitter_bounds }
    }

    /// The light that `u` in [0, 1) picks, by power. `None` without emitters.
    #[inline]
    pub fn pick_light(&self, u: f64) -> Option<LightChoice> {
        if self.lights.is_empty() {
            return None;
        }
        let k = self.light_cdf.partition_point(|&c| c <= u).min(self.lights.len() - 1);
        let object = self.lights[k];
        Some(LightChoice { object, pdf: self.light_pick_pdf[object as usize] })
    }

    /// The probability that [`Scene::pick_light`] picks object `object`.
    #[inline]
    pub fn light_pick_pdf(&self, object: u32) -> f64 {
        self.light_pick_pdf[object as usize]
    }

    /// The aggregate (its BVH's size, and the linear oracle, for tests and benchmarks).
    pub fn aggregate(&self) -> &Aggregate {
        &self.aggregate
    }

    /// The camera's pixel filter.
    pub fn pixel_filter(&self) -> PixelFilter {
        self.spec.camera.filter
    }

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
        let vfov_deg = match (c.vfov_deg, c.fov) {
            (Some(v), _) => v,
            (None, Some(f)) => f.vertical_deg(aspect),
            (None, None) => unreachable!("validated: one of vfov_deg and fov"),
        };
        Camera::new(
            DVec3::from_array(c.look_from),
            DVec3::from_array(c.look_at),
            DVec3::from_array(c.up),
            vfov_deg,
            aspect,
        )
        .with_near_clip(c.near_clip_m.unwrap_or(0.0))
    }

    /// Nearest hit along the ray with distance in (0, t_max_m).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn intersect(&self, ray: &Ray, t_max_m: f64) -> Option<SceneHit> {
        let hit = self.aggregate.closest_hit(ray, t_max_m)?;
        let shape = &self.objects[hit.object as usize].shape;
        Some(SceneHit { object: hit.object, hit: shape.surface_at(ray, hit.t_m, hit.primitive) })
    }

    /// Whether anything other than object `target` lies along the ray within
    /// (0, t_max_m). The target (the light a shadow ray aims at) is skipped
    /// rather than clipped by distance: near a sphere's silhouette its hit
    /// distance is ill-conditioned, and a convex or flat light cannot hide
    /// its own sampled point. (A mesh light can: the integrator passes
    /// `u32::MAX`, skipping nothing, and clips the distance instead.)
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn occluded(&self, ray: &Ray, t_max_m: f64, target: u32) -> bool {
        self.aggregate.any_hit(ray, t_max_m, target)
    }

    /// Whether every emitter lies farther than `reach_m` from `p`, so that
    /// no path from `p` delivers light within that optical length (glass
    /// only lengthens a path). True without emitters.
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn emitters_beyond(&self, p: DVec3, reach_m: f64) -> bool {
        self.emitter_bounds.iter().all(|b| b.farther_than(p, reach_m))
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
        // Lengths count from the near clip plane: at most that much less.
        let near = self.spec.camera.near_clip_m.unwrap_or(0.0);
        (nearest - near).max(0.0) / crate::SPEED_OF_LIGHT_M_PER_S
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
    let lambert = |albedo| MaterialSpec::Lambertian { albedo, one_sided: false };
    SceneSpec {
        camera: CameraSpec {
            look_from: [0.0, 0.27, 0.85],
            look_at: [0.0, 0.27, 0.0],
            up: [0.0, 1.0, 0.0],
            vfov_deg: Some(40.0),
            fov: None,
            near_clip_m: None,
            filter: PixelFilter::Box {},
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
                MaterialSpec::Metal { albedo: [1.00, 0.78, 0.35], fuzz: 0.02, one_sided: false },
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
        let text = include_str!("../../../scenes/gilded-room.json");
        assert_eq!(SceneSpec::parse(text).expect("valid"), Scene::gilded_room());
    }

    /// Job ids hash the serialised spec: the fields added for meshes and
    /// Mitsuba scenes are left out when unused, so the gilded room (and every
    /// older scene) serialises as before.
    #[test]
    fn new_fields_are_not_written_when_unused() {
        let json = serde_json::to_string(&gilded_room_spec()).expect("json");
        for key in ["one_sided", "fov\"", "near_clip_m", "filter", "ext_ior", "to_world", "face_normals"] {
            assert!(!json.contains(key), "{key} in {json}");
        }
        assert!(json.starts_with(r#"{"camera":{"look_from":[0.0,0.27,0.85],"look_at":[0.0,0.27,0.0],"up":[0.0,1.0,0.0],"vfov_deg":40.0},"objects":[{"name":"floor","shape":{"type":"sphere","center":[0.0,-1000.0,0.0],"radius":1000.0},"material":{"type":"lambertian","albedo":[0.82,0.76,0.62]}}"#), "{json}");
    }

    #[test]
    fn shipped_example_scene_is_valid() {
        let scene = SceneSpec::parse(include_str!("../../../scenes/floor-and-light.json")).expect("valid");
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
            r#"{"shape": {"type": "cylinder"}, "material": {"type": "lambertian", "albedo": [1,1,1]}}"#,
        ));
        assert!(e.contains("objects[1].shape") && e.contains("cylinder"), "{e}");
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
