//! Uploads kept as they came and folded into the accumulators later (ARCHITECTURE.md, "The store"): what is read does not depend on whether a fold happened, a crash while folding counts each unit once, and a reopened store counts kept units as merged.

use crate::support::{accumulator_units, assert_each_unit_merged_once, kept_units, temp_dir};
use lux_common::chunk::{decode_chunk, encode_chunk};
use lux_coordinator::store::{Ingest, JobStore, Store};
use std::path::{Path, PathBuf};

/// 16 × 8 pixels in two 8 × 8 tiles, 12 bins in 3 shards of 4, 6 batches of
/// 1 spp: 12 units, and a tile's uploads reach its fold threshold
/// (8 × 8 × 12 × 12 bytes) every few units.
fn job(dir: &Path) -> JobStore {
    let store = Store::with_shard_budget(dir, 16 * 8 * 4 * 24).expect("store");
    let mut spec = lux_common::job::JobSpec { tile: 8, batch_spp: Some(1), ..Default::default() };
    (spec.settings.width, spec.settings.height, spec.settings.spp, spec.settings.bins) = (16, 8, 6, 12);
    spec.settings.dt_ps = 1000.0;
    let job = store.create_job(&spec).expect("job");
    assert_eq!((job.shard_count(), job.units().len()), (3, 12));
    job
}

/// Every unit's chunk, in parts of 5 bins: not the store's shards of 4, so
/// reading a shard crosses the chunk's parts.
fn chunks(job: &JobStore) -> Vec<Vec<u8>> {
    job.units()
        .iter()
        .map(|unit| {
            let hist = lux_common::render::render_unit(&job.job.scene, &job.job.settings, unit).expect("render");
            encode_chunk(&hist, &job.chunk_info(unit), 5).expect("encode")
        })
        .collect()
}

/// What (shard, tile) must read once units `0..=last` are merged: their
/// decoded chunks added in unit order (the order the store adds them in
/// when they arrive in that order, so the sums are exact).
fn expected(job: &JobStore, chunks: &[Vec<u8>], last: u32, shard: usize, tile: usize) -> Vec<f64> {
    let (first, count) = job.shard_range(shard);
    let mut sums = Vec::new();
    for unit in job.units().iter().filter(|u| u.index <= last && u.index as usize % 2 == tile) {
        let hist = decode_chunk(&chunks[unit.index as usize], &job.chunk_info(unit)).expect("decode");
        let records = hist.data().chunks_exact(hist.pixel_stride());
        let shard_part = records.flat_map(|px| &px[first as usize * 3..(first + count) as usize * 3]);
        let values: Vec<f64> = shard_part.copied().collect();
        if sums.is_empty() {
            sums = vec![0.0; values.len()];
        }
        sums.iter_mut().zip(values).for_each(|(s, v)| *s += v);
    }
    sums
}

fn assert_reads(job: &JobStore, chunks: &[Vec<u8>], last: u32, when: &str) {
    for shard in 0..3 {
        for tile in 0..2 {
            if last == 0 && tile == 1 {
                assert!(job.read_accumulator(shard, tile).expect("read").is_none(), "{when}: a tile with no unit");
                assert!(job.read_accumulator_header(shard, tile).expect("header").is_none(), "{when}");
                continue;
            }
            let acc = job.read_accumulator(shard, tile).expect("read").expect("a merged tile");
            let want = expected(job, chunks, last, shard, tile);
            assert!(
                acc.sums.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()) && acc.sums.len() == want.len(),
                "{when}: shard {shard} tile {tile} reads other sums"
            );
            let units: Vec<u32> = (0..=last).filter(|u| *u as usize % 2 == tile).collect();
            assert_eq!(acc.header.units, units, "{when}: shard {shard} tile {tile}");
            let header = job.read_accumulator_header(shard, tile).expect("header").expect("a merged tile");
            assert_eq!(header.units, acc.header.units, "{when}: the header alone lists other units");
        }
    }
}

