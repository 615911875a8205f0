//! Mitsuba's sensor, film, reconstruction filter, sampler and integrator:
//! the camera, and the render settings the file implies.

use super::tree::{Ctx, Obj};
use crate::SPEED_OF_LIGHT_M_PER_S as C;
use crate::filter::PixelFilter;
use crate::scene::{CameraSpec, FieldOfView, FovAxis};
use crate::scene_file::{SceneFileError, SettingsFromFile};
use crate::settings::{MAX_DEPTH, PulseShape};
use glam::DVec3;

/// Mitsuba's default far clip plane, metres.
pub(super) const DEFAULT_FAR_CLIP_M: f64 = 1e4;

/// The camera, and the far clip plane its first segment must not exceed.
pub(super) struct Sensor {
    pub camera: CameraSpec,
    pub far_clip_m: f64,
    pub line: u32,
}

pub(super) fn sensor(
    ctx: &Ctx,
    mut obj: Obj,
    defaults: &mut SettingsFromFile,
    warnings: &mut Vec<String>,
) -> Result<Sensor, SceneFileError> {
    if obj.plugin != "perspective" {
        return Err(ctx.refuse(
            &obj,
            obj.line,
            format!("the sensor plugin {:?} is not supported (only perspective)", obj.plugin),
        ));
    }
    let to_world = obj.transform(ctx, "to_world")?.unwrap_or(crate::transform::Transform::IDENTITY);
    let m = to_world.matrix();
    let axes = [m.x_axis.truncate(), m.y_axis.truncate(), m.z_axis.truncate()];
    let rigid = axes.iter().all(|a| (a.length() - 1.0).abs() < 1e-6)
        && axes[0].dot(axes[1]).abs() < 1e-6
        && axes[1].dot(axes[2]).abs() < 1e-6
        && axes[0].dot(axes[2]).abs() < 1e-6
        && to_world.determinant() > 0.0;
    if !rigid {
        return Err(ctx.refuse(&obj, obj.line, "to_world must be a rotation and a translation (no scale or mirror)"));
    }
    let origin = to_world.point(DVec3::ZERO);
    let forward = axes[2];
    let up = axes[1];
    let fov = match (obj.float(ctx, "fov")?, obj.text(ctx, "focal_length")?) {
        (Some(_), Some(_)) => return Err(ctx.refuse(&obj, obj.line, "give either fov or focal_length")),
        (Some(deg), None) => {
            let axis = match obj.text(ctx, "fov_axis")?.unwrap_or_else(|| "x".into()).to_ascii_lowercase().as_str() {
                "x" => FovAxis::X,
                "y" => FovAxis::Y,
                "diagonal" => FovAxis::Diagonal,
                "smaller" => FovAxis::Smaller,
                "larger" => FovAxis::Larger,
                other => {
                    return Err(ctx.refuse(
                        &obj,
                        obj.line,
                        format!("fov_axis {other:?} is not x, y, diagonal, smaller or larger"),
                    ));
                }
            };
            FieldOfView { axis, deg }
        }
        (None, focal) => {
            let f = focal.unwrap_or_else(|| "50mm".into());
            let mm: f64 = f
                .trim_end_matches("mm")
                .parse()
                .map_err(|_| ctx.refuse(&obj, obj.line, format!("focal_length {f:?} is not of the form <x>mm")))?;
            // A 36 × 24 mm frame's diagonal (Mitsuba's convention).
            FieldOfView {
                axis: FovAxis::Diagonal,
                deg: 2.0 * ((36f64 * 36.0 + 24.0 * 24.0).sqrt() / (2.0 * mm)).atan().to_degrees(),
            }
        }
    };
    let near_clip_m = obj.float(ctx, "near_clip")?.unwrap_or(1e-2);
    let far_clip_m = obj.float(ctx, "far_clip")?.unwrap_or(DEFAULT_FAR_CLIP_M);
    if !(near_clip_m >= 0.0 && far_clip_m > near_clip_m) {
        return Err(ctx.refuse(&obj, obj.line, "need 0 ≤ near_clip < far_clip"));
    }
    for name in ["principal_point_offset_x", "principal_point_offset_y"] {
        if obj.float(ctx, name)?.is_some_and(|v| v != 0.0) {
            return Err(ctx.refuse(&obj, obj.line, format!("{name:?} other than 0 is not supported")));
        }
    }
    let mut filter = PixelFilter::Gaussian { stddev_px: 0.5 };
    let mut transient = false;
    let films = obj.children_tagged("film");
    if films.len() > 1 {
        return Err(ctx.refuse(&obj, obj.line, "more than one <film>"));
    }
    if let Some(film_obj) = films.into_iter().next() {
        (filter, transient) = film(ctx, film_obj, defaults, warnings)?;
    } else {
        (defaults.width, defaults.height) = (Some(768), Some(576));
    }
    let samplers = obj.children_tagged("sampler");
    if samplers.len() > 1 {
        return Err(ctx.refuse(&obj, obj.line, "more than one <sampler>"));
    }
    defaults.spp = Some(4); // Mitsuba's independent sampler when none is named
    for mut s in samplers {
        // Which sequence draws the samples changes the noise, not the image;
        // our own sampler draws them.
        if let Some(n) = s.integer(ctx, "sample_count")? {
            if n < 1 {
                return Err(ctx.refuse(&s, s.line, format!("sample_count must be ≥ 1, got {n}")));
            }
            defaults.spp = Some(n as u64);
        }
        if let Some(seed) = s.integer(ctx, "seed")? {
            defaults.seed = Some(seed as u64);
        }
        s.finish(ctx)?;
    }
    if !transient {
        // A steady film: the bins are the caller's.
        defaults.bins = None;
    }
    obj.finish(ctx)?;
    let camera = CameraSpec {
        look_from: origin.to_array(),
        look_at: (origin + forward).to_array(),
        up: up.to_array(),
        vfov_deg: None,
        fov: Some(fov),
        near_clip_m: Some(near_clip_m),
        filter,
    };
    Ok(Sensor { camera, far_clip_m, line: obj.line })
}

