//! How long a job will take to trace, said before it starts: a pilot trace of pixels spread over the frame, extrapolated per camera path.
//!
//! Why a pilot and not a formula: a path's cost depends on the scene (its
//! shapes and BVH, how often paths escape or end by Russian roulette), the
//! estimator and the number of bins a pulse deposit touches, none of which
//! a formula on the settings sees. The pilot traces the job's own paths
//! through the real `render_unit` (deposit included) for [`PILOT_PIXELS`]
//! pixels evenly spread in scan order, so bright and dark parts of the frame
//! are both sampled, [`PILOT_SAMPLES`] samples each, in rounds until it has
//! run [`PILOT_MIN_SECONDS`] (a shorter run is mostly thread start-up). What
//! it does not see: per-unit costs (histogram allocation, chunk encoding,
//! merging, which the local render overlaps with tracing) and finalisation.

use crate::job::{SampleRange, TileRect, Unit, ValidJob};
use crate::render::{RenderError, trace_units_for_timing};
use std::time::Instant;

/// Pixels one pilot round traces.
pub const PILOT_PIXELS: u64 = 128;
/// Samples per pixel in one pilot round (fewer when the job has fewer):
/// enough that a unit's fixed cost (its deposit kernel, its histogram) is
/// small next to its paths, as it is in a real tile.
pub const PILOT_SAMPLES: u64 = 64;
/// The pilot runs rounds until it has taken at least this long, seconds.
pub const PILOT_MIN_SECONDS: f64 = 0.2;
/// And at most this many rounds (a cap for very fast scenes).
pub const PILOT_MAX_ROUNDS: u32 = 64;
/// Nor more than this fraction of the job's own paths (after its first
/// round): the pilot's paths are not part of the render, so a small job
/// pays at most about this much for its estimate.
pub const PILOT_MAX_JOB_FRACTION: f64 = 0.01;

/// The pilot's measurement and what it predicts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceEstimate {
    /// Camera paths the pilot's timed rounds traced (every round but the
    /// first, a warm-up, when it ran more than one).
    pub pilot_paths: u64,
    /// Wall-clock seconds those rounds took.
    pub pilot_seconds: f64,
    /// Threads the pilot (and the render) ran on.
    pub threads: usize,
    /// Camera paths per second on `threads`.
    pub paths_per_second: f64,
    /// Camera paths the job still has to trace.
    pub paths: u64,
    /// Predicted wall-clock seconds of tracing on `threads`.
    pub seconds: f64,
    /// The same work in CPU-seconds (seconds × threads): what a cluster of
    /// workers of this speed spends in total.
    pub core_seconds: f64,
}

impl TraceEstimate {
    /// Extrapolates a pilot of `pilot_paths` in `pilot_seconds` on `threads` to `paths`.
    pub fn from_pilot(pilot_paths: u64, pilot_seconds: f64, threads: usize, paths: u64) -> TraceEstimate {
        let paths_per_second = pilot_paths as f64 / pilot_seconds.max(1e-9);
        let seconds = paths as f64 / paths_per_second.max(1e-9);
        TraceEstimate {
            pilot_paths,
            pilot_seconds,
            threads,
            paths_per_second,
            paths,
            seconds,
            core_seconds: seconds * threads as f64,
        }
    }

    /// One line with the figure and its basis, e.g. "estimated 1.6 min of
    /// tracing on 2 threads at 1.000 M paths/s (98.3 M paths; pilot of
    /// 204800 paths in 0.21 s), 0.055 core-hours".
    pub fn describe(&self) -> String {
        format!(
            "estimated {} of tracing on {} thread{} at {:.3} M paths/s ({:.1} M paths; pilot of {} paths in {:.2} s), \
             {:.3} core-hours",
            human_seconds(self.seconds),
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            self.paths_per_second / 1e6,
            self.paths as f64 / 1e6,
            self.pilot_paths,
            self.pilot_seconds,
            self.core_seconds / 3600.0
        )
    }
}

/// "42 s", "1.6 min", "3.2 h", "4.1 days".
pub fn human_seconds(s: f64) -> String {
    if s < 90.0 {
        format!("{s:.1} s")
    } else if s < 90.0 * 60.0 {
        format!("{:.1} min", s / 60.0)
    } else if s < 48.0 * 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else {
        format!("{:.1} days", s / 86400.0)
    }
}

/// The one-pixel units of pilot round `round`: [`PILOT_PIXELS`] pixels (or
/// every pixel of a smaller frame) evenly spaced in scan order, each with
/// up to [`PILOT_SAMPLES`] samples; later rounds take later samples.
pub fn pilot_units(job: &ValidJob, round: u32) -> Vec<Unit> {
    let (w, h) = (job.settings.width() as u64, job.settings.height() as u64);
    let pixels = w * h;
    let n = PILOT_PIXELS.min(pixels);
    let spp = job.settings.spp();
    let count = PILOT_SAMPLES.min(spp);
    let batches = spp / count;
    let start = (round as u64 % batches) * count;
    (0..n)
        .map(|i| {
            // The middle of the i-th of n equal stretches of the scan order.
            let p = ((2 * i + 1) * pixels) / (2 * n);
            Unit {
                index: i as u32,
                tile: TileRect { x0: (p % w) as u32, y0: (p / w) as u32, width: 1, height: 1 },
                samples: SampleRange { start, count },
            }
        })
        .collect()
}

/// Whether the pilot stops after a round: it has run long enough, or traced
/// its share of the job's `paths` (or all of them).
fn pilot_done(elapsed_s: f64, pilot_paths: u64, paths: u64) -> bool {
    elapsed_s >= PILOT_MIN_SECONDS || pilot_paths as f64 >= PILOT_MAX_JOB_FRACTION * paths as f64
}

