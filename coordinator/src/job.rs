//! Jobs in the coordinator: a validated spec with its content-hashed id.

pub use lux_common::job::{JobError, JobSpec};
use lux_common::job::{PlanShape, Unit, ValidJob};
use lux_common::scene::{AssetResolver, NoAssets, Scene};
use lux_common::settings::RenderSettings;
use sha2::{Digest, Sha256};

/// A validated job. Its id is a hash of its spec, so the same request twice
/// names the same job.
#[derive(Debug, Clone)]
pub struct Job {
    pub id: String,
    pub spec: JobSpec,
    pub scene: Scene,
    pub settings: RenderSettings,
    pub plan: PlanShape,
    valid: ValidJob,
}

impl Job {
    /// A job whose scene has no mesh files (a mesh is refused, naming its file).
    pub fn new(spec: &JobSpec) -> Result<Job, JobError> {
        Job::with_assets(spec, &NoAssets)
    }

    /// A job whose mesh files are read through `assets`.
    pub fn with_assets(spec: &JobSpec, assets: &dyn AssetResolver) -> Result<Job, JobError> {
        let valid = spec.validate_with(assets)?;
        let id = Job::id_of(spec);
        refuse_darkness(&valid.scene)?;
        Ok(Job {
            id,
            spec: spec.clone(),
            scene: valid.scene.clone(),
            settings: valid.settings.clone(),
            plan: valid.plan,
            valid,
        })
    }

    /// The id a spec has: a hash of its canonical JSON, which names mesh
    /// files by their hashes, so the id covers the meshes' bytes too.
    pub fn id_of(spec: &JobSpec) -> String {
        let canonical = serde_json::to_vec(spec).expect("a job spec always serialises");
        Sha256::digest(&canonical).iter().take(8).map(|b| format!("{b:02x}")).collect()
    }

    pub fn units(&self) -> Vec<Unit> {
        self.valid.units()
    }

    /// The validated spec (settings, scene, plan).
    pub fn valid(&self) -> &ValidJob {
        &self.valid
    }

    /// Number of tiles (units per batch).
    pub fn tile_count(&self) -> u32 {
        self.valid.tile_count()
    }
}

/// A scene with no emitter of positive radiance renders only black frames:
/// refused before any tracing, with the reason.
fn refuse_darkness(scene: &Scene) -> Result<(), JobError> {
    use lux_common::material::Material;
    let lit = scene.lights().iter().any(|&i| match &scene.objects()[i as usize].material {
        Material::Emitter { radiance } => radiance.max_element() > 0.0,
        _ => false,
    });
    if lit {
        Ok(())
    } else {
        Err(JobError::Scene(lux_common::scene::SceneError::Invalid {
            path: "objects".into(),
            reason: "no emitter with radiance > 0: every frame would be black (give an object the material \
                     {\"type\": \"emitter\", \"radiance\": [r, g, b]})"
                .into(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_spec_same_id() {
        let a = Job::new(&JobSpec::default()).expect("valid");
        let b = Job::new(&JobSpec::default()).expect("valid");
        assert_eq!(a.id, b.id);
        let mut other = JobSpec::default();
        other.settings.seed = 2;
        assert_ne!(a.id, Job::new(&other).expect("valid").id);
    }
}