/// The film's size, bins and filter; whether it is transient.
fn film(
    ctx: &Ctx,
    mut obj: Obj,
    defaults: &mut SettingsFromFile,
    warnings: &mut Vec<String>,
) -> Result<(PixelFilter, bool), SceneFileError> {
    let transient = match obj.plugin.as_str() {
        "hdrfilm" => false,
        "transient_hdr_film" => true,
        other => {
            return Err(ctx.refuse(
                &obj,
                obj.line,
                format!("the film plugin {other:?} is not supported (hdrfilm, transient_hdr_film)"),
            ));
        }
    };
    let edge = |obj: &mut Obj, name: &str, default: i64| -> Result<u32, SceneFileError> {
        let v = obj.integer(ctx, name)?.unwrap_or(default);
        u32::try_from(v)
            .ok()
            .filter(|&v| v >= 1)
            .ok_or_else(|| ctx.refuse(obj, obj.line, format!("{name} must be ≥ 1, got {v}")))
    };
    defaults.width = Some(edge(&mut obj, "width", 768)?);
    defaults.height = Some(edge(&mut obj, "height", 576)?);
    obj.ignore_output_format(ctx, warnings);
    if transient {
        defaults.bins = Some(edge(&mut obj, "temporal_bins", 2048)?);
        let width_opl = obj.float(ctx, "bin_width_opl")?.unwrap_or(0.003);
        let start_opl = obj.float(ctx, "start_opl")?.unwrap_or(0.0);
        if !(width_opl > 0.0) {
            return Err(ctx.refuse(&obj, obj.line, format!("bin_width_opl must be > 0, got {width_opl}")));
        }
        // Optical path length in metres to picoseconds.
        defaults.dt_ps = Some(width_opl / C * 1e12);
        defaults.t0_ps = Some(start_opl / C * 1e12);
        // Each path lands in the one bin of its length: a delta pulse.
        defaults.pulse = Some(PulseShape::Delta);
        defaults.sigma_ps = Some(0.0);
    }
    let rfilters = obj.children_tagged("rfilter");
    if rfilters.len() > 1 {
        return Err(ctx.refuse(&obj, obj.line, "more than one <rfilter>"));
    }
    let filter = match rfilters.into_iter().next() {
        None => PixelFilter::Gaussian { stddev_px: 0.5 },
        Some(f) => rfilter(ctx, f)?,
    };
    if transient && !filter.is_box() {
        // mitransient's transient image block takes only the box filter.
        return Err(ctx.refuse(&obj, obj.line, "a transient_hdr_film needs <rfilter type=\"box\"/> (mitransient supports no other; Mitsuba's default is gaussian)"));
    }
    obj.finish(ctx)?;
    Ok((filter, transient))
}

