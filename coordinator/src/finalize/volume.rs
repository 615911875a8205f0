//! The whole volume of a job, kept in memory by `lux render` as it merges when it fits, so finalisation need not read the store back, and written to the store only at checkpoints.
//!
//! The store is what a killed render resumes from. Each traced histogram
//! is rounded as the store would merge it and kept here, in plan order,
//! tile by tile in the store's own layout (a tile histogram's); later units
//! of a tile are added to its first. A checkpoint ([`MergedVolume::checkpoint`]) writes the tiles that
//! gained units since the last one, as the sums that merging each unit into
//! the store would have made (the same rounded values added in the same
//! order: test `local_render::a_checkpoint_writes_what_merging_each_unit_would`),
//! and finalising from memory gives the same bytes as finalising from the
//! store (test `outputs_from_memory_equal_outputs_from_the_store`).
//!
//! When each unit is a whole tile (the default), each tile is kept as f32:
//! its values are the f32 roundings the store adds, so nothing is lost, and
//! the volume takes half the memory and half the page faults of f64 sums.
//! A plan of several units per tile keeps f64 sums, as the store does.
//! Copying each tile into a volume of bin planes as it came, as before,
//! took most of this thread's CPU from the tracer (README, "The volume kept
//! as its tiles"); finalisation now takes the planes a few bins at a time
//! ([`MemoryVolume::planes_into`]).

use crate::store::{JobStore, StoreError};
use lux_common::histogram::TileHistogram;
use lux_common::job::TileRect;
use rayon::prelude::*;

/// One tile's part of the volume, in the tile-histogram layout (pixel-major,
/// each pixel's bins contiguous, RGB).
#[derive(Debug, Clone)]
pub(super) enum TileSums {
    /// One unit's values, rounded as the store adds them (exact in f32).
    Rounded(Vec<f32>),
    /// The sums of several units, as the store holds them.
    Summed(Vec<f64>),
}

impl TileSums {
    /// The store's sums, as f64 (a checkpoint writes them).
    fn to_f64(&self) -> Vec<f64> {
        match self {
            TileSums::Rounded(values) => values.iter().map(|&v| f64::from(v)).collect(),
            TileSums::Summed(sums) => sums.clone(),
        }
    }

    /// The same, taking the sums without a copy when they are f64 already.
    fn into_f64(self) -> Vec<f64> {
        match self {
            TileSums::Summed(sums) => sums,
            rounded => rounded.to_f64(),
        }
    }
}

/// Sums of every pixel and bin of a job, tile by tile.
#[derive(Debug)]
pub struct MergedVolume {
    job: String,
    width: usize,
    height: usize,
    bins: usize,
    /// Each tile's sums over the units added so far; `None` before its first.
    sums: Vec<Option<TileSums>>,
    /// Units added, each once.
    units: Vec<bool>,
    /// Of those, the units a checkpoint has written to the store.
    stored: Vec<bool>,
    /// Each unit's dropped (non-finite) contributions.
    dropped: Vec<u64>,
    /// The plan's tiles; unit `u` is of tile `u % tiles.len()`.
    tiles: Vec<TileRect>,
}

impl MergedVolume {
    /// An empty volume for `store`'s job, when it can hold all of it: no
    /// unit merged yet (a resumed render's earlier units are only in the
    /// store), and either one shard (no larger than the one shard
    /// finalisation holds anyway) or at most `budget_bytes` of sums
    /// ([`MergedVolume::bytes_for`]).
    pub fn for_job(store: &JobStore, budget_bytes: u64) -> Option<MergedVolume> {
        let settings = &store.job.settings;
        if store.progress().0 != 0 || (store.shard_count() != 1 && MergedVolume::bytes_for(store) > budget_bytes) {
            return None;
        }
        let tiles: Vec<TileRect> = store.units()[..store.job.tile_count() as usize].iter().map(|u| u.tile).collect();
        Some(MergedVolume {
            job: store.job.id.clone(),
            width: settings.width() as usize,
            height: settings.height() as usize,
            bins: settings.bins().count() as usize,
            sums: vec![None; tiles.len()],
            units: vec![false; store.units().len()],
            stored: vec![false; store.units().len()],
            dropped: vec![0; store.units().len()],
            tiles,
        })
    }

    /// The memory a volume of `store`'s job takes: every pixel and bin's
    /// RGB values in f32 when each unit is a whole tile, else f64 sums.
    pub fn bytes_for(store: &JobStore) -> u64 {
        let settings = &store.job.settings;
        let voxels = settings.width() as u64 * settings.height() as u64 * settings.bins().count() as u64;
        voxels * if MergedVolume::one_unit_per_tile(store) { 12 } else { 24 }
    }