/// Runs the pilot on rayon's pool and extrapolates it to `paths` camera paths.
pub fn estimate_trace(job: &ValidJob, paths: u64) -> Result<TraceEstimate, RenderError> {
    let started = Instant::now();
    let mut pilot_paths = 0u64;
    // After the first round: its paths and the time it took.
    let mut warm_up = None;
    for round in 0..PILOT_MAX_ROUNDS {
        let units = pilot_units(job, round);
        trace_units_for_timing(&job.scene, &job.settings, &units)?;
        pilot_paths += units.iter().map(|u| u.samples.count).sum::<u64>();
        let elapsed_s = started.elapsed().as_secs_f64();
        warm_up.get_or_insert((pilot_paths, elapsed_s));
        if pilot_done(elapsed_s, pilot_paths, paths) {
            break;
        }
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    // The first round also wakes the pool's threads and fills the caches:
    // with a short pilot (a small job's 1 %) it made the rate up to 1.6× too
    // slow. The rate comes from the later rounds when there are any.
    let (timed_paths, timed_s) = match warm_up {
        Some((first_paths, first_s)) if first_paths < pilot_paths => (pilot_paths - first_paths, elapsed_s - first_s),
        _ => (pilot_paths, elapsed_s),
    };
    Ok(TraceEstimate::from_pilot(timed_paths, timed_s, rayon::current_num_threads(), paths))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::JobSpec;

    fn job(width: u32, height: u32, spp: u64) -> ValidJob {
        let mut spec = JobSpec::default();
        spec.settings.width = width;
        spec.settings.height = height;
        spec.settings.spp = spp;
        spec.validate().expect("valid")
    }

    #[test]
    fn pilot_pixels_are_in_the_frame_distinct_and_cover_every_row_band() {
        let j = job(640, 480, 256);
        let units = pilot_units(&j, 0);
        assert_eq!(units.len() as u64, PILOT_PIXELS);
        let mut seen = std::collections::BTreeSet::new();
        for u in &units {
            assert!(u.tile.x0 < 640 && u.tile.y0 < 480, "{u:?}");
            assert_eq!(u.samples, SampleRange { start: 0, count: PILOT_SAMPLES });
            assert!(seen.insert((u.tile.x0, u.tile.y0)), "{u:?} twice");
        }
        // Every eighth of the frame's height has its share of the pilot.
        for band in 0..8 {
            let n = units.iter().filter(|u| u.tile.y0 / 60 == band).count();
            assert_eq!(n as u64, PILOT_PIXELS / 8, "band {band}");
        }
        assert_eq!(pilot_units(&j, 1)[0].samples.start, PILOT_SAMPLES, "a later round takes later samples");
        assert_eq!(pilot_units(&j, 4)[0].samples.start, 0, "and wraps at the job's spp");
    }

    #[test]
    fn a_tiny_job_pilots_every_pixel_with_its_own_spp() {
        let units = pilot_units(&job(4, 3, 2), 5);
        assert_eq!(units.len(), 12);
        assert!(units.iter().all(|u| u.samples == SampleRange { start: 0, count: 2 }));
        let j = job(4, 3, 2);
        let e = estimate_trace(&j, 24).expect("pilot");
        assert_eq!(e.pilot_paths, 24, "stops once it traced as many paths as the job: {e:?}");
    }

    /// Regression: the pilot took its 0.2 s even for a job whose tracing
    /// takes a second, a fifth of that render's fixed cost (and at 5 % of
    /// the job's paths, still 5–7 % of a 160 × 120 × 64 spp render's wall time).
    #[test]
    fn a_small_job_pilots_at_most_its_share_of_its_paths() {
        let paths = 160 * 120 * 64;
        let round = PILOT_PIXELS * PILOT_SAMPLES;
        assert!(!pilot_done(0.01, round, paths), "one round is 0.7 % of this job");
        assert!(pilot_done(0.01, 2 * round, paths), "two are 1.3 %");
        assert!(pilot_done(PILOT_MIN_SECONDS, round, 1000 * paths), "the time limit still holds");
        assert!(!pilot_done(0.01, 8 * round, 1000 * paths), "a big job pilots for the full time");
    }

    #[test]
    fn the_extrapolation_is_paths_over_the_pilot_rate() {
        let e = TraceEstimate::from_pilot(4096, 0.5, 2, 8192 * 1000);
        assert_eq!(e.paths_per_second, 8192.0);
        assert_eq!(e.seconds, 1000.0);
        assert_eq!(e.core_seconds, 2000.0);
        assert!(
            e.describe().starts_with("estimated 16.7 min of tracing on 2 threads at 0.008 M paths/s"),
            "{}",
            e.describe()
        );
        assert_eq!(human_seconds(42.0), "42.0 s");
        assert_eq!(human_seconds(3.0 * 86400.0), "3.0 days");
    }

    /// The pilot's tracing checks its units as `render_unit` does: one
    /// outside the frame is refused, not traced out of bounds.
    #[test]
    fn the_pilot_refuses_a_unit_outside_the_frame() {
        let j = job(16, 12, 4);
        let mut units = pilot_units(&j, 0);
        assert_eq!(trace_units_for_timing(&j.scene, &j.settings, &units), Ok(()));
        units[3].tile.x0 = 16;
        let err = trace_units_for_timing(&j.scene, &j.settings, &units).expect_err("outside the frame");
        assert!(matches!(err, RenderError::TileOutsideFrame { .. }), "{err}");
    }
}
