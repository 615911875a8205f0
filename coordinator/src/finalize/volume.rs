//! The whole volume of a one-shard job, kept in memory by `lux render` as it merges, so finalisation need not read the store back.
//!
//! The store is still written (it is what a killed render resumes from);
//! this is a second copy of the same sums, added in the same order from the
//! same rounded histograms, so finalising from it gives the same bytes as
//! finalising from the store (test `outputs_from_memory_equal_outputs_from_the_store`).

use crate::store::JobStore;
use lux_common::histogram::TileHistogram;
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
    /// store) and one shard (so it is no larger than the one shard
    /// finalisation holds anyway).
    pub fn for_job(store: &JobStore) -> Option<MergedVolume> {
        let settings = &store.job.settings;
        if store.progress().0 != 0 || store.shard_count() != 1 {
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
            touched: vec![false; width * height],
        })
    }

    /// Adds unit `unit`'s histogram, as the store's `merge_traced` left it
    /// (rounded by `chunk::round_as_chunk`), just after the store merged it.
    pub fn add(&mut self, unit: u32, hist: &TileHistogram) {
        let Some(seen) = self.units.get_mut(unit as usize) else { return };
        if std::mem::replace(seen, true) {
            return;
        }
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

    /// The volume's radiance planes (sums over samples per pixel, as
    /// `load_shard` makes them), if it holds every unit of `store`'s job.
    pub(super) fn into_planes(self, store: &JobStore) -> Option<Vec<f64>> {
        if self.job != store.job.id || !self.units.iter().all(|&u| u) || store.shard_count() != 1 {
            return None;
        }
        let inv_spp = 1.0 / store.job.settings.spp() as f64;
        let mut planes = self.sums;
        planes.par_chunks_mut(1 << 16).for_each(|c| c.iter_mut().for_each(|v| *v *= inv_spp));
        Some(planes)
    }
}
