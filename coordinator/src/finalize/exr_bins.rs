//! The per-bin linear EXR files (`exr/bin_NNNN.exr`).

use super::{FinalReport, FinalizeError, Frame, OutputWriter, Shard};
use crate::store::write_output;
use exr::prelude::f16;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::result::Result;

/// Storage precision of the per-bin EXR files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrPrecision {
    Float,
    /// Half floats: half the disk, 11 bits of mantissa.
    Half,
}

impl ExrPrecision {
    /// Bytes of one stored value.
    pub(super) fn value_bytes(self) -> usize {
        match self {
            ExrPrecision::Float => 4,
            ExrPrecision::Half => 2,
        }
    }

    /// The value's OpenEXR pixel type in a channel list (1 HALF, 2 FLOAT).
    pub(super) fn pixel_type(self) -> i32 {
        match self {
            ExrPrecision::Half => 1,
            ExrPrecision::Float => 2,
        }
    }

    /// `v` as its EXR file stores it, widened to f32: what a reader of the
    /// file sees, so the frames tone-mapped from memory equal frames
    /// tone-mapped from the files.
    pub fn stored(self, v: f64) -> f32 {
        match self {
            ExrPrecision::Float => v as f32,
            ExrPrecision::Half => f16::from_f64(v).to_f32(),
        }
    }
}

/// Writes each bin of each shard as `exr/bin_NNNN.exr`, bins in parallel.
#[derive(Debug)]
pub struct ExrBins {
    precision: ExrPrecision,
}

impl ExrBins {
    pub fn new(precision: ExrPrecision) -> ExrBins {
        ExrBins { precision }
    }
}

/// Where bin `bin`'s EXR goes.
pub fn bin_path(frame: &Frame, bin: u32) -> PathBuf {
    frame.out.join("exr").join(format!("{}.exr", frame.bin_name("bin_", bin)))
}

impl OutputWriter for ExrBins {
    fn shard(&mut self, frame: &Frame, shard: &Shard<'_>) -> Result<(), FinalizeError> {
        shard.planes.par_chunks(frame.plane_len()).enumerate().try_for_each(|(b, plane)| {
            write_exr(&bin_path(frame, shard.first_bin + b as u32), frame.width, frame.height, plane, self.precision)
        })
    }

    fn finish(&mut self, _frame: &Frame, _report: &mut FinalReport) -> Result<(), FinalizeError> {
        Ok(())
    }
}

/// Linear RGB EXR of a row-major f64 RGB plane, written whole or not at all
/// (made durable with the other outputs, before `render.json`). RLE, not
/// ZIP: on this project's volumes (mostly black bins, noisy lit ones) it
/// was 4 % larger and 3-4 times cheaper to write (README, "Speed").
pub fn write_exr(path: &Path, w: usize, h: usize, plane: &[f64], precision: ExrPrecision) -> Result<(), FinalizeError> {
    write_output(path, &super::exr_file::rgb_file(w, h, plane, precision))?;
    Ok(())
}

/// Reads an RGB EXR back as a row-major f64 RGB plane (the tests compare
/// the frames with what the files hold).
#[cfg(test)]
pub fn read_exr(path: &Path) -> Result<Vec<f64>, FinalizeError> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |size, _| (size.width(), vec![0.0f64; size.area() * 3]),
            |(width, plane): &mut (usize, Vec<f64>), Vec2(x, y), (r, g, b): (f32, f32, f32)| {
                let i = (y * *width + x) * 3;
                plane[i] = r as f64;
                plane[i + 1] = g as f64;
                plane[i + 2] = b as f64;
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| super::output_error(path, e))?;
    Ok(image.layer_data.channel_data.pixels.1)
}
