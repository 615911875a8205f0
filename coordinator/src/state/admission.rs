//! Admission control: a job is refused, with the numbers and what to change, before anything is traced or stored if a unit, its finalisation or its store cannot fit.
//!
//! The same check for `lux render` and `POST /v1/jobs` ([`super::Coordinator::submit`]
//! calls it); the arithmetic is `lux_common::budget`'s.

use crate::job::JobSpec;
use lux_common::budget::{JobRequirements, human_bytes};
use lux_common::scene::AssetResolver;
use std::path::Path;

/// The limits a job is admitted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AdmissionLimits {
    /// Memory one unit may need in a worker (and the coordinator, which decodes its chunk).
    pub unit_memory_budget_bytes: u64,
    /// Memory of one full-frame shard (the coordinator's finalisation).
    pub shard_budget_bytes: u64,
}

/// Refuses `spec` if it cannot run within `limits`, or if its store (the
/// accumulators) needs more than the free space of the disk holding
/// `data_dir` (space other queued jobs will still use is not reserved).
/// Outputs are not counted against it: they are written last, and if they do
/// not fit, finalisation fails with the reason and leaves the store whole to
/// finalise again once space is freed. Invalid specs pass here and are
/// refused by validation with their own message; `assets` reads the job's
/// meshes, so a mesh scene is measured like any other.
pub fn admit(
    spec: &JobSpec,
    limits: &AdmissionLimits,
    data_dir: &Path,
    assets: &dyn AssetResolver,
) -> Result<(), String> {
    let Ok(valid) = spec.validate_with(assets) else { return Ok(()) };
    let needs = JobRequirements::of(&valid, limits.shard_budget_bytes);
    let bins = valid.settings.bins().count();
    let mut problems = Vec::new();
    if needs.unit_memory_bytes > limits.unit_memory_budget_bytes {
        let fix = match JobRequirements::largest_tile_within(limits.unit_memory_budget_bytes, bins) {
            Some(tile) => format!("use --tile {tile} (\"tile\": {tile}) or smaller, or fewer bins"),
            None => "even a 1-pixel tile does not fit: use fewer bins".to_string(),
        };
        problems.push(format!(
            "a unit needs {} of memory ({}-pixel tile × {bins} bins × 3 × 8 bytes = {} of histogram, and its chunk \
             buffers), over the per-unit budget of {}: {fix}",
            human_bytes(needs.unit_memory_bytes),
            needs.tile_pixels,
            human_bytes(needs.histogram_bytes),
            human_bytes(limits.unit_memory_budget_bytes),
        ));
    }
    if needs.finalize_memory_bytes > limits.shard_budget_bytes {
        problems.push(format!(
            "finalisation needs {} of memory for one full-frame shard of {} bin(s), over the shard budget of {}: \
             use fewer pixels (or a larger `lux serve --shard-mib`)",
            human_bytes(needs.finalize_memory_bytes),
            needs.shard_bins,
            human_bytes(limits.shard_budget_bytes),
        ));
    }
    if let Some(free) = free_space(data_dir) {
        if needs.store_disk_bytes > free {
            problems.push(format!(
                "the store needs up to {} of disk for its accumulators and kept uploads (and the outputs up to {} more), but the data \
                 disk at {} has {} free: use fewer pixels or bins, or free space",
                human_bytes(needs.store_disk_bytes),
                human_bytes(needs.output_disk_bytes),
                data_dir.display(),
                human_bytes(free),
            ));
        }
    }
    if problems.is_empty() { Ok(()) } else { Err(format!("job refused: {}", problems.join("; "))) }
}

/// Free space for an unprivileged writer on the disk holding `dir` (or its
/// nearest existing ancestor: a local render's store may not exist yet).
fn free_space(dir: &Path) -> Option<u64> {
    dir.ancestors().find(|p| p.exists()).or(Some(Path::new("."))).and_then(|p| fs4::available_space(p).ok())
}

#[cfg(test)]
mod tests {
    use super::*;
    use lux_common::scene::NoAssets;

    /// Regression: admission validated without the job's meshes, so a mesh
    /// scene failed that validation and was waved through whatever its size.
    #[test]
    fn a_mesh_scene_is_measured_too() {
        let loaded =
            lux_common::scene_file::load(Path::new("../scenes/cornell-box.xml"), &Default::default()).expect("scene");
        let mut spec = JobSpec { scene: loaded.scene.clone(), ..JobSpec::default() };
        spec.settings.bins = 1_000_000;
        let e = admit(&spec, &LIMITS, Path::new("/"), &loaded.assets()).expect_err("too big");
        assert!(e.contains("a unit needs"), "{e}");
    }

    const LIMITS: AdmissionLimits =
        AdmissionLimits { unit_memory_budget_bytes: 1 << 30, shard_budget_bytes: 256 << 20 };

    #[test]
    fn a_million_bins_is_refused_with_the_numbers_and_the_tile_that_fits() {
        let mut spec = JobSpec::default();
        (spec.settings.width, spec.settings.height, spec.settings.bins) = (128, 128, 1_000_000);
        let e = admit(&spec, &LIMITS, Path::new("/"), &NoAssets).expect_err("refused");
        assert!(e.contains("a unit needs 183.1 GiB of memory (4096-pixel tile × 1000000 bins"), "{e}");
        assert!(e.contains("per-unit budget of 1.0 GiB: use --tile 4"), "{e}");
        spec.settings.bins = 200;
        admit(&spec, &LIMITS, Path::new("/"), &NoAssets).expect("a small job is admitted");
    }

    #[test]
    fn a_65536_square_frame_is_refused_for_its_disk_and_its_shard() {
        let mut spec = JobSpec::default();
        (spec.settings.width, spec.settings.height) = (65536, 65536);
        let e = admit(&spec, &LIMITS, Path::new("/"), &NoAssets).expect_err("refused");
        assert!(
            e.contains(
                "the store needs up to 28.1 TiB of disk for its accumulators and kept uploads (and the outputs up to \
                 11.8 TiB"
            ),
            "{e}"
        );
        assert!(e.contains("finalisation needs 96.0 GiB"), "{e}");
    }
}
