//! What the movie's exposure is computed from: each bin's energy and the luminance histograms, summed tile by tile, from the volume or from each traced tile as it is merged.
//!
//! Energy is summed within each tile (its pixels row-major), then over the
//! tiles in their order, so measuring the whole volume after the render and
//! measuring each tile's final sums while the render runs give the same
//! bits (test `outputs_are_the_same_measured_while_tracing`). The histograms
//! are counts, so their order does not matter.

use super::tonemap::{LuminanceHistogram, cell_of, luminance};
use super::volume::TileSums;
use crate::store::JobStore;
use lux_common::emitter_mask::{EmitterMask, emitter_mask};
use lux_common::histogram::TileHistogram;
use lux_common::job::{TileRect, Unit};
use rayon::prelude::*;

/// The measurement of a job's volume, as far as it has been taken.
#[derive(Debug)]
pub struct VolumeMeasure {
    job: String,
    bins: usize,
    /// Samples per pixel: a unit of fewer is not a whole tile's sums.
    spp: u64,
    tiles: Vec<TileRect>,
    mask: EmitterMask,
    /// Luminance summed over a tile's pixels: `tile_energy[tile * bins + bin]`.
    tile_energy: Vec<f64>,
    /// Of the pixels that see no emitter.
    unmasked: LuminanceHistogram,
    all: LuminanceHistogram,
    /// Tiles whose every bin is measured.
    measured: Vec<bool>,
}

/// A measured volume's figures.
pub(super) struct Measured {
    /// Each bin's luminance summed over the frame.
    pub energy: Vec<f64>,
    pub unmasked: LuminanceHistogram,
    pub all: LuminanceHistogram,
    pub mask: EmitterMask,
}

impl VolumeMeasure {
    /// Nothing measured yet of `store`'s job.
    pub(super) fn empty(store: &JobStore) -> VolumeMeasure {
        let settings = &store.job.settings;
        let tiles: Vec<TileRect> = store.units()[..store.job.tile_count() as usize].iter().map(|u| u.tile).collect();
        let bins = settings.bins().count() as usize;
        VolumeMeasure {
            job: store.job.id.clone(),
            bins,
            spp: settings.spp(),
            tile_energy: vec![0.0; tiles.len() * bins],
            measured: vec![false; tiles.len()],
            tiles,
            mask: emitter_mask(&store.job.scene, settings.width(), settings.height()),
            unmasked: LuminanceHistogram::default(),
            all: LuminanceHistogram::default(),
        }
    }

    /// For `lux render` to measure each traced unit as it is merged into
    /// the store, when each unit is a whole tile (one unit per tile: its
    /// histogram is the tile's final sums) and none is merged yet. Then
    /// finalisation need not read the store a first time to measure it.
    pub fn while_tracing(store: &JobStore) -> Option<VolumeMeasure> {
        let one_unit_per_tile = store.units().len() == store.job.tile_count() as usize;
        (one_unit_per_tile && store.progress().0 == 0).then(|| VolumeMeasure::empty(store))
    }

    /// Measures unit `unit`'s histogram `hist` as merged (rounded as the
    /// store adds it), if it is a whole tile not measured yet.
    pub fn add_traced(&mut self, unit: &Unit, hist: &TileHistogram) {
        let tile = unit.index as usize;
        if tile >= self.tiles.len()
            || self.measured[tile]
            || unit.samples.count != self.spp
            || hist.rect() != self.tiles[tile]
            || hist.bins() as usize != self.bins
        {
            return;
        }
        let m = measure_tile(self.tiles[tile], hist.data(), self.bins, 1.0 / self.spp as f64, &self.mask);
        self.add_tile(tile, m);
    }

    /// Measures every tile from its sums (`tiles[i]` is tile i's rectangle
    /// and sums in the tile-histogram layout, every bin; a volume kept in
    /// memory by `lux render`), tiles in parallel.
    pub(super) fn add_tile_sums(&mut self, tiles: &[(TileRect, TileSums)], inv_spp: f64) {
        let (bins, mask) = (self.bins, &self.mask);
        let per_tile: Vec<TileMeasure> = tiles
            .par_iter()
            .map(|(rect, sums)| match sums {
                TileSums::Rounded(values) => measure_tile(*rect, values, bins, inv_spp, mask),
                TileSums::Summed(sums) => measure_tile(*rect, sums, bins, inv_spp, mask),
            })
            .collect();
        for (tile, m) in per_tile.into_iter().enumerate() {
            self.add_tile(tile, m);
        }
    }

    fn add_tile(&mut self, tile: usize, m: TileMeasure) {
        self.tile_energy[tile * self.bins..][..self.bins].copy_from_slice(&m.energy);
        self.unmasked.merge(&m.unmasked);
        self.all.merge(&m.all);
        self.measured[tile] = true;
    }

