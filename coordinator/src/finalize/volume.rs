//! The whole volume of a job, kept in memory by `lux render` as it merges when it fits, so finalisation need not read the store back, and written to the store only at checkpoints.
//!
//! The store is what a killed render resumes from. Each traced histogram
//! is rounded as the store would merge it and added here, in plan order;
//! a checkpoint ([`MergedVolume::checkpoint`]) writes the tiles that gained
//! units since the last one, as the sums that merging each unit into the
//! store would have made (the same rounded values added in the same order:
//! test `local_render::a_checkpoint_writes_what_merging_each_unit_would`),
//! and finalising from memory gives the same bytes as finalising from the
//! store (test `outputs_from_memory_equal_outputs_from_the_store`).

use crate::store::{JobStore, StoreError};
use lux_common::histogram::TileHistogram;
use lux_common::job::TileRect;
use rayon::prelude::*;

/// Sums of every pixel and bin of a job, laid out as finalisation's planes
/// (`[bin][y][x][rgb]`).
#[derive(Debug)]
pub struct MergedVolume {
    job: String,
    width: usize,
    height: usize,
    bins: usize,
    sums: Vec<f64>,
    /// Units added, each once.
    units: Vec<bool>,
    /// Of those, the units a checkpoint has written to the store.
    stored: Vec<bool>,
    /// Each unit's dropped (non-finite) contributions.
    dropped: Vec<u64>,
    /// The plan's tiles; unit `u` is of tile `u % tiles.len()`.
    tiles: Vec<TileRect>,
    /// Pixels some unit has written (row-major). The first unit to reach a
    /// pixel stores its values instead of adding them to the zeros: `sums`
    /// is fresh zero pages, and an add reads a page before writing it,
    /// which maps the shared zero page first and then takes a second fault
    /// whose TLB flush interrupts the tracing threads on the other cores
    /// (`perf`: 3 % of a 160 × 120 × 64 spp render's CPU time in those flushes).
    touched: Vec<bool>,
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
        let (width, height, bins) = (settings.width() as usize, settings.height() as usize, settings.bins().count());
        Some(MergedVolume {
            job: store.job.id.clone(),
            width,
            height,
            bins: bins as usize,
            sums: vec![0.0; width * height * bins as usize * 3],
            units: vec![false; store.units().len()],
            stored: vec![false; store.units().len()],
            dropped: vec![0; store.units().len()],
            tiles: store.units()[..store.job.tile_count() as usize].iter().map(|u| u.tile).collect(),
            touched: vec![false; width * height],
        })
    }

    /// The memory a volume of `store`'s job takes: every pixel and bin's
    /// RGB sums in f64.
    pub fn bytes_for(store: &JobStore) -> u64 {
        let settings = &store.job.settings;
        settings.width() as u64 * settings.height() as u64 * settings.bins().count() as u64 * 24
    }

    /// Adds unit `unit`'s histogram, rounded as the store merges it
    /// (`JobStore::round_traced`). Units must come in plan order, as
    /// merging them into the store would (the sums' order is the store's).
    pub fn add(&mut self, unit: u32, hist: &TileHistogram) {
        let Some(seen) = self.units.get_mut(unit as usize) else { return };
        if std::mem::replace(seen, true) {
            return;
        }
        self.dropped[unit as usize] = hist.dropped;
        let (t, stride, plane) = (hist.rect(), hist.pixel_stride(), self.width * self.height * 3);
        for (i, px) in hist.data().chunks_exact(stride).enumerate() {
            let (x, y) = (t.x0 as usize + i % t.width as usize, t.y0 as usize + i / t.width as usize);
            let first = !std::mem::replace(&mut self.touched[y * self.width + x], true);
            for b in 0..self.bins {
                let dst = &mut self.sums[b * plane + (y * self.width + x) * 3..][..3];
                for (s, v) in dst.iter_mut().zip(&px[b * 3..b * 3 + 3]) {
                    // v + 0.0 is 0.0 + v to the bit (−0.0 included), without reading `s`.
                    if first { *s = v + 0.0 } else { *s += v }
                }
            }
        }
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
        let (plane, stride) = (self.width * self.height * 3, self.bins * 3);
        let mut written = 0;
        for (tile, rect) in self.tiles.iter().enumerate() {
            let units: Vec<u32> = (tile..self.units.len())
                .step_by(self.tiles.len())
                .filter(|&u| self.units[u])
                .map(|u| u as u32)
                .collect();
            if units.iter().all(|&u| self.stored[u as usize]) {
                continue;
            }
            // Tile-histogram layout: pixel-major, each pixel's bins contiguous.
            let mut sums = Vec::with_capacity(rect.pixel_count() * stride);
            for y in rect.y0 as usize..(rect.y0 + rect.height) as usize {
                for x in rect.x0 as usize..(rect.x0 + rect.width) as usize {
                    for b in 0..self.bins {
                        sums.extend_from_slice(&self.sums[b * plane + (y * self.width + x) * 3..][..3]);
                    }
                }
            }
            let dropped = units.iter().map(|&u| self.dropped[u as usize]).sum();
            store.replace_tile(tile, units.clone(), dropped, sums)?;
            units.iter().for_each(|&u| self.stored[u as usize] = true);
            written += 1;
        }
        Ok(written)
    }

    /// The volume's radiance planes (sums over samples per pixel, as
    /// `load_shard` makes them) and its dropped contributions, if it holds
    /// every unit of `store`'s job.
    pub(super) fn into_planes(self, store: &JobStore) -> Option<VolumePlanes> {
        if self.job != store.job.id || !self.holds_all() {
            return None;
        }
        let inv_spp = 1.0 / store.job.settings.spp() as f64;
        let mut planes = self.sums;
        planes.par_chunks_mut(1 << 16).for_each(|c| c.iter_mut().for_each(|v| *v *= inv_spp));
        Some(VolumePlanes { planes, dropped_contributions: self.dropped.iter().sum() })
    }
}

/// What finalisation takes from a [`MergedVolume`].
pub(super) struct VolumePlanes {
    pub planes: Vec<f64>,
    pub dropped_contributions: u64,
}
