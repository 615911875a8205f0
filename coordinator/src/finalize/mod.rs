//! Finalisation: from a complete job's accumulators to the movie, one full-frame shard at a time.
//!
//! The driver loads one full-frame shard of the volume at a time (the store
//! sized shards to a memory budget), measures each bin (energy, luminance
//! histogram) and hands the shard to every [`OutputWriter`] in turn. After the
//! last shard it knows the movie's one global exposure and lets each writer
//! finish. A new output format is one new writer in its own file.

mod exr_bins;
mod frames;
mod h264;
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
pub use video::{MovieEncoder, find_ffmpeg};

use crate::store::{JobStore, StoreError};
use lux_common::emitter_mask::{EmitterMask, emitter_mask};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use tonemap::{ExposureRule, LuminanceHistogram, luminance, movie_exposure};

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
    /// What multiplies radiance in the frames: `auto_exposure · 2^exposure_stops`.
    pub exposure: f64,
    /// The automatic exposure, from `exposure_rule`.
    pub auto_exposure: f64,
    pub exposure_rule: ExposureRule,
    pub exposure_stops: f64,
    /// Pixels left out of the automatic exposure: they see an emitter.
    pub emitter_pixels: usize,
    pub steady_exposure: f64,
    /// Sum over the frame of each bin's luminance (radiance, summed over pixels).
    pub energy_curve: Vec<f64>,
    pub frames: usize,
    pub dropped_contributions: u64,
    pub video: Option<PathBuf>,
    /// Why the in-process encoder made no movie (the frames stand).
    pub movie_error: Option<String>,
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
/// steady image, the tone-mapped frames and the movie (by `movie`).
pub fn finalize(
    store: &JobStore,
    out: &Path,
    precision: ExrPrecision,
    movie: MovieEncoder,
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
        Box::new(video::Video { encoder: movie }),
    ];
    let mut energy = vec![0.0f64; frame.bins as usize];
    let mask = emitter_mask(&store.job.scene, settings.width(), settings.height());
    let (mut unmasked, mut all) = (LuminanceHistogram::default(), LuminanceHistogram::default());
    for shard in 0..store.shard_count() {
        let (first, count) = store.shard_range(shard);
        let planes = load_shard(store, &frame, shard, count as usize)?;
        let measured: Vec<Measured> = planes.par_chunks(frame.plane_len()).map(|p| measure(p, &mask)).collect();
        for (b, m) in measured.into_iter().enumerate() {
            energy[first as usize + b] = m.energy;
            unmasked.merge(&m.unmasked);
            all.merge(&m.all);
        }
        let shard = Shard { first_bin: first, planes: &planes };
        for writer in &mut writers {
            writer.shard(&frame, &shard)?;
        }
    }
    let exposure = movie_exposure(&unmasked, &all, settings.spec().exposure_stops);
    let mut report = FinalReport {
        exposure: exposure.exposure,
        auto_exposure: exposure.auto,
        exposure_rule: exposure.rule,
        exposure_stops: exposure.stops,
        emitter_pixels: mask.count(),
        steady_exposure: 0.0,
        energy_curve: energy,
        frames: frame.bins as usize,
        dropped_contributions: store.dropped()?,
        video: None,
        movie_error: None,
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

/// One bin's energy and luminance histograms.
struct Measured {
    /// Luminance summed over the frame.
    energy: f64,
    /// Luminance of the pixels that see no emitter.
    unmasked: LuminanceHistogram,
    /// Luminance of every pixel.
    all: LuminanceHistogram,
}

fn measure(plane: &[f64], mask: &EmitterMask) -> Measured {
    let mut m = Measured { energy: 0.0, unmasked: LuminanceHistogram::default(), all: LuminanceHistogram::default() };
    for (px, &masked) in plane.chunks_exact(3).zip(mask.pixels()) {
        let y = luminance([px[0] as f32, px[1] as f32, px[2] as f32]);
        m.energy += y;
        m.all.add(y);
        if !masked {
            m.unmasked.add(y);
        }
    }
    m
}
