//! Tone-mapped sRGB PNG images of linear RGB planes.

use super::tonemap::tone_map;
use super::{FinalizeError, output_error};
use crate::store::write_output;
use std::io::Cursor;
use std::path::Path;

/// Writes the tone-mapped PNG of a row-major linear RGB plane, whole or not at all.
pub fn write_png(path: &Path, w: usize, h: usize, plane: &[f64], exposure: f64) -> Result<(), FinalizeError> {
    write_rgb_png(path, w, h, &tone_mapped(plane, exposure, |v| v as f32))
}

/// Writes `w × h` sRGB bytes (row-major RGB) as a PNG, whole or not at all.
pub fn write_rgb_png(path: &Path, w: usize, h: usize, pixels: &[u8]) -> Result<(), FinalizeError> {
    let bytes = encode_rgb_png(w, h, pixels).map_err(|e| output_error(path, e))?;
    write_output(path, &bytes)?;
    Ok(())
}

/// A tone-mapped sRGB PNG of a row-major linear RGB plane.
pub fn encode_png(w: usize, h: usize, plane: &[f64], exposure: f64) -> Result<Vec<u8>, image::ImageError> {
    encode_rgb_png(w, h, &tone_mapped(plane, exposure, |v| v as f32))
}

/// The sRGB bytes of a row-major linear RGB plane, each value first
/// narrowed by `narrow` (to f32, or through the f16 a half-float EXR stores).
pub fn tone_mapped(plane: &[f64], exposure: f64, narrow: impl Fn(f64) -> f32) -> Vec<u8> {
    let mut pixels = Vec::with_capacity(plane.len());
    for px in plane.chunks_exact(3) {
        pixels.extend_from_slice(&tone_map([narrow(px[0]), narrow(px[1]), narrow(px[2])], exposure));
    }
    pixels
}

fn encode_rgb_png(w: usize, h: usize, pixels: &[u8]) -> Result<Vec<u8>, image::ImageError> {
    let mut bytes = Cursor::new(Vec::new());
    image::ImageBuffer::<image::Rgb<u8>, &[u8]>::from_raw(w as u32, h as u32, pixels)
        .expect("buffer matches size")
        .write_to(&mut bytes, image::ImageFormat::Png)?;
    Ok(bytes.into_inner())
}
