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

/// Frames of `path` as ffprobe counts them, or `None` without ffprobe
/// (CI installs it; the MP4 reader check above runs everywhere).
fn ffprobe_frames(path: &Path) -> Option<String> {
    let out = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=codec_name,nb_read_frames", "-of", "csv=p=0"])
        .arg(path)
        .output()
        .ok()?;
    Some(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Every job gets video.mp4 without ffmpeg: an H.264 MP4 with one sample
/// per bin, odd frame sizes included (padded to even), and render.json names it.
#[test]
fn movie_is_an_in_process_h264_mp4_with_every_frame() {
    let dir = temp_dir("movie-h264");
    let out = dir.join("out");
    #[rustfmt::skip]
    let status = lux()
        .args(["--width", "13", "--height", "9", "--spp", "2", "--bins", "40", "--quiet"])
        .arg("--out").arg(&out)
        // No ffmpeg reachable: the movie must not need it.
        .env("PATH", "/nonexistent")
        .status().expect("run lux");
    assert!(status.success());
    let video = out.join("video.mp4");
    let bytes = std::fs::read(&video).expect("video.mp4");
    let reader = mp4::Mp4Reader::read_header(std::io::Cursor::new(&bytes), bytes.len() as u64).expect("an MP4");
    let track = reader.tracks().values().next().expect("a track");
    assert_eq!(track.media_type().expect("media type"), mp4::MediaType::H264);
    // Padded to OpenH264's smallest frame, 16 × 16.
    assert_eq!((track.width(), track.height(), track.sample_count()), (16, 16, 40));
    assert_eq!(track.frame_rate(), 30.0);
    match ffprobe_frames(&video) {
        Some(probed) => assert_eq!(probed, "h264,40", "ffprobe reads every frame"),
        None => eprintln!("no ffprobe: skipped reading video.mp4 with it"),
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("render.json")).expect("render.json")).expect("json");
    assert_eq!(record["video"], "video.mp4");
    assert!(!out.join(".video.mp4.partial").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--exposure STOPS` multiplies the automatic exposure by 2^STOPS and
/// render.json names the rule, the automatic value and the stops.
#[test]
fn exposure_flag_shifts_the_automatic_exposure_in_stops() {
    let record = |stops: &str| {
        render(
            &format!("stops{stops}"),
            Some("scenes/floor-and-light.json"),
            &["--bins", "60", "--dt-ps", "100", "--exposure", stops],
        )
        .2
    };
    let (auto, brighter) = (record("0"), record("1.5"));
    assert_eq!(auto["exposure_rule"], "q995_without_emitter_pixels");
    assert!(auto["emitter_pixels"].as_u64().is_some_and(|n| n > 0), "the light is in view: {}", auto["emitter_pixels"]);
    assert_eq!(auto["auto_exposure"], brighter["auto_exposure"], "the stops leave the automatic rule alone");
    let (a, b) = (auto["exposure"].as_f64().expect("exposure"), brighter["exposure"].as_f64().expect("exposure"));
    // Exactly 2^1.5 up to rounding of the product.
    assert!((b / a - 2f64.powf(1.5)).abs() < 1e-12, "{a} → {b}");
    assert_eq!(brighter["exposure_stops"], 1.5);
    assert_eq!(brighter["spec"]["settings"]["exposure_stops"], 1.5, "part of the job spec, so cluster jobs get it");
}

/// `--movie ffmpeg` without ffmpeg is refused before any tracing, saying
/// so; an out-of-range `--exposure` is refused naming the field.
#[test]
fn movie_ffmpeg_without_ffmpeg_and_a_wild_exposure_are_refused_up_front() {
    let dir = temp_dir("movie-refused");
    let out = dir.join("out");
    let run = |args: &[&str], path: Option<&str>| {
        let mut cmd = lux();
        cmd.args(["--width", "4", "--height", "3", "--spp", "1", "--bins", "2", "--quiet"])
            .args(args)
            .arg("--out")
            .arg(&out);
        if let Some(p) = path {
            cmd.env("PATH", p);
        }
        cmd.output().expect("run lux")
    };
    let no_ffmpeg = run(&["--movie", "ffmpeg"], Some("/nonexistent"));
    assert!(!no_ffmpeg.status.success());
    assert!(String::from_utf8_lossy(&no_ffmpeg.stderr).contains("no ffmpeg on PATH"));
    let wild = run(&["--exposure", "100"], None);
    assert!(!wild.status.success());
    assert!(String::from_utf8_lossy(&wild.stderr).contains("exposure_stops"));
    assert!(!out.exists(), "nothing written");
    let _ = std::fs::remove_dir_all(&dir);
}
