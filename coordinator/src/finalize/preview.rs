//! The early preview: the steady image of whatever is merged so far.

use super::png::encode_png;
use super::tonemap::{LuminanceHistogram, luminance, steady_exposure};
use super::{FinalizeError, output_error};
use crate::store::JobStore;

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
