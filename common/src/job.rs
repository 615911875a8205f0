//! Units of work: a tile of the image times a range of samples, and the planner that cuts a frame into them.

use serde::{Deserialize, Serialize};

/// A rectangle of pixels in full-frame coordinates (x right, y down).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TileRect {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl TileRect {
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Samples `start .. start + count` of every pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SampleRange {
    pub start: u64,
    pub count: u64,
}

impl SampleRange {
    pub fn end(&self) -> u64 {
        self.start + self.count
    }
}

/// One unit of work: trace `samples` for every pixel of `tile`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Unit {
    /// Position in the plan (0-based); batch-major.
    pub index: u32,
    pub tile: TileRect,
    pub samples: SampleRange,
}

/// Tiling and batching of a frame. Both fields are ≥ 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanShape {
    /// Tile edge, pixels.
    pub tile_size: u32,
    /// Samples per pixel per unit.
    pub batch_spp: u64,
}

/// Cuts a `width` × `height` frame at `spp` samples per pixel into units,
/// batch-major: every tile's first batch comes before any tile's second, so
/// a full-frame low-sample preview exists early. Edge tiles are clipped to
/// the frame; the last batch may be short. All arguments must be ≥ 1.
pub fn plan_units(width: u32, height: u32, spp: u64, shape: PlanShape) -> Vec<Unit> {
    assert!(width >= 1 && height >= 1 && spp >= 1 && shape.tile_size >= 1 && shape.batch_spp >= 1);
    let mut tiles = Vec::new();
    for y0 in (0..height).step_by(shape.tile_size as usize) {
        for x0 in (0..width).step_by(shape.tile_size as usize) {
            tiles.push(TileRect {
                x0,
                y0,
                width: shape.tile_size.min(width - x0),
                height: shape.tile_size.min(height - y0),
            });
        }
    }
    let mut units = Vec::new();
    let mut start = 0;
    while start < spp {
        let count = shape.batch_spp.min(spp - start);
        for tile in &tiles {
            let index = u32::try_from(units.len()).unwrap_or(u32::MAX);
            units.push(Unit { index, tile: *tile, samples: SampleRange { start, count } });
        }
        start += count;
    }
    units
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_covers_frame_and_samples_once() {
        let (w, h, spp) = (130, 70, 10);
        let units = plan_units(w, h, spp, PlanShape { tile_size: 64, batch_spp: 4 });
        // 3 × 2 tiles × 3 batches (4 + 4 + 2).
        assert_eq!(units.len(), 18);
        let mut coverage = vec![0u64; (w * h) as usize];
        for u in &units {
            for y in u.tile.y0..u.tile.y0 + u.tile.height {
                for x in u.tile.x0..u.tile.x0 + u.tile.width {
                    coverage[(y * w + x) as usize] += u.samples.count;
                }
            }
        }
        assert!(coverage.iter().all(|&c| c == spp));
        // Batch-major: the first 6 units are batch 0.
        assert!(units[..6].iter().all(|u| u.samples.start == 0));
        assert_eq!(units[17].samples, SampleRange { start: 8, count: 2 });
        assert!(units.iter().enumerate().all(|(i, u)| u.index as usize == i));
    }
}
