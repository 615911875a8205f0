//! The pixels that see an emitter directly (or in a perfect mirror): what the movie's automatic exposure leaves out.
//!
//! A light seen by the camera is orders of magnitude brighter than anything
//! it lights, in a handful of pixels; an exposure statistic over every voxel
//! is then set by those pixels and the rest of the movie is black. The mask
//! is geometry only (the scene and camera), so it is the same for every
//! time bin and costs a few rays per pixel.

use crate::ray::Ray;
use crate::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;

/// Rays per pixel along each axis, spread evenly over the pixel filter's footprint.
pub const MASK_RAYS_PER_AXIS: u32 = 3;
/// Perfect-mirror bounces followed before giving up on a ray.
pub const MASK_MIRROR_BOUNCES: u32 = 4;

/// Which pixels of a `width × height` image see an emitter, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmitterMask {
    pub width: u32,
    pub height: u32,
    masked: Vec<bool>,
}

impl EmitterMask {
    /// Whether pixel `(x, y)` sees an emitter.
    pub fn is_masked(&self, x: u32, y: u32) -> bool {
        self.masked[(y * self.width + x) as usize]
    }

    /// Per pixel, row-major: true where the pixel sees an emitter.
    pub fn pixels(&self) -> &[bool] {
        &self.masked
    }

    /// How many pixels see an emitter.
    pub fn count(&self) -> usize {
        self.masked.iter().filter(|&&m| m).count()
    }
}

/// The mask of `scene` seen at `width × height`: a pixel is masked when any
/// of its [`MASK_RAYS_PER_AXIS`]² rays, spread over the pixel filter's
/// support (the pixel itself for the box filter, its neighbours too for a
/// wider one, which carry the emitter's radiance as well), hits an emitter
/// directly or after up to [`MASK_MIRROR_BOUNCES`] fuzz-free metal bounces.
/// Glass is not followed (it splits a ray, and lights what it refracts).
pub fn emitter_mask(scene: &Scene, width: u32, height: u32) -> EmitterMask {
    let camera = scene.camera(width as f64 / height as f64);
    let radius_px = scene.pixel_filter().radius_px().max(0.5);
    let n = MASK_RAYS_PER_AXIS;
    // Rows on all cores: 1920 × 1080 is 19 M rays.
    let masked: Vec<bool> = (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            let camera = &camera;
            (0..width).map(move |x| {
                (0..n * n).any(|k| {
                    // Offsets from the pixel centre in (−radius, radius), cell centres.
                    let offset = |i: u32| (2.0 * (i as f64 + 0.5) / n as f64 - 1.0) * radius_px;
                    let s = (x as f64 + 0.5 + offset(k % n)) / width as f64;
                    let t = (y as f64 + 0.5 + offset(k / n)) / height as f64;
                    sees_emitter(scene, camera.ray(s, t))
                })
            })
        })
        .collect();
    EmitterMask { width, height, masked }
}

fn sees_emitter(scene: &Scene, mut ray: Ray) -> bool {
    use crate::material::{Material, Sides};
    for _ in 0..=MASK_MIRROR_BOUNCES {
        let Some(hit) = scene.intersect(&ray, f64::INFINITY) else { return false };
        match scene.objects()[hit.object as usize].material {
            // Emitters emit from their front only (as the integrator counts them).
            Material::Emitter { .. } => return hit.hit.normal.dot(ray.dir) < 0.0,
            Material::Metal { fuzz: 0.0, sides, .. } => {
                let n = hit.hit.normal;
                if sides == Sides::Front && ray.dir.dot(hit.hit.shading_normal) > 0.0 {
                    return false; // the back of a one-sided mirror is black
                }
                let dir: DVec3 = ray.dir - 2.0 * ray.dir.dot(n) * n;
                ray = Ray::spawn(hit.hit.point, n, dir);
            }
            _ => return false,
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// The gilded room's ceiling light is in view: some pixels, not most.
    #[test]
    fn gilded_room_masks_its_light_only() {
        let mask = emitter_mask(&Scene::gilded_room(), 32, 24);
        let n = mask.count();
        assert!(n > 0 && n < 32 * 24 / 4, "{n} of {} pixels masked", 32 * 24);
    }
}