    fn one_unit_per_tile(store: &JobStore) -> bool {
        store.units().len() == store.job.tile_count() as usize
    }

    /// Adds unit `unit`'s histogram, rounded as the store merges it
    /// (`JobStore::round_traced`). Units must come in plan order, as
    /// merging them into the store would (the sums' order is the store's).
    /// A unit already added is ignored, and so is a histogram that is not
    /// its unit's tile and bins (`round_traced` refuses those). A plan of
    /// one unit per tile keeps each as f32; one of more keeps f64 sums.
    pub fn add(&mut self, unit: u32, hist: &TileHistogram) {
        let Some(&seen) = self.units.get(unit as usize) else { return };
        let tile = unit as usize % self.tiles.len();
        if seen || hist.rect() != self.tiles[tile] || hist.bins() as usize != self.bins {
            return;
        }
        self.units[unit as usize] = true;
        self.dropped[unit as usize] = hist.dropped;
        let sums = &mut self.sums[tile];
        *sums = Some(match sums.take() {
            // The plan's only unit of this tile (`one_unit_per_tile`). The
            // store's first sum of a value is 0.0 + v (−0.0 becomes 0.0), and
            // the value is an f32 already, so `as f32` is exact.
            None if self.tiles.len() == self.units.len() => {
                TileSums::Rounded(hist.data().iter().map(|&v| (v + 0.0) as f32).collect())
            }
            // More units will come: f64 sums from the start, not f32 first.
            None => TileSums::Summed(hist.data().iter().map(|&v| v + 0.0).collect()),
            Some(sums) => {
                let mut sums = sums.into_f64();
                sums.iter_mut().zip(hist.data()).for_each(|(s, v)| *s += v);
                TileSums::Summed(sums)
            }
        });
    }

    /// Whether every unit of the plan has been added.
    pub fn holds_all(&self) -> bool {
        self.units.iter().all(|&u| u)
    }

    /// Writes to `store` every tile that gained units since the last
    /// checkpoint: its sums over all its units added so far, which then
    /// count as merged there. Returns how many tiles it wrote. A crash in
    /// between leaves each tile's file whole, old or new.
    pub fn checkpoint(&mut self, store: &JobStore) -> Result<usize, StoreError> {
        let mut written = 0;
        for (tile, sums) in self.sums.iter().enumerate() {
            let Some(sums) = sums else { continue };
            let units: Vec<u32> = (tile..self.units.len())
                .step_by(self.tiles.len())
                .filter(|&u| self.units[u])
                .map(|u| u as u32)
                .collect();
            if units.iter().all(|&u| self.stored[u as usize]) {
                continue;
            }
            let dropped = units.iter().map(|&u| self.dropped[u as usize]).sum();
            store.replace_tile(tile, units.clone(), dropped, sums.to_f64())?;
            units.iter().for_each(|&u| self.stored[u as usize] = true);
            written += 1;
        }
        Ok(written)
    }

    /// The whole volume, for finalisation, if it holds every unit of
    /// `store`'s job.
    pub(super) fn into_complete(self, store: &JobStore) -> Option<MemoryVolume> {
        if self.job != store.job.id || !self.holds_all() {
            return None;
        }
        let tiles =
            self.tiles.into_iter().zip(self.sums).map(|(rect, sums)| Some((rect, sums?))).collect::<Option<_>>()?;
        Some(MemoryVolume {
            width: self.width,
            height: self.height,
            bins: self.bins,
            inv_spp: 1.0 / store.job.settings.spp() as f64,
            tiles,
            dropped_contributions: self.dropped.iter().sum(),
        })
    }
}

/// A complete volume in memory, as finalisation takes it.
pub(super) struct MemoryVolume {
    width: usize,
    height: usize,
    bins: usize,
    /// 1 / samples per pixel: sums times this are radiance.
    pub inv_spp: f64,
    /// Every tile, in the plan's order, with its sums.
    pub tiles: Vec<(TileRect, TileSums)>,
    pub dropped_contributions: u64,
}

