//! The tone-mapped movie frames (`frames/frame_NNNN.png`), one global exposure for all of them, and the in-process movie fed from them.

use super::exr_bins::ExrPrecision;
use super::png::{tone_mapped, write_rgb_png};
use super::video::MovieThread;
use super::{FinalReport, FinalizeError, Frame, OutputWriter, Shard};
use rayon::prelude::*;

/// Tone-maps each bin of each shard in memory (the exposure is known before
/// the first shard) into its PNG and, in bin order, into the movie. Values
/// are narrowed to what the bin's EXR stores first, so a frame is what
/// tone-mapping the EXR file would give.
#[derive(Debug)]
pub struct Frames {
    precision: ExrPrecision,
    movie: Option<MovieThread>,
}

impl Frames {
    pub fn new(precision: ExrPrecision, movie: Option<MovieThread>) -> Frames {
        Frames { precision, movie }
    }
}

impl OutputWriter for Frames {
    fn shard(&mut self, frame: &Frame, shard: &Shard<'_>) -> Result<(), FinalizeError> {
        let frames_dir = frame.out.join("frames");
        let keep = self.movie.is_some();
        // With a movie, the shard's sRGB frames (an eighth of the shard's
        // f64 planes) go to the encoder's queue, which holds a shard's.
        let frames: Vec<Option<Vec<u8>>> = shard
            .planes
            .par_chunks(frame.plane_len())
            .enumerate()
            .map(|(b, plane)| {
                let rgb = tone_mapped(plane, shard.exposure, |v| self.precision.stored(v));
                let bin = shard.first_bin + b as u32;
                let path = frames_dir.join(format!("{}.png", frame.bin_name("frame_", bin)));
                write_rgb_png(&path, frame.width, frame.height, &rgb)?;
                Ok(keep.then_some(rgb))
            })
            .collect::<Result<_, FinalizeError>>()?;
        if let Some(movie) = &mut self.movie {
            for rgb in frames.into_iter().flatten() {
                movie.push(rgb)?;
            }
        }
        Ok(())
    }

    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError> {
        match self.movie.take() {
            Some(movie) => movie.finish(frame.bins, report),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::finalize::exr_bins::{read_exr, write_exr};

    /// A 32 × 16 plane of radiances over 12 decades, a fifth of them black.
    fn plane() -> Vec<f64> {
        crate::finalize::test_planes::radiances(32 * 16 * 3, 0.2, 0x9E37_79B9_7F4A_7C15)
    }

    /// The frames are tone-mapped from memory; they must be, byte for byte,
    /// the frames tone-mapped from the EXR files (what this writer did
    /// before, and what a user re-tone-mapping the files gets).
    #[test]
    fn frames_from_memory_equal_frames_from_the_exr_files() {
        let dir = std::env::temp_dir().join(format!("lux-frames-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let plane = plane();
        // An exposure that puts the middle decades mid-grey, so rounding shows.
        let exposure = 3.7e1;
        for precision in [ExrPrecision::Float, ExrPrecision::Half] {
            let path = dir.join(format!("{precision:?}.exr"));
            write_exr(&path, 32, 16, &plane, precision).expect("write");
            let from_file = tone_mapped(&read_exr(&path).expect("read"), exposure, |v| v as f32);
            let from_memory = tone_mapped(&plane, exposure, |v| precision.stored(v));
            assert_eq!(from_memory, from_file, "{precision:?}");
            if precision == ExrPrecision::Half {
                // The test can fail: the f64 values themselves are not what the half file holds.
                assert_ne!(tone_mapped(&plane, exposure, |v| v as f32), from_file, "f16 rounding invisible");
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
