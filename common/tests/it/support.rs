//! Helpers shared by the integration tests.

use lux_common::job::{SampleRange, TileRect, Unit};
use lux_common::scene::{Scene, SceneSpec};
use lux_common::settings::{RenderSettings, RenderSettingsSpec};

pub fn settings(spec: RenderSettingsSpec) -> RenderSettings {
    spec.validate().expect("valid test settings")
}

/// The whole frame as one unit with samples `start..start+count`.
pub fn full_frame(settings: &RenderSettings, start: u64, count: u64) -> Unit {
    Unit {
        index: 0,
        tile: TileRect { x0: 0, y0: 0, width: settings.width(), height: settings.height() },
        samples: SampleRange { start, count },
    }
}

/// Mean and standard error of the mean of `values`.
pub fn mean_and_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Twelve statistics of a frame's energy curve (per-bin RGB summed over
/// pixels) from `spp` samples per pixel: each channel's energy per sample in
/// four time windows of the default 200 bins (0–99, 100–119, 120–149,
/// 150–199: before, at and after the first arrival, and the tail).
pub fn window_statistics(curve: &[[f64; 3]], spp: u64) -> Vec<f64> {
    statistics_in(&WINDOWS, curve, spp)
}

/// [`window_statistics`]'s time windows, bin ranges of the default 200 bins.
pub const WINDOWS: [(usize, usize); 4] = [(0, 100), (100, 120), (120, 150), (150, 200)];

/// Each channel's energy per sample, from `spp` samples per pixel, in each
/// of `windows` (bin ranges) of a frame's energy curve.
pub fn statistics_in(windows: &[(usize, usize)], curve: &[[f64; 3]], spp: u64) -> Vec<f64> {
    let mut stats = Vec::with_capacity(3 * windows.len());
    for &(lo, hi) in windows {
        for c in 0..3 {
            stats.push(curve[lo..hi].iter().map(|rgb| rgb[c]).sum::<f64>() / spp as f64);
        }
    }
    stats
}

/// The largest |z| over the statistics of two sets of independent
/// replicates (Welch's z, standard errors from each set's spread).
pub fn largest_z(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    (0..a[0].len())
        .map(|i| {
            let (ma, ea) = mean_and_error(&a.iter().map(|s| s[i]).collect::<Vec<_>>());
            let (mb, eb) = mean_and_error(&b.iter().map(|s| s[i]).collect::<Vec<_>>());
            (ma - mb).abs() / (ea * ea + eb * eb).sqrt()
        })
        .fold(0.0, f64::max)
}

/// A closed 1 m box of quads with a small sphere light inside: every path of
/// at most 8 segments is shorter than 8·√3 m = 13.9 m (46 ns), so a 60 ns
/// window holds every arrival and nothing is lost off its ends. (Glass
/// only shortens the bound: a segment inside the 0.3 m sphere is at most
/// 0.45 m of optical path.)
pub fn closed_box() -> Scene {
    let wall = |corner: [f64; 3], u: [f64; 3], v: [f64; 3], albedo: [f64; 3]| {
        format!(
            r#"{{"shape": {{"type": "quad", "corner": {corner:?}, "edge_u": {u:?}, "edge_v": {v:?}}}, "material": {{"type": "lambertian", "albedo": {albedo:?}}}}}"#
        )
    };
    let grey = [0.7, 0.7, 0.7];
    let objects = [
        wall([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], grey),             // floor, faces +y
        wall([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], grey),             // ceiling, faces −y
        wall([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], grey),             // back, faces +z
        wall([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], grey),             // front, faces −z
        wall([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.8, 0.3, 0.2]), // left, faces +x
        wall([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.2, 0.5, 0.8]), // right, faces −x
        r#"{"shape": {"type": "sphere", "center": [0.5, 0.85, 0.4], "radius": 0.05}, "material": {"type": "emitter", "radiance": [20, 16, 10]}}"#.to_string(),
        r#"{"shape": {"type": "sphere", "center": [0.35, 0.2, 0.35], "radius": 0.2}, "material": {"type": "metal", "albedo": [0.9, 0.8, 0.5], "fuzz": 0.1}}"#.to_string(),
        r#"{"shape": {"type": "sphere", "center": [0.72, 0.15, 0.5], "radius": 0.15}, "material": {"type": "dielectric", "ior": 1.5}}"#.to_string(),
    ];
    let json = format!(
        r#"{{"camera": {{"look_from": [0.5, 0.5, 0.95], "look_at": [0.5, 0.45, 0.0], "up": [0, 1, 0], "vfov_deg": 60}}, "objects": [{}]}}"#,
        objects.join(",")
    );
    SceneSpec::parse(&json).expect("closed box is valid")
}

/// Mesh files held in memory, by name (hashes verified as a file resolver does).
#[derive(Debug, Default)]
pub struct MapAssets(pub std::collections::HashMap<String, Vec<u8>>);

impl lux_common::scene::AssetResolver for MapAssets {
    fn mesh_bytes(&self, mesh: &lux_common::scene::MeshRef) -> Result<Vec<u8>, lux_common::scene::AssetError> {
        let bytes = self.0.get(&mesh.file).cloned().ok_or_else(|| lux_common::scene::AssetError::Unreadable {
            file: mesh.file.clone(),
            reason: "not in the map".into(),
        })?;
        mesh.verify(bytes)
    }
}

/// The repository's `scenes/` directory.
pub fn scenes_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes")
}

/// FNV-1a over every f64's bits of a histogram.
pub fn digest(values: &[f64]) -> u64 {
    values.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3))
}
