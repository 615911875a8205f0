//! The flags that describe a job (scene, settings, tiling), shared by `lux render` and `lux submit`.
//!
//! Every default comes from the settings types' `Default`, so `--help`, the
//! JSON API and the library agree.

use anyhow::Context;
use clap::parser::ValueSource;
use clap::{ArgMatches, Args};
use lux_common::estimator::Estimator;
use lux_common::job::JobSpec;
use lux_common::sampler::Sampler;
use lux_common::scene::{AssetResolver, FsAssets, NoAssets, gilded_room_spec};
use lux_common::scene_file;
use lux_common::settings::{PulseShape, RenderSettingsSpec};
use std::collections::BTreeMap;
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
    /// Scene file: our JSON, or a Mitsuba 3 XML scene (its film, sampler and
    /// integrator settings are the defaults; flags given here override them).
    /// The built-in gilded room when absent.
    #[arg(long, env = "LUX_SCENE")]
    pub scene: Option<PathBuf>,
    /// A Mitsuba scene parameter, `name=value`, overriding its `<default>` (repeatable).
    #[arg(short = 'D', long = "define", value_name = "NAME=VALUE", value_parser = parse_define)]
    pub define: Vec<(String, String)>,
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
    /// Estimator: next-event estimation with MIS (nee), NEE with light-vertex connections (connect), or brute force.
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
    /// Stops added to the movie's automatic exposure (+1: twice as bright;
    /// render.json names the automatic rule and its value).
    #[arg(long = "exposure", value_name = "STOPS", env = "LUX_EXPOSURE", default_value_t = settings().exposure_stops,
          allow_negative_numbers = true)]
    pub exposure_stops: f64,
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
    Connect,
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
            Estimator::Connect => EstimatorArg::Connect,
            Estimator::Brute => EstimatorArg::Brute,
        }
    }
}

impl From<EstimatorArg> for Estimator {
    fn from(arg: EstimatorArg) -> Estimator {
        match arg {
            EstimatorArg::Nee => Estimator::Nee,
            EstimatorArg::Connect => Estimator::Connect,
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

fn parse_define(text: &str) -> Result<(String, String), String> {
    match text.split_once('=') {
        Some((name, value)) if !name.is_empty() => Ok((name.to_string(), value.to_string())),
        _ => Err(format!("{text:?} is not NAME=VALUE")),
    }
}

/// A job ready to submit or render: its spec and where its mesh files are read from.
#[derive(Debug)]
pub struct PreparedJob {
    pub spec: JobSpec,
    /// The scene file's folder (mesh paths are relative to it); none for the built-in scene.
    pub assets: Option<FsAssets>,
}

impl PreparedJob {
    /// Reads mesh files from the scene's folder, verified by hash.
    pub fn resolver(&self) -> &dyn AssetResolver {
        match &self.assets {
            Some(fs) => fs,
            None => &NoAssets,
        }
    }
}

impl JobArgs {
    /// The validated job these flags describe. A flag the user gave (on the
    /// command line or in its environment variable) wins over the scene
    /// file's settings, which win over the built-in defaults; `matches` tells
    /// which flags were given.
    pub fn prepare(&self, matches: &ArgMatches) -> anyhow::Result<PreparedJob> {
        let given =
            |id: &str| matches!(matches.value_source(id), Some(ValueSource::CommandLine | ValueSource::EnvVariable));
        let (scene, mut settings, assets) = match &self.scene {
            Some(path) => {
                let defines: BTreeMap<String, String> = self.define.iter().cloned().collect();
                let loaded = scene_file::load(path, &defines).with_context(|| format!("scene {}", path.display()))?;
                for warning in &loaded.warnings {
                    eprintln!("warning: {warning}");
                }
                let settings = loaded.defaults.apply_to(&RenderSettingsSpec::default());
                let assets = loaded.assets();
                (loaded.scene, settings, Some(assets))
            }
            None => (gilded_room_spec(), RenderSettingsSpec::default(), None),
        };
        macro_rules! flag {
            ($($field:ident $(=> $convert:expr)?),*) => {$(
                if given(stringify!($field)) {
                    settings.$field = flag!(@value self.$field $(, $convert)?);
                }
            )*};
            (@value $v:expr) => { $v };
            (@value $v:expr, $convert:expr) => { $convert($v) };
        }
        flag!(width, height, spp, bins, dt_ps, t0_ps, sigma_ps, max_depth, seed, auto_window, exposure_stops);
        flag!(pulse => PulseShape::from, estimator => Estimator::from, sampler => Sampler::from);
        let spec = JobSpec { scene, settings, tile: self.tile, batch_spp: self.batch_spp };
        let prepared = PreparedJob { spec, assets };
        prepared.spec.validate_with(prepared.resolver()).map_err(|e| anyhow::anyhow!("invalid job: {e}"))?;
        Ok(prepared)
    }
}
