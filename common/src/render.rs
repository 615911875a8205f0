//! Rendering one unit: every pixel of a tile, a range of samples each, on all cores.

use crate::camera::Camera;
use crate::estimator::PathSettings;
use crate::filter::PixelFilter;
use crate::histogram::TileHistogram;
use crate::integrator::trace_path;
use crate::isa::Isa;
use crate::job::{TileRect, Unit};
use crate::pulse::arrival_s;
use crate::pulse_kernel::DepositKernel;
use crate::sampler::{PixelStreams, SampleStream};
use crate::scene::Scene;
use crate::settings::RenderSettings;
use rayon::prelude::*;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error("unit {unit}: tile {tile:?} is not inside the {width}×{height} frame")]
    TileOutsideFrame { unit: u32, tile: TileRect, width: u32, height: u32 },
    #[error("unit {unit}: samples {start}..{end} exceed the job's {spp} samples per pixel")]
    SamplesOutOfRange { unit: u32, start: u64, end: u64, spp: u64 },
    #[error("unit {unit}: {source}")]
    OutOfMemory { unit: u32, source: crate::histogram::HistogramAllocError },
}

fn check_unit(settings: &RenderSettings, unit: &Unit) -> Result<(), RenderError> {
    let t = unit.tile;
    let (w, h) = (settings.width(), settings.height());
    if t.width == 0
        || t.height == 0
        || t.x0 as u64 + t.width as u64 > w as u64
        || t.y0 as u64 + t.height as u64 > h as u64
    {
        return Err(RenderError::TileOutsideFrame { unit: unit.index, tile: t, width: w, height: h });
    }
    let s = unit.samples;
    if s.count == 0 || s.start.checked_add(s.count).is_none_or(|end| end > settings.spp()) {
        return Err(RenderError::SamplesOutOfRange {
            unit: unit.index,
            start: s.start,
            end: s.start.saturating_add(s.count),
            spp: settings.spp(),
        });
    }
    Ok(())
}

/// Traces `unit` and returns its tile histogram (sums, not means). Rows of
/// the tile run in parallel on rayon's pool; each pixel's samples run in
/// order, so the result is bit-identical whatever the thread count (and
/// whatever the instruction set: [`Isa::best`] picks it).
pub fn render_unit(scene: &Scene, settings: &RenderSettings, unit: &Unit) -> Result<TileHistogram, RenderError> {
    render_unit_on(scene, settings, unit, Isa::best())
}

/// [`render_unit`] with the tracer's loop run as `isa` (tests and benchmarks compare them).
pub fn render_unit_on(
    scene: &Scene,
    settings: &RenderSettings,
    unit: &Unit,
    isa: Isa,
) -> Result<TileHistogram, RenderError> {
    render_unit_into(scene, settings, unit, isa, TileHistogram::unallocated())
}

/// [`render_unit`] in the memory of `recycled`, the histogram of a unit
/// the caller is done with (of any tile; [`TileHistogram::reset`]): the
/// same histogram, bit for bit, without faulting in fresh pages for it.
pub fn render_unit_reusing(
    scene: &Scene,
    settings: &RenderSettings,
    unit: &Unit,
    recycled: TileHistogram,
) -> Result<TileHistogram, RenderError> {
    render_unit_into(scene, settings, unit, Isa::best(), recycled)
}

/// Traces `units` as [`render_unit`] does, units in parallel, each thread
/// into one histogram it reuses, and drops the sums; the deposit kernel is
/// built once for all of them. What the time estimate's pilot times. Its units are single pixels, and building the kernel
/// (hundreds of `erfc` calls) and a histogram per unit had cost a fifth
/// (NEE) to a half (brute force) as much as tracing their paths, so the
/// estimate came out long (README, "How long a job will take").
pub fn trace_units_for_timing(scene: &Scene, settings: &RenderSettings, units: &[Unit]) -> Result<(), RenderError> {
    let kernel = DepositKernel::new(*settings.pulse(), *settings.bins());
    let isa = Isa::best();
    units.par_iter().try_for_each_init(TileHistogram::unallocated, |hist, unit| {
        let memory = std::mem::replace(hist, TileHistogram::unallocated());
        *hist = render_unit_with(scene, settings, unit, isa, memory, &kernel)?;
        Ok(())
    })
}

fn render_unit_into(
    scene: &Scene,
    settings: &RenderSettings,
    unit: &Unit,
    isa: Isa,
    hist: TileHistogram,
) -> Result<TileHistogram, RenderError> {
    // Built once per unit: a few hundred erfc calls.
    let kernel = DepositKernel::new(*settings.pulse(), *settings.bins());
    render_unit_with(scene, settings, unit, isa, hist, &kernel)
}

