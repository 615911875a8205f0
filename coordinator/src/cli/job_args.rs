//! The flags that describe a job (scene, settings, tiling), shared by `lux render` and `lux submit`.
//!
//! Every default comes from the settings types' `Default`, so `--help`, the
//! JSON API and the library agree.

use anyhow::Context;
use clap::Args;
use lux_common::estimator::Estimator;
use lux_common::job::JobSpec;
use lux_common::sampler::Sampler;
use lux_common::scene::{SceneSpec, gilded_room_spec};
use lux_common::settings::{PulseShape, RenderSettingsSpec};
use std::path::PathBuf;

fn settings() -> RenderSettingsSpec {
    RenderSettingsSpec::default()
}

fn job() -> JobSpec {
    JobSpec::default()
}

/// What to render. Every flag can also be set by the environment variable named in brackets.
#[derive(Debug, Clone, Args)]
pub struct JobArgs {
    /// Scene file (JSON); the built-in gilded room when absent.
    #[arg(long, env = "LUX_SCENE")]
    pub scene: Option<PathBuf>,
    /// Image width, pixels.
    #[arg(long, env = "LUX_WIDTH", default_value_t = settings().width)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, env = "LUX_HEIGHT", default_value_t = settings().height)]
    pub height: u32,
    /// Samples (camera paths) per pixel.
    #[arg(long, env = "LUX_SPP", default_value_t = settings().spp)]
    pub spp: u64,
    /// Number of time bins (frames of the movie).
    #[arg(long, env = "LUX_BINS", default_value_t = settings().bins)]
    pub bins: u32,
    /// Width of one time bin, picoseconds.
    #[arg(long = "dt-ps", env = "LUX_DT_PS", default_value_t = settings().dt_ps)]
    pub dt_ps: f64,
    /// Start of bin 0, picoseconds after the pulse centre leaves the emitter.
    #[arg(long = "t0-ps", env = "LUX_T0_PS", default_value_t = settings().t0_ps, allow_negative_numbers = true)]
    pub t0_ps: f64,
    /// Pulse standard deviation, picoseconds (0: a delta pulse).
    #[arg(long = "sigma-ps", env = "LUX_SIGMA_PS", default_value_t = settings().sigma_ps)]
    pub sigma_ps: f64,
    /// Pulse profile.
    #[arg(long, env = "LUX_PULSE", value_enum, default_value_t = settings().pulse.into())]
    pub pulse: PulseArg,
    /// Estimator: next-event estimation with MIS, or brute force.
    #[arg(long, env = "LUX_ESTIMATOR", value_enum, default_value_t = settings().estimator.into())]
    pub estimator: EstimatorArg,
    /// Maximum path segments from the camera (max_depth − 1 bounces).
    #[arg(long = "max-depth", env = "LUX_MAX_DEPTH", default_value_t = settings().max_depth)]
    pub max_depth: u32,
    /// Tile edge, pixels.
    #[arg(long, env = "LUX_TILE", default_value_t = job().tile)]
    pub tile: u32,
    /// Samples per pixel per unit of work (default: all of them).
    #[arg(long = "batch-spp", env = "LUX_BATCH_SPP")]
    pub batch_spp: Option<u64>,
    /// Seed of the sample streams.
    #[arg(long, env = "LUX_SEED", default_value_t = settings().seed)]
    pub seed: u64,
    /// Drop the leading bins no light can reach (bin 0 moves to the earliest
    /// possible arrival; the window's end stays).
    #[arg(long = "auto-window", env = "LUX_AUTO_WINDOW")]
    pub auto_window: bool,
    /// Sample sequence: Owen-scrambled Sobol points, or independent random numbers.
    #[arg(long, env = "LUX_SAMPLER", value_enum, default_value_t = settings().sampler.into())]
    pub sampler: SamplerArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PulseArg {
    Gaussian,
    Delta,
    Box,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EstimatorArg {
    Nee,
    Brute,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SamplerArg {
    Independent,
    Sobol,
}

impl From<PulseShape> for PulseArg {
    fn from(shape: PulseShape) -> PulseArg {
        match shape {
            PulseShape::Gaussian => PulseArg::Gaussian,
            PulseShape::Delta => PulseArg::Delta,
            PulseShape::Box => PulseArg::Box,
        }
    }
}

impl From<PulseArg> for PulseShape {
    fn from(arg: PulseArg) -> PulseShape {
        match arg {
            PulseArg::Gaussian => PulseShape::Gaussian,
            PulseArg::Delta => PulseShape::Delta,
            PulseArg::Box => PulseShape::Box,
        }
    }
}

impl From<Estimator> for EstimatorArg {
    fn from(e: Estimator) -> EstimatorArg {
        match e {
            Estimator::Nee => EstimatorArg::Nee,
            Estimator::Brute => EstimatorArg::Brute,
        }
    }
}

impl From<EstimatorArg> for Estimator {
    fn from(arg: EstimatorArg) -> Estimator {
        match arg {
            EstimatorArg::Nee => Estimator::Nee,
            EstimatorArg::Brute => Estimator::Brute,
        }
    }
}

impl From<Sampler> for SamplerArg {
    fn from(s: Sampler) -> SamplerArg {
        match s {
            Sampler::Independent => SamplerArg::Independent,
            Sampler::Sobol => SamplerArg::Sobol,
        }
    }
}

impl From<SamplerArg> for Sampler {
    fn from(arg: SamplerArg) -> Sampler {
        match arg {
            SamplerArg::Independent => Sampler::Independent,
            SamplerArg::Sobol => Sampler::Sobol,
        }
    }
}

impl JobArgs {
    /// The validated job these flags describe.
    pub fn to_spec(&self) -> anyhow::Result<JobSpec> {
        let scene = match &self.scene {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).with_context(|| format!("reading scene {}", path.display()))?;
                let scene = SceneSpec::parse(&text).with_context(|| format!("scene {}", path.display()))?;
                scene.spec().clone()
            }
            None => gilded_room_spec(),
        };
        let settings = RenderSettingsSpec {
            width: self.width,
            height: self.height,
            spp: self.spp,
            bins: self.bins,
            dt_ps: self.dt_ps,
            t0_ps: self.t0_ps,
            sigma_ps: self.sigma_ps,
            pulse: self.pulse.into(),
            estimator: self.estimator.into(),
            max_depth: self.max_depth,
            seed: self.seed,
            auto_window: self.auto_window,
            sampler: self.sampler.into(),
        };
        let spec = JobSpec { scene, settings, tile: self.tile, batch_spp: self.batch_spp };
        spec.validate().map_err(|e| anyhow::anyhow!("invalid job: {e}"))?;
        Ok(spec)
    }
}
