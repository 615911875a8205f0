//! The steady-state image (`steady.exr`, `steady.png`): the sum of the volume over its bins.

use super::exr_bins::{ExrPrecision, write_exr};
use super::png::write_png;
use super::tonemap::{LuminanceHistogram, luminance, steady_exposure};
use super::{FinalReport, FinalizeError, Frame, OutputWriter, Shard};

/// Sums every bin into one plane; written with its own exposure.
#[derive(Debug)]
pub struct SteadyImage {
    sum: Vec<f64>,
}

impl SteadyImage {
    pub fn new(frame: &Frame) -> SteadyImage {
        SteadyImage { sum: vec![0.0; frame.plane_len()] }
    }
}

impl OutputWriter for SteadyImage {
    fn shard(&mut self, frame: &Frame, shard: &Shard<'_>) -> Result<(), FinalizeError> {
        for plane in shard.planes.chunks_exact(frame.plane_len()) {
            for (s, v) in self.sum.iter_mut().zip(plane) {
                *s += v;
            }
        }
        Ok(())
    }

    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError> {
        let mut hist = LuminanceHistogram::default();
        for px in self.sum.chunks_exact(3) {
            hist.add(luminance([px[0] as f32, px[1] as f32, px[2] as f32]));
        }
        report.steady_exposure = steady_exposure(&hist);
        let (w, h) = (frame.width, frame.height);
        write_exr(&frame.out.join("steady.exr"), w, h, &self.sum, ExrPrecision::Float)?;
        write_png(&frame.out.join("steady.png"), w, h, &self.sum, report.steady_exposure)
    }
}
