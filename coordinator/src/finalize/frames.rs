//! The tone-mapped movie frames (`frames/frame_NNNN.png`), one global exposure for all of them.

use super::exr_bins::{bin_path, read_exr};
use super::png::write_png;
use super::{FinalReport, FinalizeError, Frame, OutputWriter};
use rayon::prelude::*;

/// Tone-maps every bin once the exposure is known, reading the bins back
/// from the EXR files one at a time (so memory stays at a frame per thread).
#[derive(Debug)]
pub struct Frames;

impl OutputWriter for Frames {
    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError> {
        let frames_dir = frame.out.join("frames");
        (0..frame.bins).into_par_iter().try_for_each(|bin| {
            let plane = read_exr(&bin_path(frame, bin))?;
            let path = frames_dir.join(format!("{}.png", frame.bin_name("frame_", bin)));
            write_png(&path, frame.width, frame.height, &plane, report.exposure)
        })
    }
}
