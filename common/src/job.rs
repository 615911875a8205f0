//! Jobs and units of work: what a user asks for, and the planner that cuts a frame into tiles × sample ranges.

use crate::scene::{AssetResolver, NoAssets, Scene, SceneError, SceneSpec, gilded_room_spec};
use crate::settings::{RenderSettings, RenderSettingsSpec, SettingsError};
use serde::{Deserialize, Serialize};

/// A job as submitted: the scene (the gilded room when absent), the render
/// settings, and how to cut the frame into units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    #[serde(default = "gilded_room_spec")]
    pub scene: SceneSpec,
    #[serde(default)]
    pub settings: RenderSettingsSpec,
    /// Tile edge, pixels.
    #[serde(default = "default_tile")]
    pub tile: u32,
    /// Samples per pixel per unit; absent means the whole spp in one batch.
    #[serde(default)]
    pub batch_spp: Option<u64>,
}

fn default_tile() -> u32 {
    64
}

impl Default for JobSpec {
    fn default() -> Self {
        JobSpec {
            scene: gilded_room_spec(),
            settings: RenderSettingsSpec::default(),
            tile: default_tile(),
            batch_spp: None,
        }
    }
}

/// Why a job spec was rejected; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JobError {
    #[error("scene: {0}")]
    Scene(#[from] SceneError),
    #[error("settings.{0}")]
    Settings(#[from] SettingsError),
    #[error("tile: must be in 1..={MAX_TILE} pixels, got {0}")]
    Tile(u32),
    #[error("batch_spp: must be in 1..=spp ({spp}), got {got}")]
    Batch { got: u64, spp: u64 },
    #[error("the job has {0} units; at most {MAX_UNITS} are allowed (use a larger tile or batch)")]
    TooManyUnits(u64),
    #[error("settings.auto_window: no light can arrive inside the window (the earliest arrival is {earliest_ns} ns)")]
    EmptyWindow { earliest_ns: f64 },
}

/// Most units one job may have (the plan is held in memory).
pub const MAX_UNITS: u64 = 4_000_000;
/// Largest accepted tile edge, pixels.
pub const MAX_TILE: u32 = 4096;

/// A job spec validated into the types the renderer uses.
#[derive(Debug, Clone)]
pub struct ValidJob {
    pub scene: Scene,
    pub settings: RenderSettings,
    pub plan: PlanShape,
}

impl JobSpec {
    /// Validates a job whose scene has no meshes.
    pub fn validate(&self) -> Result<ValidJob, JobError> {
        self.validate_with(&NoAssets)
    }

    /// Validates, reading the scene's meshes through `assets`.
    pub fn validate_with(&self, assets: &dyn AssetResolver) -> Result<ValidJob, JobError> {
        let scene = self.scene.validate_with(assets)?;
        let mut settings = self.settings.validate()?;
        if self.settings.auto_window {
            let skip = settings.empty_leading_bins(scene.earliest_arrival_s());
            if skip >= settings.bins().count() {
                return Err(JobError::EmptyWindow { earliest_ns: scene.earliest_arrival_s() * 1e9 });
            }
            settings = settings.without_leading_bins(skip);
        }
        if self.tile == 0 || self.tile > MAX_TILE {
            return Err(JobError::Tile(self.tile));
        }
        let spp = settings.spp();
        let batch_spp = self.batch_spp.unwrap_or(spp);
        if batch_spp == 0 || batch_spp > spp {
            return Err(JobError::Batch { got: batch_spp, spp });
        }
        let tiles = (settings.width() as u64).div_ceil(self.tile as u64)
            * (settings.height() as u64).div_ceil(self.tile as u64);
        let units = tiles * spp.div_ceil(batch_spp);
        if units > MAX_UNITS {
            return Err(JobError::TooManyUnits(units));
        }
        Ok(ValidJob { scene, settings, plan: PlanShape { tile_size: self.tile, batch_spp } })
    }
}

impl ValidJob {
    pub fn units(&self) -> Vec<Unit> {
        plan_units(self.settings.width(), self.settings.height(), self.settings.spp(), self.plan)
    }

    /// Number of tiles (units per batch).
    pub fn tile_count(&self) -> u32 {
        let t = self.plan.tile_size;
        self.settings.width().div_ceil(t) * self.settings.height().div_ceil(t)
    }
}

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
    fn bad_plan_is_named() {
        let e = JobSpec { tile: 0, ..Default::default() }.validate().expect_err("tile");
        assert!(e.to_string().starts_with("tile:"), "{e}");
        let e = JobSpec { batch_spp: Some(0), ..Default::default() }.validate().expect_err("batch");
        assert!(e.to_string().starts_with("batch_spp:"), "{e}");
        let mut s = JobSpec::default();
        s.settings.width = 0;
        let e = s.validate().expect_err("width");
        assert!(e.to_string().starts_with("settings.width:"), "{e}");
    }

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
