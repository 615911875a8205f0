//! Finalisation: from a complete job's accumulators to the movie, one full-frame shard at a time.
//!
//! The driver loads one full-frame shard of the volume at a time (the store
//! sized shards to a memory budget), measures each bin (energy, luminance
//! histogram) and hands the shard to every [`OutputWriter`] in turn. After the
//! last shard it knows the movie's one global exposure and lets each writer
//! finish. A new output format is one new writer in its own file.

mod exr_bins;
mod frames;
pub mod live;
mod png;
mod preview;
mod record;
mod steady;
pub mod tonemap;
mod video;

pub use exr_bins::ExrPrecision;
pub use png::encode_png;
pub use preview::preview_png;
pub use record::write_render_record;
pub use video::find_ffmpeg;

use crate::store::{JobStore, StoreError};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use tonemap::{LuminanceHistogram, exposure, luminance};

#[derive(Debug, thiserror::Error)]
pub enum FinalizeError {
    #[error("job {id} is not complete ({done} of {total} units merged)")]
    Incomplete { id: String, done: usize, total: usize },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: {reason}")]
    Output { path: PathBuf, reason: String },
}

fn output_error(path: &Path, reason: impl ToString) -> FinalizeError {
    FinalizeError::Output { path: path.to_path_buf(), reason: reason.to_string() }
}

/// What finalisation measured and wrote.
#[derive(Debug, Clone, Serialize)]
pub struct FinalReport {
    pub exposure: f64,
    pub steady_exposure: f64,
    /// Sum over the frame of each bin's luminance (radiance, summed over pixels).
    pub energy_curve: Vec<f64>,
    pub frames: usize,
    pub dropped_contributions: u64,
    pub video: Option<PathBuf>,
    /// The command that makes the video from the frames (printed when no ffmpeg was found).
    pub video_command: String,
}

/// The frame and naming every writer shares.
#[derive(Debug, Clone)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub bins: u32,
    /// Where the outputs go.
    pub out: PathBuf,
}

impl Frame {
    /// Digits in a bin's file name: at least 4, more for a longer movie.
    pub fn digits(&self) -> usize {
        self.bins.saturating_sub(1).to_string().len().max(4)
    }

    /// `bin_0042`-style name of bin `bin` (no extension).
    pub fn bin_name(&self, prefix: &str, bin: u32) -> String {
        format!("{prefix}{bin:0width$}", width = self.digits())
    }

    /// Floats in one bin's RGB plane.
    pub fn plane_len(&self) -> usize {
        self.width * self.height * 3
    }
}

/// Consecutive bins of the volume over the whole frame, as radiance:
/// `planes` holds bin `first_bin + b` at `b * plane_len`, each plane
/// row-major RGB.
#[derive(Debug)]
pub struct Shard<'a> {
    pub first_bin: u32,
    pub planes: &'a [f64],
}

/// One output format: fed every shard in bin order, then finished once the
/// movie's exposure is known.
pub trait OutputWriter {
    /// One shard of the volume.
    fn shard(&mut self, _frame: &Frame, _shard: &Shard<'_>) -> Result<(), FinalizeError> {
        Ok(())
    }
    /// After the last shard; may fill in its part of the report.
    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError>;
}

/// Writes every output of a complete job under `out`: the per-bin EXRs, the
/// steady image, the tone-mapped frames and (with `video` and ffmpeg) the video.
pub fn finalize(
    store: &JobStore,
    out: &Path,
    precision: ExrPrecision,
    video: bool,
) -> Result<FinalReport, FinalizeError> {
    let (done, total) = store.progress();
    if done != total {
        return Err(FinalizeError::Incomplete { id: store.job.id.clone(), done, total });
    }
    let settings = &store.job.settings;
    let frame = Frame {
        width: settings.width() as usize,
        height: settings.height() as usize,
        bins: settings.bins().count(),
        out: out.to_path_buf(),
    };
    // Frames read back the bins the EXR writer wrote, and the video reads the frames.
    let mut writers: Vec<Box<dyn OutputWriter>> = vec![
        Box::new(exr_bins::ExrBins::new(precision)),
        Box::new(steady::SteadyImage::new(&frame)),
        Box::new(frames::Frames),
        Box::new(video::Video { enabled: video }),
    ];
    let mut energy = vec![0.0f64; frame.bins as usize];
    let mut histogram = LuminanceHistogram::default();
    for shard in 0..store.shard_count() {
        let (first, count) = store.shard_range(shard);
        let planes = load_shard(store, &frame, shard, count as usize)?;
        let measured: Vec<(f64, LuminanceHistogram)> = planes.par_chunks(frame.plane_len()).map(measure).collect();
        for (b, (e, hist)) in measured.into_iter().enumerate() {
            energy[first as usize + b] = e;
            histogram.merge(&hist);
        }
        let shard = Shard { first_bin: first, planes: &planes };
        for writer in &mut writers {
            writer.shard(&frame, &shard)?;
        }
    }
    let mut report = FinalReport {
        exposure: exposure(&histogram),
        steady_exposure: 0.0,
        energy_curve: energy,
        frames: frame.bins as usize,
        dropped_contributions: store.dropped()?,
        video: None,
        video_command: String::new(),
    };
    for writer in &mut writers {
        writer.finish(&frame, &mut report)?;
    }
    Ok(report)
}

/// Shard `shard` (`count` bins) of the whole frame, divided by the samples per pixel.
fn load_shard(store: &JobStore, frame: &Frame, shard: usize, count: usize) -> Result<Vec<f64>, FinalizeError> {
    let (w, h) = (frame.width, frame.height);
    let inv_spp = 1.0 / store.job.settings.spp() as f64;
    // planes[bin][y][x][c]
    let mut planes = vec![0.0f64; count * frame.plane_len()];
    for tile in 0..store.job.tile_count() as usize {
        let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
        let t = acc.header.tile;
        for ty in 0..t.height as usize {
            for tx in 0..t.width as usize {
                let src = &acc.sums[(ty * t.width as usize + tx) * count * 3..][..count * 3];
                let (x, y) = (t.x0 as usize + tx, t.y0 as usize + ty);
                for b in 0..count {
                    let dst = ((b * h + y) * w + x) * 3;
                    for c in 0..3 {
                        planes[dst + c] = src[b * 3 + c] * inv_spp;
                    }
                }
            }
        }
    }
    Ok(planes)
}

/// A bin's energy (luminance summed over the frame) and luminance histogram.
fn measure(plane: &[f64]) -> (f64, LuminanceHistogram) {
    let mut hist = LuminanceHistogram::default();
    let mut energy = 0.0;
    for px in plane.chunks_exact(3) {
        let y = luminance([px[0] as f32, px[1] as f32, px[2] as f32]);
        energy += y;
        hist.add(y);
    }
    (energy, hist)
}