    /// Measures bins `first_bin..` of every tile from `planes` (radiance,
    /// `[bin][y][x][rgb]`, as finalisation loads a shard).
    pub(super) fn add_planes(&mut self, first_bin: u32, planes: &[f64], width: usize) {
        let plane_len = width * self.mask.height as usize * 3;
        let (tiles, mask) = (&self.tiles, &self.mask);
        let per_bin: Vec<PlaneMeasure> =
            planes.par_chunks(plane_len).map(|p| measure_plane(p, width, tiles, mask)).collect();
        for (b, m) in per_bin.into_iter().enumerate() {
            for (tile, e) in m.tile_energy.into_iter().enumerate() {
                self.tile_energy[tile * self.bins + first_bin as usize + b] = e;
            }
            self.unmasked.merge(&m.unmasked);
            self.all.merge(&m.all);
        }
    }

    /// Marks every tile measured: after [`VolumeMeasure::add_planes`] of every shard.
    pub(super) fn set_complete(&mut self) {
        self.measured.fill(true);
    }

    /// Whether every tile of `store`'s job is measured.
    pub(super) fn is_complete_for(&self, store: &JobStore) -> bool {
        self.job == store.job.id && self.measured.iter().all(|&m| m)
    }

    pub(super) fn finish(self) -> Measured {
        let mut energy = vec![0.0f64; self.bins];
        for tile in self.tile_energy.chunks_exact(self.bins) {
            for (e, t) in energy.iter_mut().zip(tile) {
                *e += t;
            }
        }
        Measured { energy, unmasked: self.unmasked, all: self.all, mask: self.mask }
    }
}

/// Luminance of a pixel's radiance, as the frames see it (f32 channels).
fn pixel_luminance(rgb: [f64; 3]) -> f64 {
    luminance(rgb.map(|c| c as f32))
}

/// One tile's figures: each bin's energy, and the luminance histograms.
struct TileMeasure {
    energy: Vec<f64>,
    unmasked: LuminanceHistogram,
    all: LuminanceHistogram,
}

/// Measures one tile's sums (`data`, tile-histogram layout, `bins` per
/// pixel), summing each bin's energy over the tile's pixels row-major, as
/// [`measure_plane`] does within a tile.
fn measure_tile<T: Copy + Into<f64>>(
    rect: TileRect,
    data: &[T],
    bins: usize,
    inv_spp: f64,
    mask: &EmitterMask,
) -> TileMeasure {
    let mut m = TileMeasure {
        energy: vec![0.0; bins],
        unmasked: LuminanceHistogram::default(),
        all: LuminanceHistogram::default(),
    };
    for (i, px) in data.chunks_exact(bins * 3).enumerate() {
        let (x, y) = (rect.x0 + i as u32 % rect.width, rect.y0 + i as u32 / rect.width);
        let masked = mask.is_masked(x, y);
        for (e, rgb) in m.energy.iter_mut().zip(px.chunks_exact(3)) {
            // `+ 0.0`: the store's sum of one unit is 0.0 + v (−0.0 becomes 0.0).
            let lum = pixel_luminance([0, 1, 2].map(|c| (rgb[c].into() + 0.0) * inv_spp));
            *e += lum;
            let cell = cell_of(lum);
            m.all.add_cell(cell);
            if !masked {
                m.unmasked.add_cell(cell);
            }
        }
    }
    m
}

/// One bin plane's figures.
struct PlaneMeasure {
    tile_energy: Vec<f64>,
    unmasked: LuminanceHistogram,
    all: LuminanceHistogram,
}

fn measure_plane(plane: &[f64], width: usize, tiles: &[TileRect], mask: &EmitterMask) -> PlaneMeasure {
    let mut m = PlaneMeasure {
        tile_energy: vec![0.0; tiles.len()],
        unmasked: LuminanceHistogram::default(),
        all: LuminanceHistogram::default(),
    };
    debug_assert_eq!(mask.width as usize, width, "the mask is the frame's");
    for (rect, e) in tiles.iter().zip(&mut m.tile_energy) {
        let (x0, tile_width) = (rect.x0 as usize, rect.width as usize);
        for y in rect.y0 as usize..(rect.y0 + rect.height) as usize {
            // The tile's row of the plane and of the mask, as slices: no index
            // arithmetic or bounds check per pixel.
            let row = &plane[(y * width + x0) * 3..][..tile_width * 3];
            let masked = &mask.pixels()[y * width + x0..][..tile_width];
            for (px, &masked) in row.chunks_exact(3).zip(masked) {
                let lum = pixel_luminance([px[0], px[1], px[2]]);
                *e += lum;
                let cell = cell_of(lum);
                m.all.add_cell(cell);
                if !masked {
                    m.unmasked.add_cell(cell);
                }
            }
        }
    }
    m
}
