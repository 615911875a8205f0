//! The movie: every shipped scene gives a visible one, `--exposure` shifts it, and it is an H.264 MP4 made in process.

use crate::support::{lux, temp_dir};
use std::path::Path;

/// 8-bit value a frame's 99th-percentile pixel must reach to count as visible.
const VISIBLE: u8 = 50;
/// Fraction of the frames that carry light (any non-zero pixel) that must be
/// visible. A wavefront enters and leaves the frame dimly (a few noisy
/// pixels at 4 spp), so not every lit frame can be; under the old rule the
/// floor-and-light scene had 7 of 200 (pinned below).
const VISIBLE_FRACTION: f64 = 0.5;

/// Per frame of `out/frames`: whether it carries light and its
/// 99th-percentile pixel (the brightest channel of each pixel).
fn frame_p99s(out: &Path, frames: usize) -> Vec<Option<u8>> {
    (0..frames)
        .map(|f| {
            let path = out.join(format!("frames/frame_{f:04}.png"));
            let img = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).into_rgb8();
            let mut values: Vec<u8> = img.pixels().map(|p| p.0.into_iter().max().unwrap_or(0)).collect();
            values.sort_unstable();
            let lit = values.last().is_some_and(|&v| v > 0);
            lit.then(|| values[(values.len() - 1) * 99 / 100])
        })
        .collect()
}

/// Renders `scene` (None: the built-in gilded room) tiny, with `extra`
/// flags; returns (lit frames, visible frames) and render.json.
fn render(name: &str, scene: Option<&str>, extra: &[&str]) -> (usize, usize, serde_json::Value) {
    let dir = temp_dir(&format!("movie-{name}"));
    let out = dir.join("out");
    let mut cmd = lux();
    if let Some(scene) = scene {
        cmd.arg("--scene").arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(scene));
    }
    let bins: usize = extra.windows(2).find(|w| w[0] == "--bins").map_or(200, |w| w[1].parse().expect("bins"));
    #[rustfmt::skip]
    let status = cmd
        .args(["--width", "32", "--height", "24", "--spp", "4", "--quiet", "--movie", "none"])
        .args(extra).arg("--out").arg(&out).status().expect("run lux");
    assert!(status.success(), "{name}");
    let p99s = frame_p99s(&out, bins);
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("render.json")).expect("render.json")).expect("json");
    let _ = std::fs::remove_dir_all(&dir);
    let lit = p99s.iter().flatten().count();
    let visible = p99s.iter().flatten().filter(|&&v| v >= VISIBLE).count();
    (lit, visible, record)
}

/// Every shipped scene, with the window its movie needs: the Cornell box
/// JSON has no settings of its own, and the CLI's default window (0–8 ns)
/// ends before its light (5 m away) arrives, so it gets its XML twin's.
#[rustfmt::skip]
const SCENES: &[(&str, Option<&str>, &[&str])] = &[
    ("default", None, &["--bins", "200"]),
    ("floor-and-light", Some("scenes/floor-and-light.json"), &["--bins", "200"]),
    ("gilded-room", Some("scenes/gilded-room.json"), &["--bins", "200"]),
    ("cornell-box-xml", Some("scenes/cornell-box.xml"), &["--bins", "300"]),
    ("cornell-box-json", Some("scenes/cornell-box.json"), &["--bins", "300", "--t0-ps", "10007", "--dt-ps", "66.7"]),
];

/// Shipped scene files this test cannot render, and why.
const NOT_RENDERED: &[(&str, &str)] =
    &[("scenes/large-mesh.json", "its 1 M-triangle mesh is not committed (the make_large_mesh example writes it)")];

/// Regression: floor-and-light, the README's example, rendered an almost
/// black movie (the directly seen light set the one exposure: 7 of 200
/// frames had a 99th-percentile pixel ≥ 50/255). Now every shipped scene's
/// movie is visible.
#[test]
fn every_shipped_scene_gives_a_visible_movie() {
    let shipped: Vec<String> = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes"))
        .expect("scenes/")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".json") || n.ends_with(".xml"))
        .collect();
    for file in &shipped {
        let path = format!("scenes/{file}");
        let listed = SCENES.iter().any(|(_, s, _)| *s == Some(&path)) || NOT_RENDERED.iter().any(|(s, _)| *s == path);
        assert!(listed, "{path} is not tested here");
    }
    let mut failures = Vec::new();
    for &(name, scene, extra) in SCENES {
        let (lit, visible, record) = render(name, scene, extra);
        eprintln!("{name}: {visible} of {lit} lit frames visible, rule {}", record["exposure_rule"]);
        if lit == 0 || (visible as f64) < VISIBLE_FRACTION * lit as f64 {
            failures.push(format!("{name}: {visible} of {lit} lit frames have a 99th-percentile pixel ≥ {VISIBLE}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
