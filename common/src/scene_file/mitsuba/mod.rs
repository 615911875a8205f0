//! Mitsuba 3 XML scenes: exact for the plugins and parameters supported,
//! refused with element, plugin and line for anything else.
//!
//! Supported: shapes obj, ply, rectangle, cube, sphere, disk (to_world,
//! face_normals, an area emitter, an inline or referenced BSDF); the BSDFs
//! of `bsdf`; the sensor, film, filter, sampler and integrator of `sensor`;
//! `<default>` parameters and `$name` substitution.

mod bsdf;
mod sensor;
mod tree;

use super::{LoadedScene, SceneFileError, SettingsFromFile};
use crate::scene::{FsAssets, MaterialSpec, ObjectSpec, SceneSpec, ShapeSpec};
use crate::transform::Transform;
use glam::{DMat4, DVec3};
use std::collections::BTreeMap;
use tree::{Ctx, Obj};

/// Parses Mitsuba XML text (`file` names it in messages); meshes are named
/// relative to `assets.root` and hashed.
pub fn parse(
    text: &str,
    file: &str,
    defines: &BTreeMap<String, String>,
    assets: &FsAssets,
) -> Result<LoadedScene, SceneFileError> {
    let ctx = Ctx { file: file.to_string() };
    let top = tree::document(&ctx, text, defines)?;
    let mut named_bsdfs: BTreeMap<String, Obj> = BTreeMap::new();
    let mut shapes = Vec::new();
    let mut sensors = Vec::new();
    let mut integrators = Vec::new();
    for obj in top {
        match obj.tag.as_str() {
            "bsdf" => match obj.id.clone() {
                Some(id) => {
                    if named_bsdfs.insert(id.clone(), obj).is_some() {
                        return Err(ctx.xml(0, format!("two BSDFs have the id {id:?}")));
                    }
                }
                None => return Err(ctx.refuse(&obj, obj.line, "a top-level BSDF needs an id")),
            },
            "shape" => shapes.push(obj),
            "sensor" => sensors.push(obj),
            "integrator" => integrators.push(obj),
            "emitter" => {
                return Err(ctx.refuse(
                    &obj,
                    obj.line,
                    "only area emitters inside a shape are supported (no environment, point or other emitters)",
                ));
            }
            _ => return Err(ctx.refuse(&obj, obj.line, format!("<{}> objects are not supported", obj.tag))),
        }
    }
    let mut defaults = SettingsFromFile::default();
    let mut warnings = Vec::new();
    if integrators.len() > 1 {
        return Err(ctx.refuse(&integrators[1], integrators[1].line, "more than one <integrator>"));
    }
    match integrators.into_iter().next() {
        Some(i) => sensor::integrator(&ctx, i, &mut defaults, &mut warnings)?,
        None => {
            let default = Obj {
                tag: "integrator".into(),
                plugin: "path".into(),
                id: None,
                line: 1,
                props: Vec::new(),
                children: Vec::new(),
            };
            sensor::integrator(&ctx, default, &mut defaults, &mut warnings)?;
        }
    }
    if sensors.len() != 1 {
        return Err(ctx.xml(1, format!("the scene must have exactly one <sensor>, it has {}", sensors.len())));
    }
    let sensor = sensor::sensor(&ctx, sensors.remove(0), &mut defaults, &mut warnings)?;
    let mut objects = Vec::new();
    for s in shapes {
        objects.push(shape(&ctx, s, &named_bsdfs, assets)?);
    }
    let scene = SceneSpec { camera: sensor.camera, objects };
    check_far_clip(&ctx, &scene, sensor.far_clip_m, sensor.line, assets)?;
    Ok(LoadedScene { scene, defaults, asset_root: assets.root.clone(), warnings })
}

/// The first segment is not clipped at the far plane: refuse a scene that
/// reaches past it (the default plane, 10 km, holds any room-sized scene).
fn check_far_clip(
    ctx: &Ctx,
    scene: &SceneSpec,
    far_clip_m: f64,
    line: u32,
    assets: &FsAssets,
) -> Result<(), SceneFileError> {
    let valid =
        scene.validate_with(assets).map_err(|error| SceneFileError::Invalid { file: ctx.file.clone(), error })?;
    let eye = DVec3::from_array(scene.camera.look_from);
    let farthest = valid
        .objects()
        .iter()
        .flat_map(|o| (0..o.shape.primitive_count() as u32).map(move |i| o.shape.primitive_bounds(i)))
        .map(|(lo, hi)| (lo - eye).abs().max((hi - eye).abs()).length())
        .fold(0.0, f64::max);
    if farthest > far_clip_m {
        return Err(SceneFileError::Refused {
            file: ctx.file.clone(),
            line,
            element: "sensor".into(),
            plugin: "perspective".into(),
            reason: format!(
                "the scene reaches {farthest:.1} m from the camera, beyond far_clip {far_clip_m} m (far clipping is not supported)"
            ),
        });
    }
    Ok(())
}

fn rows(t: &Transform) -> [[f64; 4]; 4] {
    t.rows()
}

