//! Finalisation: from a complete job's accumulators to the movie, shard by shard.
//!
//! Pass 1 loads one full-frame shard at a time (the store sized shards to a
//! memory budget), writes each bin's linear EXR, and feeds the running steady
//! image, the energy curve and the luminance histogram. Pass 2 tone-maps the
//! frames with the one global exposure, reading the bins back one at a time.

use crate::store::{JobStore, StoreError, atomic_write, replace_file};
use crate::tonemap::{LuminanceHistogram, exposure, luminance, steady_exposure, tone_map};
use exr::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::result::Result;

#[derive(Debug, thiserror::Error)]
pub enum FinalizeError {
    #[error("job {id} is not complete ({done} of {total} units merged)")]
    Incomplete { id: String, done: usize, total: usize },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{path}: {reason}")]
    Output { path: PathBuf, reason: String },
}

/// Storage precision of the per-bin EXR files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrPrecision {
    Float,
    /// Half floats: half the disk, 11 bits of mantissa.
    Half,
}

#[derive(Debug, Clone, Serialize)]
pub struct FinalReport {
    pub exposure: f64,
    pub steady_exposure: f64,
    /// Sum over the frame of each bin's luminance (radiance, summed over pixels).
    pub energy_curve: Vec<f64>,
    pub frames: usize,
    pub dropped_contributions: u64,
    pub video: Option<PathBuf>,
    /// Set when no ffmpeg was found: the command that would make the video.
    pub video_command: String,
}

fn output_error(path: &Path, reason: impl ToString) -> FinalizeError {
    FinalizeError::Output { path: path.to_path_buf(), reason: reason.to_string() }
}

fn digits(n: u32) -> usize {
    n.saturating_sub(1).to_string().len().max(4)
}

/// Writes every output of a complete job under `out`.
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
    let (w, h) = (settings.width() as usize, settings.height() as usize);
    let bins = settings.bins().count();
    let inv_spp = 1.0 / settings.spp() as f64;
    let width = digits(bins);
    let exr_dir = out.join("exr");
    let frames_dir = out.join("frames");

    let mut steady = vec![0.0f64; w * h * 3];
    let mut energy = vec![0.0f64; bins as usize];
    let mut histogram = LuminanceHistogram::default();
    let tiles = store.job.tile_count() as usize;
    for shard in 0..store.shard_count() {
        let (first, count) = store.shard_range(shard);
        let k = count as usize;
        // frame[bin][y][x][c]: one shard of the volume, as radiance.
        let mut frame = vec![0.0f64; k * w * h * 3];
        for tile in 0..tiles {
            let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
            let t = acc.header.tile;
            for ty in 0..t.height as usize {
                for tx in 0..t.width as usize {
                    let src = &acc.sums[(ty * t.width as usize + tx) * k * 3..][..k * 3];
                    let (x, y) = (t.x0 as usize + tx, t.y0 as usize + ty);
                    for b in 0..k {
                        let dst = ((b * h + y) * w + x) * 3;
                        for c in 0..3 {
                            frame[dst + c] = src[b * 3 + c] * inv_spp;
                        }
                    }
                }
            }
        }
        let results: Vec<Result<(f64, LuminanceHistogram), FinalizeError>> = frame
            .par_chunks(w * h * 3)
            .enumerate()
            .map(|(b, plane)| {
                let bin = first + b as u32;
                let path = exr_dir.join(format!("bin_{bin:0width$}.exr"));
                write_exr(&path, w, h, plane, precision)?;
                let mut hist = LuminanceHistogram::default();
                let mut e = 0.0;
                for px in plane.chunks_exact(3) {
                    let y = luminance([px[0] as f32, px[1] as f32, px[2] as f32]);
                    e += y;
                    hist.add(y);
                }
                Ok((e, hist))
            })
            .collect();
        for (b, r) in results.into_iter().enumerate() {
            let (e, hist) = r?;
            energy[first as usize + b] = e;
            histogram.merge(&hist);
        }
        for plane in frame.chunks_exact(w * h * 3) {
            for (s, v) in steady.iter_mut().zip(plane) {
                *s += v;
            }
        }
    }

    let exposure = exposure(&histogram);
    let mut steady_hist = LuminanceHistogram::default();
    for px in steady.chunks_exact(3) {
        steady_hist.add(luminance([px[0] as f32, px[1] as f32, px[2] as f32]));
    }
    let steady_exposure = steady_exposure(&steady_hist);
    write_exr(&out.join("steady.exr"), w, h, &steady, ExrPrecision::Float)?;
    write_png(&out.join("steady.png"), w, h, &steady, steady_exposure)?;

    (0..bins).into_par_iter().try_for_each(|bin| {
        let exr_path = exr_dir.join(format!("bin_{bin:0width$}.exr"));
        let plane = read_exr(&exr_path)?;
        write_png(&frames_dir.join(format!("frame_{bin:0width$}.png")), w, h, &plane, exposure)
    })?;

    let pattern = format!("frames/frame_%0{width}d.png");
    let video_command = format!(
        "ffmpeg -y -framerate 30 -i {pattern} -vf pad=ceil(iw/2)*2:ceil(ih/2)*2 -c:v libx264 -pix_fmt yuv420p -crf 18 video.mp4"
    );
    let video = if video { encode_video(out, &pattern)? } else { None };
    Ok(FinalReport {
        exposure,
        steady_exposure,
        energy_curve: energy,
        frames: bins as usize,
        dropped_contributions: store.dropped()?,
        video,
        video_command,
    })
}

