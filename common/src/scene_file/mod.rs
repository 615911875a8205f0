//! Scene files: one entry point, [`load`], for our JSON and for Mitsuba 3
//! XML, returning the scene and the render settings the file implies.
//!
//! The file's settings are defaults: every field of [`SettingsFromFile`] is
//! optional, and a caller applies its own flags over them.

mod mitsuba;

use crate::scene::{FsAssets, SceneError, SceneSpec};
use crate::settings::{PulseShape, RenderSettingsSpec};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use mitsuba::parse as parse_mitsuba;

/// Render settings a scene file states (Mitsuba's film, sampler and
/// integrator); `None` where it states nothing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SettingsFromFile {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub spp: Option<u64>,
    pub bins: Option<u32>,
    pub dt_ps: Option<f64>,
    pub t0_ps: Option<f64>,
    /// A transient film's box bins: a delta pulse (σ = 0).
    pub pulse: Option<PulseShape>,
    pub sigma_ps: Option<f64>,
    pub max_depth: Option<u32>,
    /// Mitsuba's rr_depth − 1. It changes the noise, not the expected image;
    /// [`RenderSettingsSpec`] has no field for it yet, so
    /// [`SettingsFromFile::apply_to`] does not apply it.
    pub russian_roulette_after: Option<u32>,
    pub seed: Option<u64>,
}

impl SettingsFromFile {
    /// `base` with every field this file states replaced: call it on the
    /// program's defaults, then apply the command line's explicit flags.
    pub fn apply_to(&self, base: &RenderSettingsSpec) -> RenderSettingsSpec {
        let mut s = base.clone();
        if let Some(v) = self.width {
            s.width = v;
        }
        if let Some(v) = self.height {
            s.height = v;
        }
        if let Some(v) = self.spp {
            s.spp = v;
        }
        if let Some(v) = self.bins {
            s.bins = v;
        }
        if let Some(v) = self.dt_ps {
            s.dt_ps = v;
        }
        if let Some(v) = self.t0_ps {
            s.t0_ps = v;
        }
        if let Some(v) = self.pulse {
            s.pulse = v;
        }
        if let Some(v) = self.sigma_ps {
            s.sigma_ps = v;
        }
        if let Some(v) = self.max_depth {
            s.max_depth = v;
        }
        if let Some(v) = self.seed {
            s.seed = v;
        }
        s
    }
}

/// A scene file read: the scene (validate it with [`LoadedScene::assets`]),
/// the settings it implies, and warnings about what was ignored.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedScene {
    pub scene: SceneSpec,
    pub defaults: SettingsFromFile,
    /// The directory mesh paths are relative to.
    pub asset_root: PathBuf,
    /// Parameters that only name an output format, ignored (file:line: what).
    pub warnings: Vec<String>,
}

impl LoadedScene {
    /// Reads this scene's meshes from its directory.
    pub fn assets(&self) -> FsAssets {
        FsAssets { root: self.asset_root.clone() }
    }
}

/// Why a scene file could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneFileError {
    #[error("{file}: {reason}")]
    Io { file: String, reason: String },
    #[error("{file}: the extension must be .json or .xml")]
    UnknownFormat { file: String },
    #[error("{file}: {error}")]
    Json {
        file: String,
        #[source]
        error: SceneError,
    },
    #[error("{file}:{line}: {reason}")]
    Xml { file: String, line: u32, reason: String },
    /// Something the file asks for that this renderer does not do.
    #[error("{file}:{line}: <{element} type=\"{plugin}\">: {reason}")]
    Refused { file: String, line: u32, element: String, plugin: String, reason: String },
    #[error("{file}: the scene it describes is invalid: {error}")]
    Invalid {
        file: String,
        #[source]
        error: SceneError,
    },
}

/// Loads `path` (.json: our format; .xml: Mitsuba 3), with Mitsuba
/// `-D name=value` overrides in `defines` (unused for JSON). Meshes are
/// read (and hashed) from the file's directory; the scene is validated.
pub fn load(path: &Path, defines: &BTreeMap<String, String>) -> Result<LoadedScene, SceneFileError> {
    let file = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|e| SceneFileError::Io { file: file.clone(), reason: e.to_string() })?;
    let asset_root = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let extension = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let loaded = match extension.as_deref() {
        Some("json") => {
            let scene =
                SceneSpec::from_json(&text).map_err(|error| SceneFileError::Json { file: file.clone(), error })?;
            LoadedScene { scene, defaults: SettingsFromFile::default(), asset_root, warnings: Vec::new() }
        }
        Some("xml") => {
            let assets = FsAssets { root: asset_root.clone() };
            let mut loaded = parse_mitsuba(&text, &file, defines, &assets)?;
            loaded.asset_root = asset_root;
            loaded
        }
        _ => return Err(SceneFileError::UnknownFormat { file }),
    };
    loaded.scene.validate_with(&loaded.assets()).map_err(|error| SceneFileError::Invalid { file, error })?;
    Ok(loaded)
}
