//! Live views of a job's partial volume for the dashboard: the energy curve, one exposure for every bin, and one bin's preview.
//!
//! None of them loads the volume: the energy curve is kept per tile and a
//! tile is re-read only when a unit lands in it; a bin's preview reads the
//! one time-bin shard that holds its bin, and the exposure (rarely
//! recomputed) the shard of the brightest bin.

use super::png::encode_png;
use super::tonemap::{LuminanceHistogram, cell_of, luminance, movie_exposure};
use super::{FinalizeError, output_error};
use crate::store::{Accumulator, AccumulatorHeader, JobStore};
use lux_common::emitter_mask::{EmitterMask, emitter_mask};
use std::sync::{Mutex, OnceLock};

/// Widest bin preview served, pixels: the browser loads one such image per
/// scrubber position, so a 1920-wide job is halved.
pub const MAX_PREVIEW_WIDTH: u32 = 1024;

/// The exposure is recomputed once the merged units are this many times those it was computed from.
pub const EXPOSURE_REFRESH_GROWTH: f64 = 1.25;

/// One tile's contribution to the energy curve, and the units it was computed from.
#[derive(Debug)]
struct TileEnergy {
    /// The units in the tile's last shard: ingest merges a unit into the
    /// shards in order, so this changes last.
    units: Vec<u32>,
    /// Per bin of the job: the tile's luminance sum divided by its samples.
    energy: Vec<f64>,
}

/// Every tile's energy, and the curve they summed to at a merged-unit count.
#[derive(Debug, Default)]
struct TileCache {
    tiles: Vec<Option<TileEnergy>>,
    /// The curve when `units_done` units were merged: polling a job that
    /// merged nothing since opens no file.
    last: Option<(usize, EnergyCurve)>,
}

/// The job's exposure for bin previews, and what it was computed from.
#[derive(Debug, Clone, Copy)]
struct ExposureAt {
    units_done: usize,
    exposure: f64,
}

/// The energy curve of the merged units and the brightest bin.
#[derive(Debug, Clone, PartialEq)]
pub struct EnergyCurve {
    pub energy: Vec<f64>,
    pub brightest_bin: Option<u32>,
}

/// Caches of one job's live views (kept with the job, rebuilt on demand).
#[derive(Debug, Default)]
pub struct LiveView {
    tiles: Mutex<TileCache>,
    exposure: Mutex<Option<ExposureAt>>,
    /// The pixels that see an emitter, left out of the exposure as in the movie.
    mask: OnceLock<EmitterMask>,
}

/// Samples per pixel in an accumulator: those of the units it holds.
fn samples_in(store: &JobStore, header: &AccumulatorHeader) -> u64 {
    let units = store.units();
    header.units.iter().filter_map(|&u| units.get(u as usize)).map(|u| u.samples.count).sum()
}

/// Per bin of `acc`: its luminance summed over the tile, per sample.
fn tile_bin_energy(acc: &Accumulator, samples: u64) -> Vec<f64> {
    let k = acc.header.bin_count as usize;
    let mut energy = vec![0.0; k];
    if samples == 0 || k == 0 {
        return energy;
    }
    for px in acc.sums.chunks_exact(k * 3) {
        for (b, e) in energy.iter_mut().enumerate() {
            let c = &px[b * 3..b * 3 + 3];
            *e += luminance([c[0] as f32, c[1] as f32, c[2] as f32]);
        }
    }
    energy.iter_mut().for_each(|e| *e /= samples as f64);
    energy
}

