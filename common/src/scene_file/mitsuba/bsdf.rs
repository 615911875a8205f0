//! Mitsuba BSDFs to materials: `diffuse`, `conductor` (material "none"),
//! `dielectric`, and `twosided` around a diffuse or conductor.

use super::tree::{Ctx, Obj, Prop, Value};
use crate::scene::MaterialSpec;
use crate::scene_file::SceneFileError;

/// Mitsuba's named indices of refraction (its ior.h; f32 values as Mitsuba holds them).
const NAMED_IORS: [(&str, f32); 23] = [
    ("vacuum", 1.0),
    ("helium", 1.000036),
    ("hydrogen", 1.000132),
    ("air", 1.000277),
    ("carbon dioxide", 1.00045),
    ("water", 1.3330),
    ("acetone", 1.36),
    ("ethanol", 1.361),
    ("carbon tetrachloride", 1.461),
    ("glycerol", 1.4729),
    ("benzene", 1.501),
    ("silicone oil", 1.52045),
    ("bromine", 1.661),
    ("water ice", 1.31),
    ("fused quartz", 1.458),
    ("pyrex", 1.470),
    ("acrylic glass", 1.49),
    ("polypropylene", 1.49),
    ("bk7", 1.5046),
    ("sodium chloride", 1.544),
    ("amber", 1.55),
    ("pet", 1.5750),
    ("diamond", 2.419),
];

/// A `<float>` index, or a `<string>` naming one.
fn ior(ctx: &Ctx, obj: &mut Obj, name: &str, default: &str) -> Result<f64, SceneFileError> {
    let line = obj.line;
    let named = match obj.take(name) {
        None => default.to_string(),
        Some(Prop { value: Value::Float(v), .. }) => return Ok(v),
        Some(Prop { value: Value::Text(v), .. }) => v,
        Some(p) => return Err(ctx.refuse(obj, p.line, format!("{name:?} must be a <float> or a <string>"))),
    };
    NAMED_IORS
        .iter()
        .find(|(n, _)| *n == named.to_ascii_lowercase())
        .map(|&(_, v)| v as f64)
        .ok_or_else(|| ctx.refuse(obj, line, format!("unknown index of refraction {named:?} for {name:?}")))
}

/// A BSDF as a material; `sided` false inside `twosided`.
pub(super) fn material(ctx: &Ctx, mut obj: Obj, one_sided: bool) -> Result<MaterialSpec, SceneFileError> {
    let m = match obj.plugin.as_str() {
        "diffuse" => {
            let albedo = obj.color(ctx, "reflectance")?.unwrap_or([0.5; 3]);
            MaterialSpec::Lambertian { albedo, one_sided }
        }
        "conductor" => {
            let preset = obj.text(ctx, "material")?.unwrap_or_else(|| "none".into());
            if preset != "none" {
                return Err(ctx.refuse(
                    &obj,
                    obj.line,
                    format!("material {preset:?}: only \"none\" (a perfect mirror) is supported"),
                ));
            }
            let albedo = obj.color(ctx, "specular_reflectance")?.unwrap_or([1.0; 3]);
            MaterialSpec::Metal { albedo, fuzz: 0.0, one_sided }
        }
        "dielectric" => {
            if !one_sided {
                return Err(ctx.refuse(
                    &obj,
                    obj.line,
                    "a dielectric is already two-sided; twosided around it is not supported",
                ));
            }
            let int_ior = ior(ctx, &mut obj, "int_ior", "bk7")?;
            let ext_ior = ior(ctx, &mut obj, "ext_ior", "air")?;
            for name in ["specular_reflectance", "specular_transmittance"] {
                if let Some(v) = obj.color(ctx, name)? {
                    if v != [1.0; 3] {
                        return Err(ctx.refuse(&obj, obj.line, format!("{name:?} other than 1 is not supported")));
                    }
                }
            }
            MaterialSpec::Dielectric { ior: int_ior, ext_ior: Some(ext_ior) }
        }
        "twosided" => {
            if !one_sided {
                return Err(ctx.refuse(&obj, obj.line, "twosided inside twosided"));
            }
            let mut inner = obj.children_tagged("bsdf");
            if inner.len() != 1 {
                return Err(ctx.refuse(
                    &obj,
                    obj.line,
                    "twosided must hold exactly one <bsdf> (distinct front and back BSDFs are not supported)",
                ));
            }
            let inner = inner.remove(0);
            obj.finish(ctx)?;
            return material(ctx, inner, false);
        }
        other => return Err(ctx.refuse(&obj, obj.line, format!("the BSDF plugin {other:?} is not supported"))),
    };
    obj.finish(ctx)?;
    Ok(m)
}
