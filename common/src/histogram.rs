//! The tile histogram: tile × bins × RGB sums of sample contributions, in f64.

use crate::job::TileRect;
use rayon::prelude::*;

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
    pub fn new(rect: TileRect, bins: u32) -> TileHistogram {
        // Zeroed on rayon's pool: a 64×64×200-bin tile is 20 MB, and zeroing
        // it on one thread left the other cores idle between units.
        let len = rect.pixel_count() * bins as usize * 3;
        let mut data = Vec::with_capacity(len);
        data.par_extend(rayon::iter::repeat_n(0.0, len));
        TileHistogram { rect, bins, data, dropped: 0 }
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
