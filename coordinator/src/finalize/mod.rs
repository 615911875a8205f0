//! Finalisation: from a complete job's accumulators to the movie, one full-frame shard at a time.
//!
//! The driver loads one full-frame shard of the volume at a time (the store
//! sized shards to a memory budget) and measures each bin (energy, luminance
//! histogram; `measure`); from all of them it knows the movie's one global
//! exposure. Then it hands each shard to every [`OutputWriter`] in turn, and
//! lets each writer finish. A volume of one shard is read once and kept
//! between the two; a larger one is read twice, unless `lux render` measured
//! each tile as it merged it. A volume `lux render` kept in memory is
//! measured from its tiles and handed to the writers a few bins at a time
//! (`volume.rs`). A new output format is one new writer in its own file.

mod exr_bins;
mod exr_file;
mod frames;
mod h264;
pub mod live;
mod measure;
mod png;
mod preview;
mod record;
mod steady;
#[cfg(test)]
mod test_planes;
mod tone_table;
pub mod tonemap;
mod video;
mod volume;

pub use exr_bins::ExrPrecision;
pub use measure::VolumeMeasure;
pub use png::encode_png;
pub use preview::preview_png;
pub use record::write_render_record;
pub use video::{MovieEncoder, find_ffmpeg};
pub use volume::MergedVolume;

use crate::store::{Accumulator, JobStore, StoreError, sync_outputs};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use tonemap::{ExposureRule, movie_exposure};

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
    /// How many times the volume was read from the store: 0 (it was in
    /// memory), 1, or 2 (a measuring pass first, for a volume of several
    /// shards not measured while it was traced).
    pub store_reads: u32,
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
    /// The movie's exposure (what multiplies radiance in the frames),
    /// measured over every shard before the first is written.
    pub exposure: f64,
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
    finalize_from(store, KeptWhileTracing::default(), out, precision, movie)
}

/// What `lux render` kept of the volume while it traced, so finalisation
/// need not read it from the store (both `None` for a cluster's job).
#[derive(Debug, Default)]
pub struct KeptWhileTracing {
    /// The whole volume, when it fitted in memory ([`MergedVolume`]).
    pub volume: Option<MergedVolume>,
    /// The volume's measurement, taken tile by tile as each was merged
    /// ([`VolumeMeasure::while_tracing`]).
    pub measure: Option<VolumeMeasure>,
}