impl LiveView {
    /// The energy curve of what is merged so far. Reads one header per
    /// tile, and every shard of the tiles that changed since the last call.
    pub fn energy(&self, store: &JobStore) -> Result<EnergyCurve, FinalizeError> {
        let bins = store.job.settings.bins().count() as usize;
        let units_done = store.progress().0;
        let mut cache = self.tiles.lock().expect("lock");
        if let Some((at, curve)) = &cache.last {
            if *at == units_done {
                return Ok(curve.clone());
            }
        }
        if units_done == 0 {
            // Nothing merged (or a restart that kept nothing): no file to read.
            cache.tiles.clear();
            let curve = EnergyCurve { energy: vec![0.0; bins], brightest_bin: None };
            cache.last = Some((0, curve.clone()));
            return Ok(curve);
        }
        let tile_count = store.job.tile_count() as usize;
        let last_shard = store.shard_count() - 1;
        let tiles = &mut cache.tiles;
        tiles.resize_with(tile_count, || None);
        for (tile, cached) in tiles.iter_mut().enumerate() {
            let Some(header) = store.read_accumulator_header(last_shard, tile)? else {
                *cached = None;
                continue;
            };
            if cached.as_ref().is_some_and(|c| c.units == header.units) {
                continue;
            }
            let mut energy = vec![0.0; bins];
            for shard in 0..store.shard_count() {
                let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
                let first = acc.header.first_bin as usize;
                for (b, e) in tile_bin_energy(&acc, samples_in(store, &acc.header)).into_iter().enumerate() {
                    if let Some(slot) = energy.get_mut(first + b) {
                        *slot = e;
                    }
                }
            }
            *cached = Some(TileEnergy { units: header.units, energy });
        }
        let mut total = vec![0.0; bins];
        for t in tiles.iter().flatten() {
            total.iter_mut().zip(&t.energy).for_each(|(a, b)| *a += b);
        }
        let brightest_bin = tiles
            .iter()
            .any(Option::is_some)
            .then(|| total.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i as u32))
            .flatten();
        let curve = EnergyCurve { energy: total, brightest_bin };
        cache.last = Some((units_done, curve.clone()));
        Ok(curve)
    }

    /// The one exposure of every bin preview: the finalised movie's rule
    /// (a high quantile of the luminance of the pixels that see no emitter,
    /// shifted by the job's exposure stops) applied to the time-bin shard
    /// holding the brightest bin (the whole volume when it has one shard),
    /// so the frames compare and the brightest is not blown out. Kept until
    /// the merged units grow by [`EXPOSURE_REFRESH_GROWTH`] or the job is
    /// complete: scrubbing sees one exposure, and a preview costs one shard read, not three.
    pub fn exposure(&self, store: &JobStore) -> Result<f64, FinalizeError> {
        let (units_done, units_total) = store.progress();
        if let Some(at) = *self.exposure.lock().expect("lock") {
            let stale = at.units_done == 0
                || (units_done == units_total && at.units_done != units_done)
                || units_done as f64 >= at.units_done as f64 * EXPOSURE_REFRESH_GROWTH;
            if !stale {
                return Ok(at.exposure);
            }
        }
        let curve = self.energy(store)?;
        let value = match curve.brightest_bin {
            Some(bin) => {
                let mask = self.mask.get_or_init(|| {
                    let settings = &store.job.settings;
                    emitter_mask(&store.job.scene, settings.width(), settings.height())
                });
                let (unmasked, all) = shard_histograms(store, (bin / store.shard_bins().max(1)) as usize, mask)?;
                movie_exposure(&unmasked, &all, store.job.settings.spec().exposure_stops).exposure
            }
            None => 1.0,
        };
        *self.exposure.lock().expect("lock") = Some(ExposureAt { units_done, exposure: value });
        Ok(value)
    }

    /// A PNG of bin `bin` over the whole frame, from what is merged so far,
    /// at the job's one exposure, box-filtered down to at most `max_width`
    /// pixels wide. `None` until a unit is merged. Reads one shard.
    pub fn bin_png(&self, store: &JobStore, bin: u32, max_width: u32) -> Result<Option<Vec<u8>>, FinalizeError> {
        let exposure = self.exposure(store)?;
        let Some(plane) = bin_plane(store, bin)? else { return Ok(None) };
        let (w, h) = (store.job.settings.width() as usize, store.job.settings.height() as usize);
        let factor = w.div_ceil(max_width.max(1) as usize).max(1);
        let (plane, w, h) = downscale(&plane, w, h, factor);
        Ok(Some(encode_png(w, h, &plane, exposure).map_err(|e| output_error(store.dir(), e))?))
    }
}

