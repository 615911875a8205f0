//! What a job needs before anything is traced or stored: memory per unit, disk for its store and outputs, and memory to finalise it.
//!
//! Pure arithmetic on a validated job, so `lux render`, `POST /v1/jobs` and a
//! worker deciding what it can take all use the same numbers
//! (ARCHITECTURE.md, invariant 4: a worker holds one tile, the coordinator
//! one full-frame shard). Sizes are upper bounds: stored sums are counted
//! uncompressed, since a well-converged volume barely compresses.

use crate::job::ValidJob;

/// Default memory one unit may need (its tile histogram and chunk buffers).
pub const DEFAULT_UNIT_MEMORY_BUDGET_BYTES: u64 = 1 << 30;

/// Bytes of one f64 RGB voxel (a histogram or accumulator entry).
const VOXEL_F64_BYTES: u64 = 3 * 8;
/// Bytes of one f32 RGB voxel (a chunk sample or a full-float EXR output).
const VOXEL_F32_BYTES: u64 = 3 * 4;
/// Bytes of one 8-bit RGB pixel (a PNG frame, uncompressed).
const PIXEL_PNG_BYTES: u64 = 3;

/// Bins per time-bin shard so that one full-frame shard fits `shard_budget_bytes`
/// (at least one bin, at most all of them). The store fixes it at job creation.
pub fn shard_bins_for(width: u32, height: u32, bins: u32, shard_budget_bytes: u64) -> u32 {
    let per_bin = (width as u64 * height as u64 * VOXEL_F64_BYTES).max(1);
    (shard_budget_bytes / per_bin).clamp(1, bins.max(1) as u64) as u32
}

/// What one job needs, worst case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobRequirements {
    /// Pixels of the largest tile.
    pub tile_pixels: u64,
    /// The largest unit's tile histogram: tile pixels × bins × 3 × 8.
    pub histogram_bytes: u64,
    /// The largest unit in a worker: its histogram plus the chunk's f32
    /// planes and the encoded chunk (each at most half the histogram).
    pub unit_memory_bytes: u64,
    /// The store on disk: the accumulators, W × H × bins × 3 × 8
    /// (uncompressed), plus the uploads kept until they are folded in, below
    /// one dense f32 chunk per tile at rest (W × H × bins × 3 × 4).
    pub store_disk_bytes: u64,
    /// The outputs on disk: a per-bin EXR (f32 or f16 RGB), a PNG frame per
    /// bin and the steady images, uncompressed.
    pub output_disk_bytes: u64,
    /// The coordinator's finalisation: one full-frame shard, W × H × shard bins × 3 × 8.
    pub finalize_memory_bytes: u64,
    /// Bins per shard at this shard budget.
    pub shard_bins: u32,
}

impl JobRequirements {
    /// The requirements of `job` with a `shard_budget_bytes` shard budget.
    pub fn of(job: &ValidJob, shard_budget_bytes: u64) -> JobRequirements {
        let (w, h) = (job.settings.width(), job.settings.height());
        let bins = job.settings.bins().count();
        let frame_pixels = w as u64 * h as u64;
        let tile = job.plan.tile_size;
        let tile_pixels = tile.min(w) as u64 * tile.min(h) as u64;
        let histogram_bytes = Self::histogram_bytes_for(tile_pixels, bins);
        let shard_bins = shard_bins_for(w, h, bins, shard_budget_bytes);
        let voxels = frame_pixels.saturating_mul(bins as u64);
        JobRequirements {
            tile_pixels,
            histogram_bytes,
            unit_memory_bytes: Self::unit_memory_for(tile_pixels, bins),
            store_disk_bytes: voxels.saturating_mul(VOXEL_F64_BYTES + VOXEL_F32_BYTES),
            output_disk_bytes: voxels
                .saturating_mul(VOXEL_F32_BYTES + PIXEL_PNG_BYTES)
                .saturating_add(frame_pixels.saturating_mul(VOXEL_F32_BYTES + PIXEL_PNG_BYTES)),
            finalize_memory_bytes: frame_pixels.saturating_mul(shard_bins as u64).saturating_mul(VOXEL_F64_BYTES),
            shard_bins,
        }
    }