/// Every unit in order: after each upload every shard of every tile reads
/// exactly the sums of the units merged so far, both while they are kept
/// and after they were folded in (both states are seen).
#[test]
fn reads_are_the_same_before_and_after_uploads_are_folded_in() {
    let dir = temp_dir("kept-fold");
    let job = job(&dir);
    let chunks = chunks(&job);
    let (mut seen_kept, mut seen_folded) = (false, false);
    for unit in 0..12u32 {
        assert_eq!(job.ingest(unit, &chunks[unit as usize]).expect("ingest"), Ingest::Merged);
        assert_eq!(job.ingest(unit, &chunks[unit as usize]).expect("again"), Ingest::Duplicate);
        seen_kept |= kept_units(&dir, &job.job.id).iter().any(|(_, units)| !units.is_empty());
        seen_folded |= !accumulator_units(&dir, &job.job.id).is_empty();
        assert_reads(&job, &chunks, unit, &format!("after unit {unit}"));
    }
    assert!(seen_kept && seen_folded, "kept {seen_kept}, folded {seen_folded}: the test saw one state only");
    assert!(job.is_complete());
    assert_each_unit_merged_once(&dir, &job.job.id, 12, 2);
    let reopened = Store::open(&dir).expect("store").open_job(&job.job.id).expect("job");
    assert!(reopened.is_complete(), "a reopened store lost kept units");
    assert_reads(&reopened, &chunks, 11, "reopened");
    // An accumulator copied over another tile's is refused, not added in the wrong layout.
    let shard0 = job.dir().join("acc").join("s00000");
    let (from, to) = if shard0.join("t000000.acc").exists() { (0, 1) } else { (1, 0) };
    std::fs::copy(shard0.join(format!("t{from:06}.acc")), shard0.join(format!("t{to:06}.acc"))).expect("copy");
    let err = reopened.read_accumulator(0, to).expect_err("a foreign accumulator");
    assert!(err.to_string().contains("does not belong to this job or tile"), "{err}");
    // Regression: the header-only read (progress views, `dropped`) took it as this tile's.
    let err = reopened.read_accumulator_header(0, to).expect_err("a foreign accumulator's header");
    assert!(err.to_string().contains("does not belong to this job or tile"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The files under `dir`, with their bytes.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().filter_map(|e| e.ok()) {
        if entry.path().is_dir() {
            out.extend(files(&entry.path()));
        } else {
            out.push((entry.path(), std::fs::read(entry.path()).expect("read")));
        }
    }
    out
}

/// A coordinator killed in the middle of a fold: the first shards' new
/// accumulators written, a later shard's not, the kept uploads not removed.
/// Each unit must still count once: in the reads, on reopening, and in the
/// next fold, which finishes the job.
#[test]
fn a_crash_while_folding_counts_each_unit_once() {
    let dir = temp_dir("kept-crash");
    let job = job(&dir);
    let chunks = chunks(&job);
    let job_dir = job.dir().to_path_buf();
    let mut folded_at = None;
    for unit in 0..12u32 {
        let (kept_before, acc_before) = (files(&job_dir.join("units")), files(&job_dir.join("acc").join("s00001")));
        job.ingest(unit, &chunks[unit as usize]).expect("ingest");
        let folded = kept_before.iter().any(|(path, _)| !path.exists());
        if folded {
            // Undo the fold's last steps: the kept files come back, and
            // shard 1 goes back to what it held before.
            for (path, bytes) in kept_before.iter().filter(|(path, _)| !path.exists()) {
                std::fs::write(path, bytes).expect("restore kept upload");
            }
            let tile = unit as usize % 2;
            let own = job_dir.join("units").join(format!("t{tile:06}")).join(format!("u{unit:08}.exr"));
            std::fs::write(own, &chunks[unit as usize]).expect("restore the folding upload");
            let shard1 = job_dir.join("acc").join("s00001").join(format!("t{tile:06}.acc"));
            match acc_before.iter().find(|(path, _)| *path == shard1) {
                Some((_, bytes)) => std::fs::write(&shard1, bytes).expect("restore shard 1"),
                None => std::fs::remove_file(&shard1).expect("remove shard 1"),
            }
            folded_at = Some(unit);
            break;
        }
    }
    let last = folded_at.expect("no upload folded: the threshold is not reached by this job");
    assert_reads(&job, &chunks, last, "after the interrupted fold");
    let reopened = Store::open(&dir).expect("store").open_job(&job.job.id).expect("job");
    assert_eq!(reopened.progress(), ((last + 1) as usize, 12), "reopened");
    assert_reads(&reopened, &chunks, last, "reopened after the interrupted fold");
    for unit in last + 1..12 {
        assert_eq!(reopened.ingest(unit, &chunks[unit as usize]).expect("ingest"), Ingest::Merged);
        assert_reads(&reopened, &chunks, unit, &format!("after unit {unit}"));
    }
    assert!(reopened.is_complete());
    assert_each_unit_merged_once(&dir, &job.job.id, 12, 2);
    let _ = std::fs::remove_dir_all(&dir);
}