/// The tracer: `unit` into `hist`'s memory with the deposit kernel of `settings`.
fn render_unit_with(
    scene: &Scene,
    settings: &RenderSettings,
    unit: &Unit,
    isa: Isa,
    mut hist: TileHistogram,
    kernel: &DepositKernel,
) -> Result<TileHistogram, RenderError> {
    check_unit(settings, unit)?;
    let tile = unit.tile;
    let camera = scene.camera(settings.width() as f64 / settings.height() as f64);
    hist.reset(tile, settings.bins().count())
        .map_err(|source| RenderError::OutOfMemory { unit: unit.index, source })?;
    let row_len = tile.width as usize * hist.pixel_stride();
    let stride = hist.pixel_stride();
    let dropped: u64 = hist
        .data_mut()
        .par_chunks_mut(row_len)
        .enumerate()
        .map(|(row, data)| {
            isa.run(
                #[inline(always)]
                || {
                    let mut dropped = 0u64;
                    for (col, px) in data.chunks_exact_mut(stride).enumerate() {
                        dropped += trace_pixel(
                            scene,
                            &camera,
                            settings,
                            settings.path(),
                            unit,
                            tile.x0 + col as u32,
                            tile.y0 + row as u32,
                            #[inline(always)]
                            |length_m, radiance| kernel.deposit(arrival_s(length_m), radiance, px),
                        );
                    }
                    dropped
                },
            )
        })
        .sum();
    hist.dropped = dropped;
    Ok(hist)
}

/// Steady-state sums of one unit, per pixel RGB (row-major in the tile):
/// the same paths as [`render_unit`] with no time binning. The reference
/// for energy conservation and for the steady images.
pub fn render_unit_steady(scene: &Scene, settings: &RenderSettings, unit: &Unit) -> Result<Vec<[f64; 3]>, RenderError> {
    check_unit(settings, unit)?;
    let tile = unit.tile;
    let camera = scene.camera(settings.width() as f64 / settings.height() as f64);
    let mut out = vec![[0.0; 3]; tile.pixel_count()];
    // Every path to its end: light after the window counts here.
    let path = PathSettings { horizon_m: f64::INFINITY, ..*settings.path() };
    out.par_chunks_mut(tile.width as usize).enumerate().for_each(|(row, data)| {
        for (col, px) in data.iter_mut().enumerate() {
            let (x, y) = (tile.x0 + col as u32, tile.y0 + row as u32);
            trace_pixel(scene, &camera, settings, &path, unit, x, y, |_, radiance| {
                px[0] += radiance.x;
                px[1] += radiance.y;
                px[2] += radiance.z;
            });
        }
    });
    Ok(out)
}

/// All of the unit's samples of frame pixel (x, y), their paths bounded by
/// `path`; returns the dropped count.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn trace_pixel(
    scene: &Scene,
    camera: &Camera,
    settings: &RenderSettings,
    path: &PathSettings,
    unit: &Unit,
    x: u32,
    y: u32,
    mut deposit: impl FnMut(f64, glam::DVec3),
) -> u64 {
    let (w, h) = (settings.width() as f64, settings.height() as f64);
    let pixel_index = y as u64 * settings.width() as u64 + x as u64;
    let mut dropped = 0;
    let streams = PixelStreams::new(settings.sampler(), settings.seed(), pixel_index);
    for sample in unit.samples.start..unit.samples.end() {
        let mut stream = SampleStream::of_pixel(&streams, sample);
        let jitter = stream.next_2d();
        let ray = match scene.pixel_filter() {
            PixelFilter::Box {} => camera.ray((x as f64 + jitter.x) / w, (y as f64 + jitter.y) / h),
            filter => {
                // The sample still belongs to pixel (x, y), wherever its offset lands.
                let offset = filter.sample_offset(jitter);
                camera.ray((x as f64 + 0.5 + offset.x) / w, (y as f64 + 0.5 + offset.y) / h)
            }
        };
        dropped += trace_path(
            scene,
            ray,
            &mut stream,
            path,
            // Not `&mut deposit`: called through `&mut F`, the deposit stayed out of line.
            #[allow(clippy::redundant_closure)]
            #[inline(always)]
            |length_m, radiance| deposit(length_m, radiance),
        )
        .dropped as u64;
    }
    dropped
}