    fn histogram_bytes_for(tile_pixels: u64, bins: u32) -> u64 {
        tile_pixels.saturating_mul(bins as u64).saturating_mul(VOXEL_F64_BYTES)
    }

    fn unit_memory_for(tile_pixels: u64, bins: u32) -> u64 {
        // f32 planes and the encoded chunk: each at most half the f64 histogram.
        Self::histogram_bytes_for(tile_pixels, bins).saturating_mul(2)
    }

    /// The largest square tile edge whose unit fits `budget_bytes` at `bins`
    /// bins, if even a 1-pixel tile does.
    pub fn largest_tile_within(budget_bytes: u64, bins: u32) -> Option<u32> {
        let per_pixel = Self::unit_memory_for(1, bins).max(1);
        let pixels = budget_bytes / per_pixel;
        (pixels >= 1).then(|| (pixels as f64).sqrt().floor().clamp(1.0, 4096.0) as u32)
    }
}

/// Bytes as a person reads them (binary units: "1.0 GiB").
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} B") } else { format!("{value:.1} {}", UNITS[unit]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::JobSpec;

    fn job(width: u32, height: u32, bins: u32, tile: u32) -> ValidJob {
        let mut spec = JobSpec { tile, ..Default::default() };
        spec.settings.width = width;
        spec.settings.height = height;
        spec.settings.bins = bins;
        spec.settings.spp = 1;
        spec.validate().expect("valid")
    }

    #[test]
    fn a_million_bins_in_a_64_pixel_tile_needs_the_98_gb_histogram() {
        let r = JobRequirements::of(&job(128, 128, 1_000_000, 64), 256 << 20);
        assert_eq!(r.histogram_bytes, 64 * 64 * 1_000_000 * 24);
        assert_eq!(r.histogram_bytes, 98_304_000_000);
        assert_eq!(r.unit_memory_bytes, 2 * r.histogram_bytes);
        assert_eq!(r.store_disk_bytes, 128 * 128 * 1_000_000 * 36);
        // 256 MiB / (128 × 128 × 24 B per bin) = 682 bins per shard.
        assert_eq!(r.shard_bins, 682);
        assert_eq!(r.finalize_memory_bytes, 128 * 128 * 682 * 24);
        assert_eq!(JobRequirements::largest_tile_within(1 << 30, 1_000_000), Some(4));
    }

    #[test]
    fn edge_tiles_and_small_frames_count_only_their_pixels() {
        let r = JobRequirements::of(&job(48, 36, 60, 64), 256 << 20);
        assert_eq!(r.tile_pixels, 48 * 36);
        assert_eq!(r.shard_bins, 60, "the whole movie fits one shard");
        // A frame whose one bin is over the shard budget still has a 1-bin shard.
        let huge = JobRequirements::of(&job(65536, 65536, 200, 64), 256 << 20);
        assert_eq!(huge.shard_bins, 1);
        assert_eq!(huge.finalize_memory_bytes, 65536 * 65536 * 24);
        assert_eq!(huge.store_disk_bytes, 65536 * 65536 * 200 * 36);
    }

    #[test]
    fn the_default_job_fits_the_default_unit_budget() {
        let r = JobRequirements::of(&JobSpec::default().validate().expect("valid"), 256 << 20);
        assert!(r.unit_memory_bytes <= DEFAULT_UNIT_MEMORY_BUDGET_BYTES, "{r:?}");
        assert_eq!(human_bytes(DEFAULT_UNIT_MEMORY_BUDGET_BYTES), "1.0 GiB");
        assert_eq!(human_bytes(512), "512 B");
    }
}