fn rfilter(ctx: &Ctx, mut obj: Obj) -> Result<PixelFilter, SceneFileError> {
    let f = match obj.plugin.as_str() {
        "box" => PixelFilter::Box {},
        "tent" => PixelFilter::Tent { radius_px: obj.float(ctx, "radius")?.unwrap_or(1.0) },
        "gaussian" => PixelFilter::Gaussian { stddev_px: obj.float(ctx, "stddev")?.unwrap_or(0.5) },
        other => {
            return Err(ctx.refuse(
                &obj,
                obj.line,
                format!("the rfilter plugin {other:?} is not supported (box, tent, gaussian)"),
            ));
        }
    };
    f.check().map_err(|reason| ctx.refuse(&obj, obj.line, reason))?;
    obj.finish(ctx)?;
    Ok(f)
}

pub(super) fn integrator(
    ctx: &Ctx,
    mut obj: Obj,
    defaults: &mut SettingsFromFile,
    warnings: &mut Vec<String>,
) -> Result<(), SceneFileError> {
    let transient = match obj.plugin.as_str() {
        "path" => false,
        "transient_path" => true,
        other => {
            return Err(ctx.refuse(
                &obj,
                obj.line,
                format!("the integrator plugin {other:?} is not supported (path, transient_path)"),
            ));
        }
    };
    let max_depth = obj.integer(ctx, "max_depth")?.unwrap_or(-1);
    defaults.max_depth = Some(match max_depth {
        -1 => {
            warnings.push(format!(
                "{}:{}: <integer name=\"max_depth\" value=\"-1\"> (unbounded, Mitsuba's default) renders as {MAX_DEPTH} segments: \
                 Russian roulette (continuation probability ≤ 0.95) ends a path before that with probability above 1 − 1e-20",
                ctx.file, obj.line
            ));
            MAX_DEPTH
        }
        d if d >= 1 && d <= MAX_DEPTH as i64 => d as u32,
        d => return Err(ctx.refuse(&obj, obj.line, format!("max_depth must be -1 or in 1..={MAX_DEPTH}, got {d}"))),
    });
    let rr_depth = obj.integer(ctx, "rr_depth")?.unwrap_or(5);
    if !(1..=MAX_DEPTH as i64).contains(&rr_depth) {
        return Err(ctx.refuse(&obj, obj.line, format!("rr_depth must be in 1..={MAX_DEPTH}, got {rr_depth}")));
    }
    defaults.russian_roulette_after = Some(rr_depth as u32 - 1);
    if obj.boolean(ctx, "hide_emitters")? == Some(true) {
        return Err(ctx.refuse(&obj, obj.line, "hide_emitters true is not supported"));
    }
    if transient {
        if obj.boolean(ctx, "camera_unwarp")? == Some(true) {
            return Err(ctx.refuse(&obj, obj.line, "camera_unwarp true is not supported"));
        }
        let temporal = obj.text(ctx, "temporal_filter")?.unwrap_or_default();
        if !(temporal.is_empty() || temporal == "box") {
            return Err(ctx.refuse(&obj, obj.line, format!("temporal_filter {temporal:?} is not supported (box)")));
        }
        // Read by mitransient whatever the filter; used only by a Gaussian one.
        let _ = obj.float(ctx, "gaussian_stddev")?;
    }
    obj.finish(ctx)
}
