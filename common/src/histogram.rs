//! The tile histogram: tile × bins × RGB sums of sample contributions, in f64.

use crate::job::TileRect;
use rayon::prelude::*;

/// The memory for a tile histogram could not be allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cannot allocate the tile histogram: {bytes} bytes")]
pub struct HistogramAllocError {
    pub bytes: u64,
}

/// Histograms of fewer values are zeroed on the calling thread (2 MB).
const PARALLEL_ZEROING_MIN_VALUES: usize = 1 << 18;

/// Per-pixel time histograms of one tile. Layout is pixel-major with each
/// pixel's bins contiguous (`[(y·w + x)·bins + k]·3 + channel`), matching the
/// deposit pattern: one path writes a few neighbouring bins of one pixel.
///
/// Values are *sums* over the unit's samples of radiance × bin weight;
/// dividing by the total samples per pixel gives each bin's integrated
/// radiance. Sums are f64 so that 10^6 samples per pixel lose nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct TileHistogram {
    rect: TileRect,
    bins: u32,
    data: Vec<f64>,
    /// Contributions dropped because they were NaN or infinite.
    pub dropped: u64,
}

impl TileHistogram {
    /// A zeroed histogram; panics if its memory cannot be had (use
    /// [`TileHistogram::try_new`] where that must not end the process).
    pub fn new(rect: TileRect, bins: u32) -> TileHistogram {
        TileHistogram::try_new(rect, bins).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A zeroed histogram, or an error if its memory cannot be allocated
    /// (a worker reports that instead of aborting).
    pub fn try_new(rect: TileRect, bins: u32) -> Result<TileHistogram, HistogramAllocError> {
        let mut hist = TileHistogram::unallocated();
        hist.reset(rect, bins)?;
        Ok(hist)
    }

    /// A histogram of no pixels and no memory, for [`TileHistogram::reset`] to size.
    pub fn unallocated() -> TileHistogram {
        TileHistogram { rect: TileRect { x0: 0, y0: 0, width: 0, height: 0 }, bins: 0, data: Vec::new(), dropped: 0 }
    }

    /// Makes this a zeroed histogram of `rect` × `bins` in the memory it
    /// already holds, growing it if need be: a render reuses the histogram
    /// of a unit it is done with, so its pages are not faulted in afresh
    /// for every unit (a third of a small render's page faults). On an error
    /// it is left [`TileHistogram::unallocated`], its memory kept.
    pub fn reset(&mut self, rect: TileRect, bins: u32) -> Result<(), HistogramAllocError> {
        let len = (rect.pixel_count() as u64).saturating_mul(bins as u64).saturating_mul(3);
        let bytes = len.saturating_mul(8);
        let too_big = HistogramAllocError { bytes };
        *self = TileHistogram { data: std::mem::take(&mut self.data), ..TileHistogram::unallocated() };
        self.data.clear();
        let len = usize::try_from(len).map_err(|_| too_big)?;
        self.data.try_reserve_exact(len).map_err(|_| too_big)?;
        (self.rect, self.bins) = (rect, bins);
        // Zeroed on rayon's pool: a 64×64×200-bin tile is 20 MB, and zeroing
        // it on one thread left the other cores idle between units. A small
        // one (the estimate's one-pixel units) is not worth the pool's tasks.
        if len < PARALLEL_ZEROING_MIN_VALUES {
            self.data.resize(len, 0.0);
        } else {
            self.data.par_extend(rayon::iter::repeat_n(0.0, len));
        }
        Ok(())
    }

    pub fn rect(&self) -> TileRect {
        self.rect
    }
    pub fn bins(&self) -> u32 {
        self.bins
    }
    pub fn data(&self) -> &[f64] {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut [f64] {
        &mut self.data
    }

    /// Floats per pixel (bins × 3).
    pub fn pixel_stride(&self) -> usize {
        self.bins as usize * 3
    }

    /// The bins × RGB of tile-local pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> &[f64] {
        let s = self.pixel_stride();
        let i = (y as usize * self.rect.width as usize + x as usize) * s;
        &self.data[i..i + s]
    }

    /// Value of tile-local pixel (x, y), bin k, channel c.
    pub fn get(&self, x: u32, y: u32, k: u32, c: usize) -> f64 {
        self.pixel(x, y)[k as usize * 3 + c]
    }

    /// Adds another histogram of the same tile and bins (the sum of two sample batches).
    pub fn accumulate(&mut self, other: &TileHistogram) {
        assert_eq!((self.rect, self.bins), (other.rect, other.bins), "histograms of different tiles");
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += b;
        }
        self.dropped += other.dropped;
    }

    /// Sum over all bins, per pixel, RGB: the steady-state image of the samples.
    pub fn sum_over_bins(&self) -> Vec<[f64; 3]> {
        self.data
            .chunks_exact(self.pixel_stride())
            .map(|px| {
                let mut s = [0.0; 3];
                for rgb in px.chunks_exact(3) {
                    for c in 0..3 {
                        s[c] += rgb[c];
                    }
                }
                s
            })
            .collect()
    }

    /// Sum over all pixels, per bin, RGB: the energy curve of the tile.
    pub fn sum_over_pixels(&self) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; self.bins as usize];
        for px in self.data.chunks_exact(self.pixel_stride()) {
            for (k, rgb) in px.chunks_exact(3).enumerate() {
                for c in 0..3 {
                    out[k][c] += rgb[c];
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::JobSpec;
    use crate::render::{RenderError, render_unit};

    /// 4096² pixels × 10⁶ bins is 400 TB, more than any address space: the
    /// allocation fails at once, and the unit is an error, not an abort.
    #[test]
    fn an_impossible_histogram_is_an_error_not_an_abort() {
        let rect = TileRect { x0: 0, y0: 0, width: 4096, height: 4096 };
        let e = TileHistogram::try_new(rect, 1_000_000).expect_err("400 TB cannot be allocated");
        assert_eq!(e.bytes, 4096 * 4096 * 1_000_000 * 24);
        let mut spec = JobSpec { tile: 4096, ..Default::default() };
        (spec.settings.width, spec.settings.height, spec.settings.bins, spec.settings.spp) = (4096, 4096, 1_000_000, 1);
        let job = spec.validate().expect("valid");
        let unit = job.units()[0];
        match render_unit(&job.scene, &job.settings, &unit) {
            Err(RenderError::OutOfMemory { unit: 0, source }) => assert_eq!(source, e),
            other => panic!("expected OutOfMemory, got {:?}", other.map(|h| h.rect())),
        }
        assert_eq!(
            TileHistogram::try_new(TileRect { width: 2, height: 2, ..rect }, 3).expect("small").data().len(),
            36
        );
    }
}
