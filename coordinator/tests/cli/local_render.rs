//! `lux render` in one process: outputs, bad input, its checkpoints, and resume after SIGKILL and Ctrl-C.

use crate::support::{
    collect_stderr, count_files, line_starting, lux, read_volume, sigint, temp_dir, units_kept, wait_for_lines,
};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A small job: 48×36 pixels in 16-pixel tiles (9 tiles), 8 spp in batches
/// of 2 (4 batches): 36 units, 60 bins.
#[rustfmt::skip]
pub const SMALL: &[&str] = &["--width", "48", "--height", "36", "--tile", "16", "--spp", "8", "--batch-spp", "2", "--bins", "60", "--dt-ps", "100", "--no-video", "--quiet"];

#[test]
fn render_writes_every_output() {
    let dir = temp_dir("outputs");
    let out = dir.join("out");
    let status = lux().args(SMALL).arg("--out").arg(&out).status().expect("run lux");
    assert!(status.success());
    for path in [
        "steady.exr",
        "steady.png",
        "render.json",
        "frames/frame_0000.png",
        "frames/frame_0059.png",
        "exr/bin_0000.exr",
        "exr/bin_0059.exr",
    ] {
        assert!(out.join(path).is_file(), "{path} missing");
    }
    assert!(!out.join("frames/frame_0060.png").exists());
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("render.json")).expect("render.json")).expect("json");
    assert_eq!(record["counts"]["units"], 36);
    assert_eq!(record["energy_curve"].as_array().map(Vec::len), Some(60));
    let volume = read_volume(&out);
    assert_eq!(volume.len(), 60);
    assert!(volume.iter().flatten().any(|&v| v > 0.0), "the movie is not black");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_scene_file_is_named_and_writes_nothing() {
    let dir = temp_dir("bad-scene");
    let scene = dir.join("scene.json");
    std::fs::write(&scene, r#"{"camera": {"look_from": [0,0,1], "look_at": [0,0,0], "up": [0,1,0], "vfov_deg": 40},
        "objects": [{"shape": {"type": "sphere", "center": [0,0,0], "radius": -0.1}, "material": {"type": "lambertian", "albedo": [1,1,1]}}]}"#)
        .expect("write scene");
    let out = dir.join("out");
    let output = lux().args(SMALL).arg("--scene").arg(&scene).arg("--out").arg(&out).output().expect("run lux");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("objects[0].shape.radius: must be > 0, got -0.1"), "{stderr}");
    assert!(!out.exists(), "nothing may be written for a rejected job");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_settings_are_named() {
    let dir = temp_dir("bad-settings");
    for (flag, value, field) in
        [("--width", "0", "settings.width"), ("--dt-ps", "NaN", "settings.dt_ps"), ("--batch-spp", "9", "batch_spp")]
    {
        let output = lux().args(SMALL).args([flag, value]).arg("--out").arg(dir.join("out")).output().expect("run lux");
        assert!(!output.status.success());
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(field), "{flag} {value}: {stderr}");
    }
    assert!(!dir.join("out").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// SMALL with 256 spp in one thread: 1152 units, so a signal sent after
/// the 10th merge lands long before the last.
#[rustfmt::skip]
const SLOWER: &[&str] = &["--width", "48", "--height", "36", "--tile", "16", "--spp", "256", "--batch-spp", "2", "--bins", "60", "--dt-ps", "100", "--threads", "1", "--no-video", "--quiet"];

/// ARCHITECTURE.md invariant 3 (resume) for the local driver: SIGKILL mid-render, run the
/// same command again, and the movie equals an uninterrupted render's
/// exactly (units are merged in plan order either way, so even the float
/// summation order is the same). `--checkpoint-seconds 0`: the volume in
/// memory is written after every unit, so the kill finds units to resume.
#[test]
fn killed_render_resumes_to_the_same_movie() {
    let dir = temp_dir("resume");
    let reference = dir.join("reference");
    assert!(lux().args(SMALL).arg("--out").arg(&reference).status().expect("run lux").success());

    let out = dir.join("resumed");
    let store = out.join(".lux-store");
    let mut child = lux()
        .args(SMALL)
        .args(["--checkpoint-seconds", "0"])
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn lux");
    // Kill once some, but not all, accumulators exist.
    let started = Instant::now();
    loop {
        let merged = count_files(&store, "acc");
        if merged >= 3 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "the render made no progress");
        if let Some(status) = child.try_wait().expect("wait") {
            panic!("the render finished ({status}) before it could be killed; make the job bigger");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reap");
    assert!(!out.join("render.json").exists(), "killed before finishing");

    let output = lux().args(SMALL).arg("--out").arg(&out).output().expect("rerun lux");
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("resumed:"), "the second run did not resume: {stderr}");
    assert_eq!(read_volume(&out), read_volume(&reference));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Starts `lux render SLOWER` into `out` (its merges logged) and returns it
/// once `units` units are merged in memory, with its stderr lines.
fn slower_render_after(out: &std::path::Path, units: usize) -> (crate::support::Proc, crate::support::StderrLines) {
    let mut child = crate::support::Proc(
        lux()
            .args(SLOWER)
            .arg("--out")
            .arg(out)
            .env("LUX_LOG", "lux_coordinator::local=debug")
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn lux"),
    );
    let lines = collect_stderr(&mut child.0);
    wait_for_lines(&mut child.0, &lines, "unit merged in memory", units);
    (child, lines)
}

/// An uninterrupted `lux render SLOWER` into `DIR/reference`.
fn slower_reference(dir: &std::path::Path) -> std::path::PathBuf {
    let reference = dir.join("reference");
    assert!(lux().args(SLOWER).arg("--out").arg(&reference).status().expect("run lux").success());
    reference
}

/// Runs `lux render SLOWER` into `out` again, checks its movie equals
/// `reference`'s, and returns its stderr.
fn rerun_slower(out: &std::path::Path, reference: &std::path::Path) -> String {
    let output = lux().args(SLOWER).arg("--out").arg(out).output().expect("rerun lux");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stderr}");
    assert_eq!(read_volume(out), read_volume(reference));
    stderr
}

/// A fresh one-shard render merges in memory and writes the store only at
/// its checkpoints (every 60 s by default): SIGKILLed before the first, it
/// has left nothing in the store, and the rerun traces everything again to
/// the same movie. Fails if every unit is still written as it is merged.
#[test]
fn a_render_killed_before_its_first_checkpoint_redoes_every_unit() {
    let dir = temp_dir("killed-before-checkpoint");
    let reference = slower_reference(&dir);
    let out = dir.join("killed");
    let (mut child, _) = slower_render_after(&out, 10);
    child.0.kill().expect("SIGKILL");
    child.0.wait().expect("reap");
    assert_eq!(count_files(&out.join(".lux-store"), "acc"), 0, "units were written before the first checkpoint");
    eprintln!("killed once 10 of 1152 units were merged in memory; the store holds no accumulator");
    let stderr = rerun_slower(&out, &reference);
    assert!(!stderr.contains("resumed:"), "nothing was written, yet the rerun resumed: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C (a real SIGINT) writes the units merged in memory before the
/// render exits: the rerun resumes exactly those, and its movie equals an
/// uninterrupted render's.
#[test]
fn ctrl_c_writes_the_units_merged_in_memory_and_the_rerun_resumes_them() {
    let dir = temp_dir("ctrl-c-resume");
    let reference = slower_reference(&dir);
    let out = dir.join("interrupted");
    let (mut child, lines) = slower_render_after(&out, 10);
    sigint(child.0.id());
    assert_eq!(child.0.wait().expect("exit").code(), Some(130));
    let line = line_starting(&lines, "interrupted: ");
    let kept = units_kept(&line);
    assert!((10..1152).contains(&kept), "{line}");
    eprintln!("{line}; the store's accumulator files: {}", count_files(&out.join(".lux-store"), "acc"));
    let stderr = rerun_slower(&out, &reference);
    assert!(stderr.contains(&format!("resumed: {kept} of 1152 units")), "{line}, then: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Emitter radiance 1e30 and 1e-30 (the numerical extremes): the movie has no
/// infinities, is not flushed to zero, and the tone-mapped frames and steady
/// image are visible (the exposure follows the volume).
#[test]
fn extreme_radiance_renders_visibly() {
    let dir = temp_dir("extreme-radiance");
    for radiance in ["1e30", "1e-30"] {
        let scene = dir.join(format!("scene-{radiance}.json"));
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/floor-and-light.json"))
            .expect("example scene")
            .replace("[50, 38, 18]", &format!("[{radiance}, {radiance}, {radiance}]"));
        std::fs::write(&scene, text).expect("write scene");
        let out = dir.join(format!("out-{radiance}"));
        let status = lux().args(SMALL).arg("--scene").arg(&scene).arg("--out").arg(&out).status().expect("run lux");
        assert!(status.success(), "radiance {radiance}");
        let volume = read_volume(&out);
        assert!(volume.iter().flatten().all(|v| v.is_finite()), "radiance {radiance}: non-finite values");
        assert!(volume.iter().flatten().any(|&v| v > 0.0), "radiance {radiance}: flushed to zero");
        let visible = |path: &std::path::Path| {
            image::open(path).expect("png").to_rgb8().pixels().any(|p| p.0.iter().any(|&c| c > 32))
        };
        assert!(visible(&out.join("steady.png")), "radiance {radiance}: steady.png is black");
        let brightest = (0..60)
            .max_by(|a, b| volume[*a].iter().sum::<f32>().total_cmp(&volume[*b].iter().sum::<f32>()))
            .expect("bins");
        assert!(
            visible(&out.join(format!("frames/frame_{brightest:04}.png"))),
            "radiance {radiance}: frame {brightest} is black"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tiny 2-tile, 2-batch, 12-bin job in a store whose shards hold 5 bins
/// (3 shards), created afresh under `name`.
fn merge_job(name: &str) -> lux_coordinator::store::JobStore {
    let job = job_in_shards(name, 5);
    assert_eq!(job.shard_count(), 3);
    job
}

/// The job of [`merge_job`] in a store whose shards hold `shard_bins` bins.
fn job_in_shards(name: &str, shard_bins: u64) -> lux_coordinator::store::JobStore {
    let dir = temp_dir(name);
    // 16 × 8 pixels × 3 × 8 bytes per bin of a full-frame shard.
    let store = lux_coordinator::store::Store::with_shard_budget(&dir, 16 * 8 * shard_bins * 24).expect("store");
    let mut spec = lux_common::job::JobSpec { tile: 8, batch_spp: Some(1), ..Default::default() };
    (spec.settings.width, spec.settings.height, spec.settings.spp, spec.settings.bins) = (16, 8, 2, 12);
    spec.settings.dt_ps = 1000.0;
    store.create_job(&spec).expect("job")
}

/// What finalising `job` from `kept` wrote into `job.dir()/name`: the
/// report, the output files' names, and their bytes.
fn finalised_outputs(
    job: &lux_coordinator::store::JobStore,
    kept: lux_coordinator::finalize::KeptWhileTracing,
    name: &str,
    precision: lux_coordinator::finalize::ExrPrecision,
) -> (lux_coordinator::finalize::FinalReport, Vec<String>, Vec<Vec<u8>>) {
    let out = job.dir().join(name);
    let movie = lux_coordinator::finalize::MovieEncoder::H264;
    let report = lux_coordinator::finalize::finalize_from(job, kept, &out, precision, movie).expect("finalize");
    assert!(report.video.is_some(), "{:?}", report.movie_error);
    let names = lux_coordinator::store::list_regular_files(&out);
    let bytes = names.iter().map(|f| std::fs::read(out.join(f)).expect("read")).collect();
    (report, names, bytes)
}

/// Finalisation measures every shard before writing any (the frames are
/// tone-mapped from memory with the movie's exposure): a volume read in
/// three shards, twice, must give the outputs of one read once, byte for
/// byte, movie included, at either EXR precision.
#[test]
fn outputs_do_not_depend_on_the_shards() {
    use lux_coordinator::finalize::ExrPrecision;
    let (one, three) = (job_in_shards("shards-one", 12), merge_job("shards-three"));
    assert_eq!(one.shard_count(), 1);
    for unit in one.units().to_vec() {
        let mut hist = lux_common::render::render_unit(&one.job.scene, &one.job.settings, &unit).expect("render");
        one.merge_traced(unit.index, &mut hist.clone()).expect("merge");
        three.merge_traced(unit.index, &mut hist).expect("merge");
    }
    for precision in [ExrPrecision::Float, ExrPrecision::Half] {
        let outputs = |job| finalised_outputs(job, Default::default(), &format!("out-{precision:?}"), precision);
        let ((r1, names1, bytes1), (r3, names3, bytes3)) = (outputs(&one), outputs(&three));
        // 12 EXRs and 12 frames, steady.exr, steady.png, video.mp4.
        assert_eq!(names1.len(), 27, "{names1:?}");
        assert_eq!(names1, names3);
        for ((name, a), b) in names1.iter().zip(&bytes1).zip(&bytes3) {
            assert!(a == b, "{precision:?}: {name} differs between 1 and 3 shards");
        }
        assert_eq!(r1.exposure.to_bits(), r3.exposure.to_bits());
        assert_eq!(r1.energy_curve, r3.energy_curve);
        assert!(r1.energy_curve.iter().any(|&e| e > 0.0), "the movie is black");
    }
}

/// A 16 × 8, 12-bin job of one unit per tile (two 8 × 8 tiles, 2 spp) in
/// three shards of 5 bins, created afresh under `name`.
fn job_of_whole_tiles(name: &str) -> lux_coordinator::store::JobStore {
    let dir = temp_dir(name);
    let store = lux_coordinator::store::Store::with_shard_budget(&dir, 16 * 8 * 5 * 24).expect("store");
    let mut spec = lux_common::job::JobSpec { tile: 8, batch_spp: None, ..Default::default() };
    (spec.settings.width, spec.settings.height, spec.settings.spp, spec.settings.bins) = (16, 8, 2, 12);
    spec.settings.dt_ps = 1000.0;
    let job = store.create_job(&spec).expect("job");
    assert_eq!((job.shard_count(), job.units().len()), (3, 2));
    job
}

/// A fresh `lux render` of several shards and one unit per tile measures
/// each tile for the exposure as it merges it, and finalisation then reads
/// the store once instead of twice. Its outputs must be the measuring
/// pass's, byte for byte (the energy curve too: both sum tile by tile), and
/// a measurement that misses a tile must not be used.
#[test]
fn outputs_are_the_same_measured_while_tracing() {
    use lux_coordinator::finalize::{ExrPrecision, KeptWhileTracing, VolumeMeasure};
    let (traced, read, partial) = (
        job_of_whole_tiles("measured-tracing"),
        job_of_whole_tiles("measured-read"),
        job_of_whole_tiles("measured-partial"),
    );
    let mut measure = VolumeMeasure::while_tracing(&traced).expect("a fresh job of whole tiles");
    let mut missing_one = VolumeMeasure::while_tracing(&partial).expect("a fresh job of whole tiles");
    for unit in traced.units().to_vec() {
        let mut hist = lux_common::render::render_unit(&traced.job.scene, &traced.job.settings, &unit).expect("render");
        read.merge_traced(unit.index, &mut hist.clone()).expect("merge");
        partial.merge_traced(unit.index, &mut hist.clone()).expect("merge");
        traced.merge_traced(unit.index, &mut hist).expect("merge");
        measure.add_traced(&unit, &hist);
        if unit.index == 0 {
            missing_one.add_traced(&unit, &hist);
        }
    }
    assert!(VolumeMeasure::while_tracing(&traced).is_none(), "offered to measure a job with merged units");
    let outputs =
        |job, measure| finalised_outputs(job, KeptWhileTracing { volume: None, measure }, "out", ExrPrecision::Float);
    let (r_traced, names, bytes_traced) = outputs(&traced, Some(measure));
    let (r_read, names_read, bytes_read) = outputs(&read, None);
    let (r_partial, _, bytes_partial) = outputs(&partial, Some(missing_one));
    assert_eq!((r_traced.store_reads, r_read.store_reads, r_partial.store_reads), (1, 2, 2));
    assert_eq!(names.len(), 27, "{names:?}");
    assert_eq!(names, names_read);
    for (((name, a), b), c) in names.iter().zip(&bytes_traced).zip(&bytes_read).zip(&bytes_partial) {
        assert!(a == b, "{name} differs between measuring while tracing and measuring from the store");
        assert!(b == c, "{name} differs with a measurement missing a tile");
    }
    for r in [&r_traced, &r_partial] {
        assert_eq!(r.exposure.to_bits(), r_read.exposure.to_bits());
        assert_eq!(
            r.energy_curve.iter().map(|e| e.to_bits()).collect::<Vec<_>>(),
            r_read.energy_curve.iter().map(|e| e.to_bits()).collect::<Vec<_>>()
        );
    }
    assert!(r_read.energy_curve.iter().any(|&e| e > 0.0), "the movie is black");
}

/// A fresh `lux render` whose volume of several shards fits its memory
/// budget merges it in memory and finalises from there, reading nothing
/// back from the store. Its outputs must be those finalised from the store,
/// byte for byte (the same rounded values added in the same order), and a
/// budget one byte short must not keep it.
#[test]
fn outputs_from_a_volume_of_several_shards_in_memory_equal_the_stores() {
    use lux_coordinator::finalize::{ExrPrecision, KeptWhileTracing, MergedVolume};
    let (memory, read) = (job_of_whole_tiles("several-memory"), job_of_whole_tiles("several-read"));
    let bytes = MergedVolume::bytes_for(&memory);
    assert_eq!(bytes, 16 * 8 * 12 * 12, "f32 RGB: each unit is a whole tile");
    assert!(MergedVolume::for_job(&memory, bytes - 1).is_none(), "kept a volume over its budget");
    let mut volume = MergedVolume::for_job(&memory, bytes).expect("a fresh job within its budget");
    for unit in memory.units().to_vec() {
        let mut hist = lux_common::render::render_unit(&memory.job.scene, &memory.job.settings, &unit).expect("render");
        read.merge_traced(unit.index, &mut hist.clone()).expect("merge");
        memory.round_traced(unit.index, &mut hist).expect("round");
        volume.add(unit.index, &hist);
    }
    assert_eq!(memory.progress().0, 0, "the volume in memory wrote the store");
    let outputs =
        |job, volume| finalised_outputs(job, KeptWhileTracing { volume, measure: None }, "out", ExrPrecision::Float);
    let (r_memory, names, bytes_memory) = outputs(&memory, Some(volume));
    let (r_read, names_read, bytes_read) = outputs(&read, None);
    assert_eq!((r_memory.store_reads, r_read.store_reads), (0, 2));
    assert_eq!(names.len(), 27, "{names:?}");
    assert_eq!(names, names_read);
    for ((name, a), b) in names.iter().zip(&bytes_memory).zip(&bytes_read) {
        assert!(a == b, "{name} differs between the volume in memory and the store");
    }
    assert_eq!(r_memory.exposure.to_bits(), r_read.exposure.to_bits());
    assert_eq!(
        r_memory.energy_curve.iter().map(|e| e.to_bits()).collect::<Vec<_>>(),
        r_read.energy_curve.iter().map(|e| e.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(r_memory.dropped_contributions, r_read.dropped_contributions);
    assert!(r_read.energy_curve.iter().any(|&e| e > 0.0), "the movie is black");
}

/// `lux render` merges traced histograms without the chunk round trip; the
/// store must still hold exactly what uploading each unit's chunk makes
/// (the same f32-rounded sums, unit lists and dropped counts), or the local
/// render would stop equalling the distributed one.
#[test]
fn a_traced_unit_merges_to_what_its_chunk_would() {
    use lux_common::chunk::encode_chunk;
    let (chunked, traced) = (merge_job("merge-chunked"), merge_job("merge-traced"));
    assert_eq!(chunked.units().len(), 4);
    for unit in chunked.units().to_vec() {
        let mut hist =
            lux_common::render::render_unit(&chunked.job.scene, &chunked.job.settings, &unit).expect("render");
        let chunk = encode_chunk(&hist, &chunked.chunk_info(&unit), chunked.shard_bins()).expect("encode");
        assert_eq!(chunked.ingest(unit.index, &chunk).expect("ingest"), lux_coordinator::store::Ingest::Merged);
        assert_eq!(
            traced.merge_traced(unit.index, &mut hist.clone()).expect("merge"),
            lux_coordinator::store::Ingest::Merged
        );
        assert_eq!(
            traced.merge_traced(unit.index, &mut hist).expect("again"),
            lux_coordinator::store::Ingest::Duplicate
        );
    }
    assert!(traced.is_complete());
    let mut nonzero = 0;
    for shard in 0..3 {
        for tile in 0..2 {
            let a = chunked.read_accumulator(shard, tile).expect("read").expect("chunked accumulator");
            let b = traced.read_accumulator(shard, tile).expect("read").expect("traced accumulator");
            assert_eq!(a.header.units, b.header.units);
            assert_eq!(a.header.dropped, b.header.dropped);
            // Exact: both are the same f32 values added in the same order.
            assert!(a.sums.iter().zip(&b.sums).all(|(x, y)| x.to_bits() == y.to_bits()), "shard {shard} tile {tile}");
            nonzero += a.sums.iter().filter(|v| **v != 0.0).count();
        }
    }
    assert!(nonzero > 0, "the comparison saw only zeros");
}

/// A volume merged in memory (`lux render`) is written to the store at
/// checkpoints; the store must then hold what merging each unit into it
/// would have made (the same sums to the bit, unit lists, dropped counts and
/// file bytes, in every shard), whether the checkpoints come after every
/// unit, midway, or only at the end, for a volume of one shard or three.
#[test]
fn a_checkpoint_writes_what_merging_each_unit_would() {
    use lux_coordinator::finalize::MergedVolume;
    for shard_bins in [12, 5] {
        let each = job_in_shards(&format!("checkpoint-each-{shard_bins}"), shard_bins);
        let units = each.units().to_vec();
        let shards = each.shard_count();
        assert_eq!((shards, units.len(), each.job.tile_count()), (12usize.div_ceil(shard_bins as usize), 4, 2));
        let mut hists: Vec<_> = units
            .iter()
            .map(|u| lux_common::render::render_unit(&each.job.scene, &each.job.settings, u).expect("render"))
            .collect();
        hists[1].dropped = 3; // must reach tile 1's header
        for (unit, hist) in units.iter().zip(&hists) {
            each.merge_traced(unit.index, &mut hist.clone()).expect("merge");
        }
        let acc_file = |job: &lux_coordinator::store::JobStore, shard: usize, tile: usize| {
            let path = job.dir().join("acc").join(format!("s{shard:05}")).join(format!("t{tile:06}.acc"));
            std::fs::read(path).expect("accumulator")
        };
        for (case, checkpoints) in [&[0, 1, 2, 3][..], &[1, 3], &[3]].into_iter().enumerate() {
            let job = job_in_shards(&format!("checkpoint-{shard_bins}-{case}"), shard_bins);
            let case = format!("{shards} shards, case {case}");
            let mut volume = MergedVolume::for_job(&job, MergedVolume::bytes_for(&job)).expect("a fresh job that fits");
            for (i, (unit, hist)) in units.iter().zip(&hists).enumerate() {
                let mut hist = hist.clone();
                job.round_traced(unit.index, &mut hist).expect("round");
                volume.add(unit.index, &hist);
                if checkpoints.contains(&i) {
                    volume.checkpoint(&job).expect("checkpoint");
                    assert_eq!(job.progress().0, i + 1, "{case}: a checkpoint after unit {i}");
                } else if i == 0 {
                    assert_eq!(job.progress().0, 0, "{case}: written before a checkpoint");
                }
            }
            assert!(job.is_complete());
            assert_eq!(volume.checkpoint(&job).expect("nothing new"), 0, "an unchanged tile was written again");
            let mut nonzero = 0;
            for (shard, tile) in (0..shards).flat_map(|s| (0..2).map(move |t| (s, t))) {
                let a = each.read_accumulator(shard, tile).expect("read").expect("merged accumulator");
                let b = job.read_accumulator(shard, tile).expect("read").expect("checkpointed accumulator");
                assert_eq!(a.header, b.header, "{case}: shard {shard} tile {tile}");
                assert!(
                    a.sums.iter().zip(&b.sums).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{case}: shard {shard} tile {tile}"
                );
                assert!(
                    acc_file(&each, shard, tile) == acc_file(&job, shard, tile),
                    "{case}: shard {shard} tile {tile}"
                );
                nonzero += a.sums.iter().filter(|v| **v != 0.0).count();
            }
            assert!(nonzero > 0, "the comparison saw only zeros");
            assert_eq!(job.dropped().expect("dropped"), 3);
        }
    }
}

/// A checkpoint never replaces a tile's file with sums that lack a unit
/// the file holds (that unit would be lost): refused, naming the unit, and
/// nothing changes.
#[test]
fn a_checkpoint_that_would_lose_a_stored_unit_is_refused_and_changes_nothing() {
    use lux_coordinator::finalize::MergedVolume;
    let job = job_in_shards("checkpoint-guard", 12);
    let mut volume = MergedVolume::for_job(&job, 0).expect("a fresh one-shard job keeps its volume");
    let render =
        |u: usize| lux_common::render::render_unit(&job.job.scene, &job.job.settings, &job.units()[u]).expect("render");
    // Unit 2 (tile 0's second batch) merged into the store behind the volume's back.
    job.merge_traced(2, &mut render(2)).expect("merge");
    let path = job.dir().join("acc").join("s00000").join("t000000.acc");
    let before = std::fs::read(&path).expect("tile 0's accumulator");
    let mut hist = render(0);
    job.round_traced(0, &mut hist).expect("round");
    volume.add(0, &hist);
    let err = volume.checkpoint(&job).expect_err("would lose unit 2");
    assert!(err.to_string().contains("holds unit 2, which the new sums lack"), "{err}");
    assert_eq!(std::fs::read(&path).expect("read"), before);
    assert!(!job.is_done(0));
}

/// A traced sum a chunk could not carry (beyond f32) is refused as its
/// chunk would be, and nothing is merged.
#[test]
fn a_traced_sum_beyond_f32_is_refused_and_changes_nothing() {
    let job = merge_job("merge-beyond-f32");
    let unit = job.units()[1];
    let mut hist = lux_common::render::render_unit(&job.job.scene, &job.job.settings, &unit).expect("render");
    hist.data_mut()[7] = 1e39;
    let err = job.merge_traced(unit.index, &mut hist).expect_err("beyond f32");
    assert!(err.to_string().contains("does not fit a 32-bit float"), "{err}");
    assert!(!job.is_done(unit.index));
    for shard in 0..3 {
        assert!(job.read_accumulator(shard, unit.index as usize % 2).expect("read").is_none());
    }
}

/// A fresh `lux render` finalises from the volume it kept in memory while
/// merging; a rerun of the finished render (its store kept) finalises from
/// the store. Every output but render.json (timings) must be the same bytes:
/// the copy adds the same rounded values in the same order (4 batches of 2
/// samples per tile here, so the order matters).
#[test]
fn outputs_from_memory_equal_outputs_from_the_store() {
    let dir = temp_dir("from-memory");
    let data = dir.join("data");
    let run = |out: &std::path::Path| {
        let output = lux()
            .args(SMALL.iter().filter(|a| **a != "--no-video"))
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out)
            .env("LUX_LOG", "lux_coordinator::finalize=debug")
            .output()
            .expect("run lux");
        assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
        String::from_utf8_lossy(&output.stderr).into_owned()
    };
    let (fresh, rerun) = (dir.join("fresh"), dir.join("rerun"));
    assert!(run(&fresh).contains("from_memory=true"), "the fresh render did not finalise from memory");
    assert!(run(&rerun).contains("from_memory=false"), "the rerun did not finalise from the store");
    let names = lux_coordinator::store::list_regular_files(&fresh);
    assert_eq!(names, lux_coordinator::store::list_regular_files(&rerun));
    // 60 EXRs, 60 frames, steady.exr, steady.png, video.mp4, render.json.
    assert_eq!(names.len(), 124, "{names:?}");
    for name in names.iter().filter(|n| *n != "render.json") {
        let (a, b) = (std::fs::read(fresh.join(name)).expect("read"), std::fs::read(rerun.join(name)).expect("read"));
        assert!(a == b, "{name} differs between the render from memory and from the store");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