/// [`finalize`], taking the volume from `kept.volume` instead of the store
/// when it holds all of it, and the exposure's measurement from
/// `kept.measure` when it covers every tile.
pub fn finalize_from(
    store: &JobStore,
    kept: KeptWhileTracing,
    out: &Path,
    precision: ExrPrecision,
    movie: MovieEncoder,
) -> Result<FinalReport, FinalizeError> {
    // A volume in memory that holds every unit is complete; `lux render`
    // writes it to the store only if the store outlives the render.
    let KeptWhileTracing { volume, measure: measured_while_tracing } = kept;
    let in_memory = volume.and_then(|v| v.into_complete(store));
    let (done, total) = store.progress();
    if in_memory.is_none() && done != total {
        return Err(FinalizeError::Incomplete { id: store.job.id.clone(), done, total });
    }
    let dropped_contributions = match &in_memory {
        Some(volume) => volume.dropped_contributions,
        None => store.dropped()?,
    };
    let settings = &store.job.settings;
    let frame = Frame {
        width: settings.width() as usize,
        height: settings.height() as usize,
        bins: settings.bins().count(),
        out: out.to_path_buf(),
    };
    // The movie is encoded from the frames as they are made (no PNG read
    // back), on its own thread, queueing up to a shard's frames.
    let largest_shard = (0..store.shard_count()).map(|s| store.shard_range(s).1 as usize).max().unwrap_or(1);
    let stream = match movie {
        MovieEncoder::H264 => Some(video::MovieThread::start(&frame, largest_shard)?),
        MovieEncoder::Ffmpeg | MovieEncoder::None => None,
    };
    // The frames first: the encoder then runs while the others are written.
    let mut writers: Vec<Box<dyn OutputWriter>> = vec![
        Box::new(frames::Frames::new(precision, stream)),
        Box::new(exr_bins::ExrBins::new(precision)),
        Box::new(steady::SteadyImage::new(&frame)),
        Box::new(video::Video { encoder: movie }),
    ];
    let started = std::time::Instant::now();
    let shards = store.shard_count();
    // The exposure needs every bin before the first frame: a measuring pass,
    // keeping the shard when there is only one, unless the render measured
    // every tile already or holds the volume in memory. A larger volume is
    // read from the store again rather than held whole (memory stays at one
    // shard), so its frames come from the same values as a one-shard
    // volume's.
    let mut kept = None;
    let from_memory = in_memory.is_some();
    let measured_while_tracing = measured_while_tracing.filter(|m| m.is_complete_for(store));
    let measured_before = measured_while_tracing.is_some();
    let store_reads = match (from_memory, measured_before || shards == 1) {
        (true, _) => 0,
        (false, true) => 1,
        (false, false) => 2,
    };
    let measure = match measured_while_tracing {
        Some(measure) => measure,
        None => {
            let mut measure = VolumeMeasure::empty(store);
            if let Some(volume) = &in_memory {
                measure.add_tile_sums(&volume.tiles, volume.inv_spp);
            }
            for shard in (0..shards).filter(|_| !from_memory) {
                let (first, count) = store.shard_range(shard);
                let planes = load_shard(store, &frame, shard, count as usize)?;
                measure.add_planes(first, &planes, frame.width);
                if shards == 1 {
                    kept = Some(planes);
                }
            }
            measure.set_complete();
            measure
        }
    };
    let measured = measure.finish();
    let (energy, mask) = (measured.energy, measured.mask);
    let exposure = movie_exposure(&measured.unmasked, &measured.all, settings.spec().exposure_stops);
    let measure_seconds = started.elapsed().as_secs_f64();
    // Where finalisation's time goes (LUX_LOG=lux_coordinator=debug), per
    // writer in the order of `writers`.
    let mut seconds = vec![0.0; writers.len()];
    // Of a volume in memory: taking its planes from the tiles.
    let mut planes_seconds = 0.0;
    let mut write_shard = |first_bin: u32, planes: &[f64]| -> Result<(), FinalizeError> {
        let shard = Shard { first_bin, planes, exposure: exposure.exposure };
        for (writer, seconds) in writers.iter_mut().zip(&mut seconds) {
            let started = std::time::Instant::now();
            writer.shard(&frame, &shard)?;
            *seconds += started.elapsed().as_secs_f64();
        }
        Ok(())
    };
    match &in_memory {
        // A few bins at a time from the tiles, into one buffer: no second
        // volume-sized allocation.
        Some(volume) => {
            let piece = memory_piece_bins(&frame);
            let mut planes = Vec::new();
            for first in (0..frame.bins as usize).step_by(piece) {
                let count = piece.min(frame.bins as usize - first);
                let started = std::time::Instant::now();
                volume.planes_into(first, count, &mut planes);
                planes_seconds += started.elapsed().as_secs_f64();
                write_shard(first as u32, &planes)?;
            }
        }
        None => {
            for shard in 0..shards {
                let (first, count) = store.shard_range(shard);
                let planes = match kept.take() {
                    Some(planes) => planes,
                    None => load_shard(store, &frame, shard, count as usize)?,
                };
                write_shard(first, &planes)?;
            }
        }
    }
    drop(in_memory);
    let mut report = FinalReport {
        exposure: exposure.exposure,
        auto_exposure: exposure.auto,
        exposure_rule: exposure.rule,
        exposure_stops: exposure.stops,
        emitter_pixels: mask.count(),
        steady_exposure: 0.0,
        energy_curve: energy,
        frames: frame.bins as usize,
        store_reads,
        dropped_contributions,
        video: None,
        movie_error: None,
        video_command: String::new(),
    };
    // The frames and bins are written: their disk writes start now, while
    // the movie's last frames are encoded, so the sync before render.json
    // (which still makes every output durable) finds less to write.
    std::thread::scope(|scope| -> Result<(), FinalizeError> {
        let early_sync = scope.spawn(|| sync_outputs(&frame.out));
        for (writer, seconds) in writers.iter_mut().zip(&mut seconds) {
            let started = std::time::Instant::now();
            writer.finish(&frame, &mut report)?;
            *seconds += started.elapsed().as_secs_f64();
        }
        if let Ok(Err(e)) = early_sync.join() {
            tracing::debug!(error = %e, "the early sync of the outputs failed; the one before render.json reports it");
        }
        Ok(())
    })?;
    tracing::debug!(
        job = %store.job.id,
        shards,
        from_memory,
        store_reads,
        measure_seconds,
        planes_seconds,
        frames_and_movie_seconds = seconds[0],
        exr_seconds = seconds[1],
        steady_seconds = seconds[2],
        ffmpeg_seconds = seconds[3],
        "finalisation's parts"
    );
    Ok(report)
}

/// How many bins of a volume in memory finalisation takes at a time: about
/// 8 MiB of planes, but at least 4 per core (8 on 2 cores), so the writers
/// (a bin per task) have work for every core. Larger pieces were slower at
/// 640 × 480 (README, "The volume kept as its tiles").
fn memory_piece_bins(frame: &Frame) -> usize {
    let plane_bytes = frame.plane_len() * std::mem::size_of::<f64>();
    let at_least = 4 * rayon::current_num_threads().max(2);
    ((8 << 20) / plane_bytes.max(1)).max(at_least).min(frame.bins.max(1) as usize)
}

/// Shard `shard` (`count` bins) of the whole frame, divided by the samples per pixel.
fn load_shard(store: &JobStore, frame: &Frame, shard: usize, count: usize) -> Result<Vec<f64>, FinalizeError> {
    let w = frame.width;
    let inv_spp = 1.0 / store.job.settings.spp() as f64;
    // planes[bin][y][x][c]
    let mut planes = vec![0.0f64; count * frame.plane_len()];
    let tiles = store.job.tile_count() as usize;
    // A few tiles at a time on all cores: each read (the accumulator file,
    // and this shard's parts of the tile's kept uploads) on its own, then scattered bin by bin (each bin's plane is one task's),
    // so memory stays at the shard and a few tiles.
    let batch = 2 * rayon::current_num_threads().max(1);
    for start in (0..tiles).step_by(batch) {
        let accs: Vec<Option<Accumulator>> = (start..(start + batch).min(tiles))
            .into_par_iter()
            .map(|tile| store.read_accumulator(shard, tile))
            .collect::<Result<_, StoreError>>()?;
        planes.par_chunks_mut(frame.plane_len()).enumerate().for_each(|(b, plane)| {
            for acc in accs.iter().flatten() {
                let t = acc.header.tile;
                for ty in 0..t.height as usize {
                    let row = &mut plane[((t.y0 as usize + ty) * w + t.x0 as usize) * 3..][..t.width as usize * 3];
                    for (tx, dst) in row.chunks_exact_mut(3).enumerate() {
                        let src = &acc.sums[((ty * t.width as usize + tx) * count + b) * 3..][..3];
                        for c in 0..3 {
                            dst[c] = src[c] * inv_spp;
                        }
                    }
                }
            }
        });
    }
    Ok(planes)
}
