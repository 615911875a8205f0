//! Tone-mapped sRGB PNG images of linear RGB planes.

use super::tonemap::tone_map;
use super::{FinalizeError, output_error};
use crate::store::replace_file;
use std::io::Cursor;
use std::path::Path;

/// Writes the tone-mapped PNG of a row-major linear RGB plane, atomically.
pub fn write_png(path: &Path, w: usize, h: usize, plane: &[f64], exposure: f64) -> Result<(), FinalizeError> {
    let bytes = encode_png(w, h, plane, exposure).map_err(|e| output_error(path, e))?;
    replace_file(path, &bytes)?;
    Ok(())
}

/// A tone-mapped sRGB PNG of a row-major linear RGB plane.
pub fn encode_png(w: usize, h: usize, plane: &[f64], exposure: f64) -> Result<Vec<u8>, image::ImageError> {
    let mut pixels = Vec::with_capacity(w * h * 3);
    for px in plane.chunks_exact(3) {
        pixels.extend_from_slice(&tone_map([px[0] as f32, px[1] as f32, px[2] as f32], exposure));
    }
    let mut bytes = Cursor::new(Vec::new());
    image::RgbImage::from_raw(w as u32, h as u32, pixels)
        .expect("buffer matches size")
        .write_to(&mut bytes, image::ImageFormat::Png)?;
    Ok(bytes.into_inner())
}