impl MemoryVolume {
    /// Bins `first_bin..first_bin + count` as radiance planes
    /// (`[bin][y][x][rgb]`, as `load_shard` makes them from the store:
    /// each sum times 1/spp) into `planes`, which is resized to hold them.
    /// Rows run in parallel, each writing that row of every plane.
    pub fn planes_into(&self, first_bin: usize, count: usize, planes: &mut Vec<f64>) {
        debug_assert!(first_bin + count <= self.bins);
        let plane_len = self.width * self.height * 3;
        planes.resize(count * plane_len, 0.0);
        // rows[y][b]: row y of plane b.
        let mut rows: Vec<Vec<&mut [f64]>> = (0..self.height).map(|_| Vec::with_capacity(count)).collect();
        for plane in planes.chunks_exact_mut(plane_len) {
            for (y, row) in plane.chunks_exact_mut(self.width * 3).enumerate() {
                rows[y].push(row);
            }
        }
        rows.into_par_iter().enumerate().for_each(|(y, mut rows)| {
            for (rect, sums) in &self.tiles {
                let y0 = rect.y0 as usize;
                if !(y0..y0 + rect.height as usize).contains(&y) {
                    continue;
                }
                match sums {
                    TileSums::Rounded(values) => self.tile_row_into(*rect, values, y - y0, first_bin, &mut rows),
                    TileSums::Summed(sums) => self.tile_row_into(*rect, sums, y - y0, first_bin, &mut rows),
                }
            }
        });
    }

    /// Row `ty` of a tile into `rows` (one row slice per bin from `first_bin`).
    #[inline]
    fn tile_row_into<T: Copy + Into<f64>>(
        &self,
        rect: TileRect,
        sums: &[T],
        ty: usize,
        first_bin: usize,
        rows: &mut [&mut [f64]],
    ) {
        let (x0, tile_width, stride) = (rect.x0 as usize, rect.width as usize, self.bins * 3);
        let tile_row = &sums[ty * tile_width * stride..][..tile_width * stride];
        // Bin by bin: each plane's row is written in order, and the tile
        // row's pixels (a few hundred kB) stay in cache between bins.
        for (b, row) in rows.iter_mut().enumerate() {
            let dst = &mut row[x0 * 3..][..tile_width * 3];
            let offset = (first_bin + b) * 3;
            for (d, px) in dst.chunks_exact_mut(3).zip(tile_row.chunks_exact(stride)) {
                let src = &px[offset..offset + 3];
                for c in 0..3 {
                    d[c] = src[c].into() * self.inv_spp;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 × 3 frame of 7 bins in two tiles (3 and 2 pixels wide), one kept
    /// as f32 values and one as f64 sums.
    fn volume() -> MemoryVolume {
        let (bins, inv_spp) = (7, 0.25);
        let left = TileRect { x0: 0, y0: 0, width: 3, height: 3 };
        let right = TileRect { x0: 3, y0: 0, width: 2, height: 3 };
        let values = |rect: TileRect, seed: u64| {
            crate::finalize::test_planes::radiances(rect.pixel_count() * bins * 3, 0.0, seed)
        };
        let rounded = values(left, 7).iter().map(|&v| v as f32).collect();
        let tiles = vec![(left, TileSums::Rounded(rounded)), (right, TileSums::Summed(values(right, 11)))];
        MemoryVolume { width: 5, height: 3, bins, inv_spp, tiles, dropped_contributions: 0 }
    }

    /// Bin `b`'s value at (x, y, c), read from the tiles one voxel at a time.
    fn voxel(volume: &MemoryVolume, b: usize, x: usize, y: usize, c: usize) -> f64 {
        let (rect, sums) =
            volume.tiles.iter().find(|(r, _)| (r.x0 as usize..(r.x0 + r.width) as usize).contains(&x)).expect("a tile");
        let i = (((y - rect.y0 as usize) * rect.width as usize + x - rect.x0 as usize) * volume.bins + b) * 3 + c;
        let sum = match sums {
            TileSums::Rounded(v) => f64::from(v[i]),
            TileSums::Summed(v) => v[i],
        };
        sum * volume.inv_spp
    }

    /// Finalisation takes a volume in memory a few bins at a time; every
    /// piece, wherever it starts, must be those bins' planes exactly.
    #[test]
    fn planes_from_the_tiles_are_the_volumes_bins_in_any_piece() {
        let volume = volume();
        let plane_len = 5 * 3 * 3;
        let mut planes = Vec::new();
        for piece in [1, 3, 7] {
            for first in (0..7).step_by(piece) {
                let count = piece.min(7 - first);
                volume.planes_into(first, count, &mut planes);
                assert_eq!(planes.len(), count * plane_len);
                for (b, plane) in planes.chunks_exact(plane_len).enumerate() {
                    for (i, &v) in plane.iter().enumerate() {
                        let (x, y, c) = ((i / 3) % 5, i / 15, i % 3);
                        let want = voxel(&volume, first + b, x, y, c);
                        assert_eq!(
                            v.to_bits(),
                            want.to_bits(),
                            "piece {piece}, bin {}, ({x}, {y}) channel {c}",
                            first + b
                        );
                    }
                }
            }
        }
    }
}