/// Bin `bin` over the whole frame (each tile divided by its samples), or
/// `None` when no unit has reached its shard. The caller checks `bin`.
fn bin_plane(store: &JobStore, bin: u32) -> Result<Option<Vec<f64>>, FinalizeError> {
    let (w, h) = (store.job.settings.width() as usize, store.job.settings.height() as usize);
    let shard = (bin / store.shard_bins().max(1)) as usize;
    let mut plane = vec![0.0f64; w * h * 3];
    let mut any = false;
    for tile in 0..store.job.tile_count() as usize {
        let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
        let samples = samples_in(store, &acc.header);
        let k = acc.header.bin_count as usize;
        let Some(b) = bin.checked_sub(acc.header.first_bin).map(|b| b as usize).filter(|&b| b < k) else {
            continue;
        };
        if samples == 0 {
            continue;
        }
        any = true;
        let t = acc.header.tile;
        for (i, px) in acc.sums.chunks_exact(k * 3).enumerate() {
            let (x, y) = (t.x0 as usize + i % t.width as usize, t.y0 as usize + i / t.width as usize);
            for c in 0..3 {
                plane[(y * w + x) * 3 + c] = px[b * 3 + c] / samples as f64;
            }
        }
    }
    Ok(any.then_some(plane))
}

/// The luminance histograms of one shard (each tile divided by its
/// samples): of the pixels that see no emitter, and of every pixel, as the
/// finalised movie's exposure rule takes them.
fn shard_histograms(
    store: &JobStore,
    shard: usize,
    mask: &EmitterMask,
) -> Result<(LuminanceHistogram, LuminanceHistogram), FinalizeError> {
    let (mut unmasked, mut all) = (LuminanceHistogram::default(), LuminanceHistogram::default());
    for tile in 0..store.job.tile_count() as usize {
        let Some(acc) = store.read_accumulator(shard, tile)? else { continue };
        let samples = samples_in(store, &acc.header);
        let k = acc.header.bin_count as usize;
        if samples == 0 || k == 0 {
            continue;
        }
        let t = acc.header.tile;
        let n = samples as f64;
        for (i, px) in acc.sums.chunks_exact(k * 3).enumerate() {
            let masked = mask.is_masked(t.x0 + i as u32 % t.width, t.y0 + i as u32 / t.width);
            for c in px.chunks_exact(3) {
                let cell = cell_of(luminance([(c[0] / n) as f32, (c[1] / n) as f32, (c[2] / n) as f32]));
                all.add_cell(cell);
                if !masked {
                    unmasked.add_cell(cell);
                }
            }
        }
    }
    Ok((unmasked, all))
}

/// A plane box-filtered by `factor` in both directions (edge boxes are partial).
fn downscale(plane: &[f64], w: usize, h: usize, factor: usize) -> (Vec<f64>, usize, usize) {
    if factor <= 1 {
        return (plane.to_vec(), w, h);
    }
    let (w2, h2) = (w.div_ceil(factor), h.div_ceil(factor));
    let mut out = vec![0.0; w2 * h2 * 3];
    let mut count = vec![0u32; w2 * h2];
    for y in 0..h {
        for x in 0..w {
            let o = (y / factor) * w2 + x / factor;
            count[o] += 1;
            for c in 0..3 {
                out[o * 3 + c] += plane[(y * w + x) * 3 + c];
            }
        }
    }
    for (px, n) in out.chunks_exact_mut(3).zip(&count) {
        px.iter_mut().for_each(|v| *v /= (*n).max(1) as f64);
    }
    (out, w2, h2)
}

#[cfg(test)]
mod tests {
    use super::downscale;

    /// A 3 × 1 plane halved: the first box averages two pixels, the edge box holds one.
    #[test]
    fn downscale_averages_boxes() {
        let plane = [1.0, 1.0, 1.0, 3.0, 3.0, 3.0, 8.0, 8.0, 8.0];
        let (out, w, h) = downscale(&plane, 3, 1, 2);
        assert_eq!((w, h), (2, 1));
        assert_eq!(out, vec![2.0, 2.0, 2.0, 8.0, 8.0, 8.0]);
    }
}
