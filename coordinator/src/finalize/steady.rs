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

#[cfg(test)]
mod tests {
    use super::*;

    /// The steady image is each value's sum over the bins in bin order, bit
    /// for bit, across two shards (`scripts/load_volume.py` allows 1e-5;
    /// this pins the order).
    #[test]
    fn the_steady_sum_is_each_pixels_sum_in_bin_order() {
        let frame = Frame { width: 131, height: 47, bins: 7, out: std::env::temp_dir() };
        let n = frame.plane_len();
        // Values over twelve decades, so adding them in another order changes bits.
        let volume = crate::finalize::test_planes::radiances(n * 7, 0.0, 0x2545_f491_4f6c_dd1d);
        let mut steady = SteadyImage::new(&frame);
        for (first_bin, planes) in [(0, &volume[..4 * n]), (4, &volume[4 * n..])] {
            steady.shard(&frame, &Shard { first_bin, planes, exposure: 1.0 }).expect("sum");
        }
        let expected: Vec<u64> = (0..n).map(|i| (0..7).fold(0.0f64, |s, b| s + volume[b * n + i]).to_bits()).collect();
        let got: Vec<u64> = steady.sum.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, expected);
    }
}
