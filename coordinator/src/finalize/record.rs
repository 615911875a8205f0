//! `render.json`: the record of a finished render, written last so its presence marks the job done.

use super::{FinalReport, FinalizeError, output_error};
use crate::store::{JobStore, atomic_write, sync_outputs};
use std::path::Path;

/// Writes `render.json` (last, so its presence marks a finished job):
/// settings, scene, counts, dropped samples, exposure, energy curve and
/// whatever `extra` the caller adds (timings).
pub fn write_render_record(
    out: &Path,
    store: &JobStore,
    report: &FinalReport,
    extra: serde_json::Value,
) -> Result<(), FinalizeError> {
    let (_, units) = store.progress();
    let mut record = serde_json::json!({
        "job_id": store.job.id,
        "spec": store.job.spec,
        "shard_bins": store.shard_bins(),
        // The settings rendered (after an auto window): bin k covers
        // [t0 + k·dt, t0 + (k+1)·dt).
        "effective_settings": store.job.settings.spec(),
        "counts": {
            "units": units,
            "camera_paths": store.job.settings.width() as u64 * store.job.settings.height() as u64 * store.job.settings.spp(),
            "dropped_contributions": report.dropped_contributions,
        },
        "exposure": report.exposure,
        "auto_exposure": report.auto_exposure,
        "exposure_rule": report.exposure_rule,
        "exposure_stops": report.exposure_stops,
        "emitter_pixels": report.emitter_pixels,
        "steady_exposure": report.steady_exposure,
        "energy_curve": report.energy_curve,
        // Relative to the output folder, which may be fetched elsewhere.
        "video": report.video.as_deref().map(|v| v.strip_prefix(out).unwrap_or(v)),
        "movie_error": report.movie_error,
    });
    if let (Some(map), serde_json::Value::Object(more)) = (record.as_object_mut(), extra) {
        map.extend(more);
    }
    let text = serde_json::to_string_pretty(&record).map_err(|e| output_error(out, e))?;
    // Every output before it reaches the disk first, so a render.json that
    // survives a power failure names outputs that did too.
    sync_outputs(out)?;
    atomic_write(&out.join("render.json"), text.as_bytes())?;
    Ok(())
}