fn shape(
    ctx: &Ctx,
    mut obj: Obj,
    named: &BTreeMap<String, Obj>,
    assets: &FsAssets,
) -> Result<ObjectSpec, SceneFileError> {
    if obj.boolean(ctx, "flip_normals")? == Some(true) {
        return Err(ctx.refuse(&obj, obj.line, "flip_normals true is not supported"));
    }
    let to_world = obj.transform(ctx, "to_world")?.unwrap_or(Transform::IDENTITY);
    let shape = match obj.plugin.as_str() {
        "obj" | "ply" => {
            let file = obj.text(ctx, "filename")?.ok_or_else(|| ctx.refuse(&obj, obj.line, "needs a filename"))?;
            let face_normals = obj.boolean(ctx, "face_normals")?.unwrap_or(false);
            // Texture coordinates are not used: their orientation changes nothing.
            let _ = obj.boolean(ctx, "flip_tex_coords")?;
            let file = assets.hash_file(&file).map_err(|e| ctx.refuse(&obj, obj.line, e.to_string()))?;
            let to_world = (to_world != Transform::IDENTITY).then(|| rows(&to_world));
            ShapeSpec::Mesh { file, face_normals, to_world }
        }
        "rectangle" => {
            // [−1, 1]² at z = 0, facing the transformed +z normal (inverse
            // transpose), which is edge_u × edge_v unless the transform mirrors.
            let corner = to_world.point(DVec3::new(-1.0, -1.0, 0.0));
            let (mut u, mut v) = (to_world.vector(DVec3::X * 2.0), to_world.vector(DVec3::Y * 2.0));
            if to_world.determinant() < 0.0 {
                std::mem::swap(&mut u, &mut v);
            }
            ShapeSpec::Quad { corner: corner.to_array(), edge_u: u.to_array(), edge_v: v.to_array() }
        }
        "disk" => ShapeSpec::Disk { to_world: rows(&to_world) },
        "cube" => {
            if to_world.determinant() < 0.0 {
                return Err(ctx.refuse(&obj, obj.line, "a mirroring to_world on a cube is not supported"));
            }
            ShapeSpec::Cube { to_world: rows(&to_world) }
        }
        "sphere" => {
            let center = obj.vector(ctx, "center")?.unwrap_or(DVec3::ZERO);
            let radius = obj.float(ctx, "radius")?.unwrap_or(1.0);
            // Mitsuba's sphere is to_world · translate(center) · scale(radius).
            let m = to_world.matrix() * DMat4::from_translation(center) * DMat4::from_scale(DVec3::splat(radius));
            let axes = [m.x_axis.truncate(), m.y_axis.truncate(), m.z_axis.truncate()];
            let r = axes[0].length();
            let similar = axes.iter().all(|a| (a.length() - r).abs() <= 1e-9 * r)
                && axes[0].dot(axes[1]).abs() <= 1e-9 * r * r
                && axes[1].dot(axes[2]).abs() <= 1e-9 * r * r
                && axes[0].dot(axes[2]).abs() <= 1e-9 * r * r;
            if !similar || !(r > 0.0) {
                return Err(ctx.refuse(
                    &obj,
                    obj.line,
                    "to_world must keep the sphere round (rotation, uniform scale, translation)",
                ));
            }
            if DMat4::determinant(&m) < 0.0 {
                return Err(ctx.refuse(&obj, obj.line, "a mirroring to_world (an inside-out sphere) is not supported"));
            }
            ShapeSpec::Sphere { center: m.w_axis.truncate().to_array(), radius: r }
        }
        other => return Err(ctx.refuse(&obj, obj.line, format!("the shape plugin {other:?} is not supported"))),
    };
    let mut bsdfs = obj.children_tagged("bsdf");
    for r in obj.children_tagged("ref") {
        let target =
            named.get(&r.plugin).ok_or_else(|| ctx.xml(r.line, format!("<ref id={:?}> names no BSDF", r.plugin)))?;
        bsdfs.push(target.clone());
    }
    let emitters = obj.children_tagged("emitter");
    if bsdfs.len() > 1 || emitters.len() > 1 {
        return Err(ctx.refuse(&obj, obj.line, "at most one BSDF and one emitter per shape"));
    }
    let material = bsdfs.into_iter().next().map(|b| bsdf::material(ctx, b, true)).transpose()?;
    let material = match emitters.into_iter().next() {
        None => material.unwrap_or(MaterialSpec::Lambertian { albedo: [0.5; 3], one_sided: true }),
        Some(mut e) => {
            if e.plugin != "area" {
                return Err(ctx.refuse(&e, e.line, "only area emitters are supported on shapes"));
            }
            let radiance = e.color(ctx, "radiance")?.ok_or_else(|| ctx.refuse(&e, e.line, "needs a radiance"))?;
            e.finish(ctx)?;
            let black = matches!(material, Some(MaterialSpec::Lambertian { albedo: [0.0, 0.0, 0.0], .. }));
            if !black {
                return Err(ctx.refuse(&obj, obj.line, "an emitting shape must have a black BSDF (<bsdf type=\"diffuse\"> with reflectance 0): emitters here do not reflect, and a shape without a BSDF reflects as Mitsuba's default diffuse 0.5"));
            }
            MaterialSpec::Emitter { radiance }
        }
    };
    obj.finish(ctx)?;
    Ok(ObjectSpec { name: obj.id.clone(), shape, material })
}