/// Writes `render.json` (last, so its presence marks a finished job):
/// settings, scene, counts, dropped samples, exposure, energy curve and
/// whatever `extra` the caller adds (timings).
pub fn write_render_record(
    out: &Path,
    store: &JobStore,
    report: &FinalReport,
    extra: serde_json::Value,
) -> Result<(), FinalizeError> {
    let (_, units) = store.progress();
    let mut record = serde_json::json!({
        "job_id": store.job.id,
        "spec": store.job.spec,
        "shard_bins": store.shard_bins(),
        // The settings rendered (after an auto window): bin k covers
        // [t0 + k·dt, t0 + (k+1)·dt).
        "effective_settings": store.job.settings.spec(),
        "counts": {
            "units": units,
            "camera_paths": store.job.settings.width() as u64 * store.job.settings.height() as u64 * store.job.settings.spp(),
            "dropped_contributions": report.dropped_contributions,
        },
        "exposure": report.exposure,
        "steady_exposure": report.steady_exposure,
        "energy_curve": report.energy_curve,
        "video": report.video,
    });
    if let (Some(map), serde_json::Value::Object(more)) = (record.as_object_mut(), extra) {
        map.extend(more);
    }
    let text = serde_json::to_string_pretty(&record).map_err(|e| output_error(out, e))?;
    atomic_write(&out.join("render.json"), text.as_bytes())?;
    Ok(())
}

/// Linear RGB EXR of a row-major f64 RGB plane, written atomically.
fn write_exr(path: &Path, w: usize, h: usize, plane: &[f64], precision: ExrPrecision) -> Result<(), FinalizeError> {
    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let at = |x: usize, y: usize, c: usize| plane[(y * w + x) * 3 + c];
    let mut bytes = Cursor::new(Vec::new());
    let result = match precision {
        ExrPrecision::Float => Image::from_encoded_channels(
            (w, h),
            encoding,
            SpecificChannels::rgb(|Vec2(x, y)| (at(x, y, 0) as f32, at(x, y, 1) as f32, at(x, y, 2) as f32)),
        )
        .write()
        .to_buffered(&mut bytes),
        ExrPrecision::Half => Image::from_encoded_channels(
            (w, h),
            encoding,
            SpecificChannels::rgb(|Vec2(x, y)| {
                (f16::from_f64(at(x, y, 0)), f16::from_f64(at(x, y, 1)), f16::from_f64(at(x, y, 2)))
            }),
        )
        .write()
        .to_buffered(&mut bytes),
    };
    result.map_err(|e| output_error(path, e))?;
    replace_file(path, bytes.get_ref())?;
    Ok(())
}

/// Reads an RGB EXR back as a row-major f64 RGB plane.
fn read_exr(path: &Path) -> Result<Vec<f64>, FinalizeError> {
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
        .map_err(|e| output_error(path, e))?;
    Ok(image.layer_data.channel_data.pixels.1)
}

fn write_png(path: &Path, w: usize, h: usize, plane: &[f64], exposure: f64) -> Result<(), FinalizeError> {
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

/// The early preview: the steady image of whatever is merged so far, as a
/// PNG. Each (shard, tile) accumulator is divided by the samples it holds,
/// so a tile with fewer batches merged is noisier, not darker. `None` until
/// a unit is merged. Reads every accumulator: cheap for previews of small
/// jobs, a full pass over the store for big ones.
pub fn preview_png(store: &JobStore) -> Result<Option<Vec<u8>>, FinalizeError> {
    let settings = &store.job.settings;
    let (w, h) = (settings.width() as usize, settings.height() as usize);
    let units = store.units();
    let mut plane = vec![0.0f64; w * h * 3];
    let mut any = false;
    for tile in 0..store.job.tile_count() as usize {
        for shard in 0..store.shard_count() {
            let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
            let samples: u64 =
                acc.header.units.iter().filter_map(|&u| units.get(u as usize)).map(|u| u.samples.count).sum();
            if samples == 0 {
                continue;
            }
            any = true;
            let (t, k) = (acc.header.tile, acc.header.bin_count as usize);
            for (i, px) in acc.sums.chunks_exact(k * 3).enumerate() {
                let (x, y) = (t.x0 as usize + i % t.width as usize, t.y0 as usize + i / t.width as usize);
                for b in 0..k {
                    for c in 0..3 {
                        plane[(y * w + x) * 3 + c] += px[b * 3 + c] / samples as f64;
                    }
                }
            }
        }
    }
    if !any {
        return Ok(None);
    }
    let mut hist = LuminanceHistogram::default();
    for px in plane.chunks_exact(3) {
        hist.add(luminance([px[0] as f32, px[1] as f32, px[2] as f32]));
    }
    let png = encode_png(w, h, &plane, steady_exposure(&hist)).map_err(|e| output_error(store.dir(), e))?;
    Ok(Some(png))
}

/// `ffmpeg` on PATH, if any.
pub fn find_ffmpeg() -> Option<PathBuf> {
    std::env::var_os("PATH")?.to_str()?.split(':').map(|d| Path::new(d).join("ffmpeg")).find(|p| p.is_file())
}

fn encode_video(out: &Path, pattern: &str) -> Result<Option<PathBuf>, FinalizeError> {
    let Some(ffmpeg) = find_ffmpeg() else { return Ok(None) };
    let target = out.join("video.mp4");
    let status = std::process::Command::new(ffmpeg)
        .current_dir(out)
        .args(["-y", "-loglevel", "error", "-framerate", "30", "-i", pattern])
        // yuv420p needs even dimensions; pad odd ones by a pixel.
        .args([
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-crf",
            "18",
            "video.mp4",
        ])
        .status()
        .map_err(|e| output_error(&target, e))?;
    if !status.success() {
        return Err(output_error(&target, format!("ffmpeg exited with {status}")));
    }
    Ok(Some(target))
}
