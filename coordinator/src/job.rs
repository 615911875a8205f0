//! Jobs: what a user asks for (scene + settings + plan shape), validated, with a content-hashed id.

use lux_common::job::{PlanShape, Unit, plan_units};
use lux_common::scene::{Scene, SceneError, SceneSpec, gilded_room_spec};
use lux_common::settings::{RenderSettings, RenderSettingsSpec, SettingsError};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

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

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JobError {
    #[error("scene: {0}")]
    Scene(#[from] SceneError),
    #[error("settings.{0}")]
    Settings(#[from] SettingsError),
    #[error("tile: must be in 1..=4096 pixels, got {0}")]
    Tile(u32),
    #[error("batch_spp: must be in 1..=spp ({spp}), got {got}")]
    Batch { got: u64, spp: u64 },
    #[error("the job has {0} units; at most {MAX_UNITS} are allowed (use a larger tile or batch)")]
    TooManyUnits(u64),
}

/// Most units one job may have (the plan is held in memory).
pub const MAX_UNITS: u64 = 4_000_000;

/// A validated job. Its id is a hash of its spec, so the same request twice
/// names the same job.
#[derive(Debug, Clone)]
pub struct Job {
    pub id: String,
    pub spec: JobSpec,
    pub scene: Scene,
    pub settings: RenderSettings,
    pub plan: PlanShape,
}

impl JobSpec {
    pub fn validate(&self) -> Result<Job, JobError> {
        let scene = self.scene.validate()?;
        let settings = self.settings.validate()?;
        if self.tile == 0 || self.tile > 4096 {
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
        let canonical = serde_json::to_vec(self).expect("a job spec always serialises");
        let digest = Sha256::digest(&canonical);
        let id = digest.iter().take(8).map(|b| format!("{b:02x}")).collect::<String>();
        Ok(Job { id, spec: self.clone(), scene, settings, plan: PlanShape { tile_size: self.tile, batch_spp } })
    }
}

impl Job {
    pub fn units(&self) -> Vec<Unit> {
        plan_units(self.settings.width(), self.settings.height(), self.settings.spp(), self.plan)
    }

    /// Number of tiles (units per batch).
    pub fn tile_count(&self) -> u32 {
        let t = self.plan.tile_size;
        self.settings.width().div_ceil(t) * self.settings.height().div_ceil(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_spec_same_id() {
        let a = JobSpec::default().validate().expect("valid");
        let b = JobSpec::default().validate().expect("valid");
        assert_eq!(a.id, b.id);
        let mut other = JobSpec::default();
        other.settings.seed = 2;
        assert_ne!(a.id, other.validate().expect("valid").id);
    }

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
}
