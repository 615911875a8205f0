//! One job's durable state: its record, its accumulators and kept uploads, which units they hold, and merging a unit into them.
//!
//! An upload is checked, then kept as it came (one fsync'd file) and its
//! unit counts as merged; once a tile's kept uploads reach the tile's dense
//! f32 size they are folded into its accumulators. Readers see accumulator
//! plus kept uploads, so folding changes no value anyone reads.

use super::accumulator::{Accumulator, AccumulatorHeader};
use super::files::{atomic_write, io, replace_file};
use super::{JobRecord, StoreError};
use crate::job::Job;
use lux_common::chunk::{ChunkError, ChunkInfo, add_chunk_bins, read_chunk_summary, round_as_chunk, validate_chunk};
use lux_common::histogram::TileHistogram;
use lux_common::job::Unit;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The result of handing a chunk to a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ingest {
    /// The unit's samples are now in every shard.
    Merged,
    /// The unit was already merged; nothing changed.
    Duplicate,
}

/// An upload kept as it came, not yet folded into its tile's accumulators.
#[derive(Debug, Clone)]
struct KeptChunk {
    unit: u32,
    path: PathBuf,
    bytes: u64,
}

/// One job's durable state and its progress, rebuilt from disk on open.
#[derive(Debug)]
pub struct JobStore {
    pub job: Job,
    pub created_unix_ms: u64,
    /// Submission order among jobs created in the same millisecond.
    pub queue_seq: u64,
    /// Lease order (see [`JobStore::set_priority`]).
    pub(super) priority: std::sync::atomic::AtomicI64,
    /// Set by [`JobStore::delete`]: a merge waiting for its tile lock stops.
    pub(super) deleted: std::sync::atomic::AtomicBool,
    pub(super) dir: PathBuf,
    shard_bins: u32,
    units: Vec<Unit>,
    done: Mutex<Done>,
    /// Serialises merges into the same tile's accumulators.
    pub(super) tile_locks: Vec<Mutex<()>>,
}

/// Which units are merged, with a count and a low-water mark so progress
/// and "the next missing unit" need not scan the whole plan.
#[derive(Debug)]
struct Done {
    flags: Vec<bool>,
    count: usize,
    /// Every unit below this index is done.
    low: usize,
}

impl Done {
    fn new(flags: Vec<bool>) -> Done {
        let count = flags.iter().filter(|d| **d).count();
        let low = flags.iter().position(|d| !*d).unwrap_or(flags.len());
        Done { flags, count, low }
    }

    fn set(&mut self, unit: usize) {
        if !std::mem::replace(&mut self.flags[unit], true) {
            self.count += 1;
        }
        while self.low < self.flags.len() && self.flags[self.low] {
            self.low += 1;
        }
    }
}

impl JobStore {
    pub(super) fn open(dir: PathBuf) -> Result<JobStore, StoreError> {
        let record_path = dir.join("job.json");
        let text = fs::read(&record_path).map_err(io(&record_path))?;
        let record: JobRecord = serde_json::from_slice(&text)
            .map_err(|e| StoreError::Record { path: record_path.clone(), reason: e.to_string() })?;
        // DATA/jobs/<id>/ → DATA: the job's meshes are in the store's assets.
        let root = dir.parent().and_then(Path::parent).unwrap_or(&dir);
        let job = Job::with_assets(&record.spec, &super::StoreAssets::of_root(root))
            .map_err(|e| StoreError::Record { path: record_path.clone(), reason: e.to_string() })?;
        let units = job.units();
        let tiles = job.tile_count() as usize;
        let store = JobStore {
            created_unix_ms: record.created_unix_ms,
            queue_seq: record.queue_seq,
            priority: record.priority.into(),
            deleted: false.into(),
            shard_bins: record.shard_bins.clamp(1, job.settings.bins().count()),
            done: Mutex::new(Done::new(vec![false; units.len()])),
            tile_locks: (0..tiles).map(|_| Mutex::new(())).collect(),
            units,
            job,
            dir,
        };
        store.rebuild_progress()?;
        Ok(store)
    }

    /// Marks done every unit present in all shards of its tile.
    /// Lists each shard's directory rather than probing every (shard, tile)
    /// path: a new job with a million bins has no file to find, and a
    /// probe per path made creating it take seconds.
    fn rebuild_progress(&self) -> Result<(), StoreError> {
        let tiles = self.job.tile_count() as usize;
        let shards = self.shard_count();
        let mut count = vec![0u32; self.units.len()];
        for shard in 0..shards {
            let dir = self.shard_dir(shard);
            let entries = match fs::read_dir(&dir) {
                Ok(entries) => entries,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(source) => return Err(StoreError::Io { path: dir, source }),
            };
            for entry in entries {
                let entry = entry.map_err(io(&dir))?;
                let name = entry.file_name();
                // Only this job's accumulator names count (temporary files start with a dot).
                let tile = name.to_str().and_then(|n| n.strip_prefix('t')?.strip_suffix(".acc")?.parse::<usize>().ok());
                let Some(tile) = tile.filter(|&t| t < tiles) else { continue };
                let path = self.accumulator_path(shard, tile);
                let Ok(file) = fs::File::open(&path) else { continue };
                let header = Accumulator::read_header(std::io::BufReader::new(file))
                    .map_err(|source| StoreError::Accumulator { path: path.clone(), source })?;
                for u in header.units {
                    if let Some(c) = count.get_mut(u as usize) {
                        *c += 1;
                    }
                }
            }
        }
        // A kept upload holds its unit for every shard.
        let units_dir = self.dir.join("units");
        let tile_dirs = match fs::read_dir(&units_dir) {
            Ok(entries) => entries.collect::<Result<Vec<_>, _>>().map_err(io(&units_dir))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(source) => return Err(StoreError::Io { path: units_dir, source }),
        };
        for entry in tile_dirs {
            let tile = entry.file_name().to_str().and_then(|n| n.strip_prefix('t')?.parse::<usize>().ok());
            let Some(tile) = tile.filter(|&t| t < tiles) else { continue };
            for kept in self.kept_chunks(tile)? {
                count[kept.unit as usize] = shards as u32;
            }
        }
        *self.done.lock().expect("lock") = Done::new(count.into_iter().map(|c| c as usize == shards).collect());
        Ok(())
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where finalisation writes this job's outputs.
    pub fn out_dir(&self) -> PathBuf {
        self.dir.join("out")
    }

    /// Samples per pixel complete everywhere: whole batches merged for every tile.
    pub fn complete_spp(&self) -> u64 {
        let done = self.done.lock().expect("lock");
        let tiles = self.job.tile_count() as usize;
        // Units are batch-major: the batches wholly below the first missing unit.
        let complete_batches = (done.low / tiles.max(1)) as u64;
        (complete_batches * self.job.plan.batch_spp).min(self.job.settings.spp())
    }

    pub fn units(&self) -> &[Unit] {
        &self.units
    }

    pub fn shard_bins(&self) -> u32 {
        self.shard_bins
    }

    pub fn shard_count(&self) -> usize {
        self.job.settings.bins().count().div_ceil(self.shard_bins) as usize
    }

    /// Bins `first .. first + count` of shard `shard`.
    pub fn shard_range(&self, shard: usize) -> (u32, u32) {
        let first = shard as u32 * self.shard_bins;
        (first, self.shard_bins.min(self.job.settings.bins().count() - first))
    }

    fn shard_dir(&self, shard: usize) -> PathBuf {
        self.dir.join("acc").join(format!("s{shard:05}"))
    }

    fn accumulator_path(&self, shard: usize, tile: usize) -> PathBuf {
        self.shard_dir(shard).join(format!("t{tile:06}.acc"))
    }

    fn kept_dir(&self, tile: usize) -> PathBuf {
        self.dir.join("units").join(format!("t{tile:06}"))
    }

    fn kept_path(&self, tile: usize, unit: u32) -> PathBuf {
        self.kept_dir(tile).join(format!("u{unit:08}.exr"))
    }

    /// The uploads kept for `tile`, ascending by unit (names that are not
    /// one of this tile's units, temporary files among them, are skipped).
    fn kept_chunks(&self, tile: usize) -> Result<Vec<KeptChunk>, StoreError> {
        let dir = self.kept_dir(tile);
        let entries = match fs::read_dir(&dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => return Err(StoreError::Io { path: dir, source }),
        };
        let tiles = self.job.tile_count() as usize;
        let mut kept = Vec::new();
        for entry in entries {
            let entry = entry.map_err(io(&dir))?;
            let name = entry.file_name();
            let unit = name.to_str().and_then(|n| n.strip_prefix('u')?.strip_suffix(".exr")?.parse::<u32>().ok());
            let Some(unit) = unit.filter(|&u| (u as usize) < self.units.len() && u as usize % tiles == tile) else {
                continue;
            };
            let bytes = entry.metadata().map_err(io(&entry.path()))?.len();
            kept.push(KeptChunk { unit, path: entry.path(), bytes });
        }
        kept.sort_unstable_by_key(|k| k.unit);
        Ok(kept)
    }

    /// A tile's kept uploads are folded into its accumulators once their
    /// bytes reach this: the tile's dense f32 size, what one incompressible
    /// chunk of it weighs. So the kept files of a tile stay below that at
    /// rest (the store's disk bound, `budget.rs`), and a job of one batch
    /// (the default) keeps each unit as it came until it is finalised.
    fn fold_threshold_bytes(&self, tile: usize) -> u64 {
        self.units[tile].tile.pixel_count() as u64 * self.job.settings.bins().count() as u64 * 12
    }

    /// The header of (shard, tile) before any unit reached it.
    fn empty_header(&self, shard: usize, tile: usize) -> AccumulatorHeader {
        let (first_bin, bin_count) = self.shard_range(shard);
        AccumulatorHeader {
            job: self.job.id.clone(),
            tile: self.units[tile].tile,
            first_bin,
            bin_count,
            units: Vec::new(),
            dropped: 0,
        }
    }

    /// (units done, units in the plan).
    pub fn progress(&self) -> (usize, usize) {
        let done = self.done.lock().expect("lock");
        (done.count, done.flags.len())
    }

    pub fn is_done(&self, unit: u32) -> bool {
        self.done.lock().expect("lock").flags.get(unit as usize).copied().unwrap_or(false)
    }

    pub fn is_complete(&self) -> bool {
        let done = self.done.lock().expect("lock");
        done.count == done.flags.len()
    }

    /// Units not yet merged, in plan order.
    pub fn missing_units(&self) -> Vec<Unit> {
        let done = self.done.lock().expect("lock");
        self.units[done.low..].iter().filter(|u| !done.flags[u.index as usize]).copied().collect()
    }

    /// The first unit in plan order that is not merged and not `skip`ped.
    /// Starts at the first missing unit, so it costs the skipped units plus
    /// the done ones between the missing, not the whole plan.
    pub fn next_missing(&self, mut skip: impl FnMut(u32) -> bool) -> Option<Unit> {
        let done = self.done.lock().expect("lock");
        self.units[done.low..].iter().find(|u| !done.flags[u.index as usize] && !skip(u.index)).copied()
    }

    pub fn is_cancelled(&self) -> bool {
        self.dir.join("cancelled").exists()
    }

    /// Why the job failed, if a unit was quarantined (the `failed` marker).
    pub fn failed_reason(&self) -> Option<String> {
        fs::read_to_string(self.dir.join("failed")).ok().map(|r| r.trim_end().to_string())
    }

    /// Records that the job failed and why, so a restarted coordinator does
    /// not lease its units again. Removing the file makes it render again.
    pub fn mark_failed(&self, reason: &str) -> Result<(), StoreError> {
        atomic_write(&self.dir.join("failed"), format!("{reason}\n").as_bytes())
    }

    pub fn cancel(&self) -> Result<(), StoreError> {
        atomic_write(&self.dir.join("cancelled"), b"cancelled\n")
    }

    /// What a chunk for `unit` must say about itself.
    pub fn chunk_info(&self, unit: &Unit) -> ChunkInfo {
        ChunkInfo::for_unit(&self.job.id, *unit, &self.job.settings)
    }

    /// Validates a chunk for unit `unit_index` and, unless the unit is
    /// merged already, keeps it as it came (folded into the accumulators
    /// later: see the module note). Bad chunks change nothing.
    pub fn ingest(&self, unit_index: u32, bytes: &[u8]) -> Result<Ingest, StoreError> {
        let unit = self.mergeable_unit(unit_index)?;
        // Validate before anything else, duplicates included: a bad body is
        // an error even for a unit that is already merged.
        validate_chunk(bytes, &self.chunk_info(&unit))?;
        if self.is_done(unit_index) {
            return Ok(Ingest::Duplicate);
        }
        let tile = unit_index as usize % self.job.tile_count() as usize;
        let _guard = self.tile_locks[tile].lock().expect("lock");
        if self.deleted.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(StoreError::UnknownJob(self.job.id.clone()));
        }
        if self.is_done(unit_index) {
            return Ok(Ingest::Duplicate); // the same unit's other upload won the lock
        }
        replace_file(&self.kept_path(tile, unit_index), bytes)?;
        self.done.lock().expect("lock").set(unit_index as usize);
        let kept = self.kept_chunks(tile)?;
        if kept.iter().map(|k| k.bytes).sum::<u64>() >= self.fold_threshold_bytes(tile) {
            // The unit is kept either way: a fold that fails (a full disk)
            // leaves the kept files, and the tile's next upload tries again.
            if let Err(e) = self.fold(tile, &kept) {
                tracing::warn!(job = %self.job.id, tile, error = %e, "folding kept uploads into the accumulators failed");
            }
        }
        Ok(Ingest::Merged)
    }

    /// Adds a tile's kept uploads into its accumulators, then removes them;
    /// the caller holds the tile's lock. Each upload is decoded once, whole,
    /// into every shard that lacks it (not once per shard: a 1920 × 1080
    /// job has 40), adding the same values in the same order as a read.
    /// A crash in between leaves a unit both in an accumulator and kept:
    /// readers and the next fold go by the accumulator's unit list, so it
    /// counts once.
    fn fold(&self, tile: usize, kept: &[KeptChunk]) -> Result<(), StoreError> {
        let rect = self.units[tile].tile;
        let bins = self.job.settings.bins().count();
        let mut accs = Vec::with_capacity(self.shard_count());
        for shard in 0..self.shard_count() {
            let stored = self.stored_accumulator(shard, tile)?;
            let before = stored.as_ref().map(|a| a.header.units.len());
            let acc = stored.unwrap_or_else(|| Accumulator::empty(self.empty_header(shard, tile)));
            accs.push((acc, before));
        }
        let stride = bins as usize * 3;
        let mut whole = vec![0.0f64; rect.pixel_count() * stride];
        for kept in kept {
            if accs.iter().all(|(acc, _)| acc.header.units.binary_search(&kept.unit).is_ok()) {
                continue;
            }
            whole.fill(0.0);
            let info = self.chunk_info(&self.units[kept.unit as usize]);
            let file = fs::File::open(&kept.path).map_err(io(&kept.path))?;
            let dropped = add_chunk_bins(std::io::BufReader::new(file), &info, 0..bins, &mut whole)
                .map_err(|source| StoreError::KeptChunk { path: kept.path.clone(), source })?;
            for (acc, _) in accs.iter_mut() {
                add_unit(acc, kept.unit, &whole, dropped);
            }
        }
        for (shard, (acc, before)) in accs.iter().enumerate() {
            if Some(acc.header.units.len()) != *before {
                replace_file(&self.accumulator_path(shard, tile), &acc.encode())?;
            }
        }
        for k in kept {
            match fs::remove_file(&k.path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(StoreError::Io { path: k.path.clone(), source: e });
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// `stored` (the accumulator file of (shard, tile), if any) plus the kept
    /// uploads it does not list, in unit order; `None` if neither exists.
    fn with_kept(
        &self,
        shard: usize,
        tile: usize,
        stored: Option<Accumulator>,
        kept: &[KeptChunk],
    ) -> Result<Option<Accumulator>, StoreError> {
        let (first, count) = self.shard_range(shard);
        let mut acc = match stored {
            Some(acc) => acc,
            None if kept.is_empty() => return Ok(None),
            None => Accumulator::empty(self.empty_header(shard, tile)),
        };
        for kept in kept {
            let Err(position) = acc.header.units.binary_search(&kept.unit) else { continue };
            let info = self.chunk_info(&self.units[kept.unit as usize]);
            // Read through a seeking reader: only the parts of this shard's
            // bins are read, not the other shards' (a 1920 × 1080 job has 40).
            let file = fs::File::open(&kept.path).map_err(io(&kept.path))?;
            let dropped = add_chunk_bins(std::io::BufReader::new(file), &info, first..first + count, &mut acc.sums)
                .map_err(|source| StoreError::KeptChunk { path: kept.path.clone(), source })?;
            list_unit(&mut acc.header, position, kept.unit, dropped);
        }
        Ok(Some(acc))
    }

    /// Merges a unit traced in this process (`lux render`) without the chunk
    /// round trip: its sums are rounded to f32 as its chunk would carry them
    /// ([`round_as_chunk`]), so the store ends up with the same bytes as
    /// [`JobStore::ingest`] of that chunk. Same bookkeeping, same crash safety.
    /// `hist` is left rounded: what the store added.
    pub fn merge_traced(&self, unit_index: u32, hist: &mut TileHistogram) -> Result<Ingest, StoreError> {
        let unit = self.round_traced(unit_index, hist)?;
        self.merge(unit, hist)
    }

    /// Checks that `hist` is unit `unit_index`'s histogram and rounds it as
    /// its chunk would carry it: what [`JobStore::merge_traced`] adds, and
    /// what `lux render` adds to its volume in memory before a checkpoint
    /// writes it ([`JobStore::replace_tile`]).
    pub fn round_traced(&self, unit_index: u32, hist: &mut TileHistogram) -> Result<Unit, StoreError> {
        let unit = self.mergeable_unit(unit_index)?;
        if hist.rect() != unit.tile || hist.bins() != self.job.settings.bins().count() {
            return Err(StoreError::Chunk(ChunkError::Malformed(format!(
                "a histogram of {:?} × {} bins is not unit {unit_index}'s tile {:?} × {} bins",
                hist.rect(),
                hist.bins(),
                unit.tile,
                self.job.settings.bins().count()
            ))));
        }
        round_as_chunk(hist)?;
        Ok(unit)
    }

    /// Replaces tile `tile`'s accumulators (one per shard) with `sums` (a
    /// tile histogram's layout, every bin) over the sorted `units`, whose
    /// dropped contributions number `dropped`, and counts those units as
    /// merged: how `lux render` writes the volume it merged in memory
    /// (`finalize::MergedVolume::checkpoint`). Each shard's file may only
    /// grow: one listing a unit that `units` lacks is refused before any
    /// file is written, as that unit would be lost. A crash between two
    /// shards' files leaves the new units in some shards only, so they are
    /// not counted as merged when the store is opened again, as after a
    /// crash in [`JobStore::merge_traced`].
    pub fn replace_tile(&self, tile: usize, units: Vec<u32>, dropped: u64, sums: Vec<f64>) -> Result<(), StoreError> {
        let refuse = |reason: String| Err(StoreError::Checkpoint { tile, reason });
        if tile >= self.job.tile_count() as usize {
            return refuse(format!("the job has {} tiles", self.job.tile_count()));
        }
        let (rect, bins) = (self.units[tile].tile, self.job.settings.bins().count() as usize);
        if sums.len() != rect.pixel_count() * bins * 3 {
            return refuse(format!("{} sums for a {rect:?} × {bins} bins tile", sums.len()));
        }
        let tiles = self.job.tile_count() as usize;
        if let Some(u) = units.iter().find(|&&u| u as usize >= self.units.len() || u as usize % tiles != tile) {
            return refuse(format!("unit {u} is not one of this tile's"));
        }
        if !units.is_sorted_by(|a, b| a < b) {
            return refuse("the units are not listed once each, ascending".into());
        }
        let _guard = self.tile_locks[tile].lock().expect("lock");
        if self.deleted.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(StoreError::UnknownJob(self.job.id.clone()));
        }
        let shards = self.shard_count();
        for shard in 0..shards {
            if let Some(stored) = self.stored_header(shard, tile)?
                && let Some(u) = stored.units.iter().find(|u| units.binary_search(u).is_err())
            {
                return refuse(format!("the stored accumulator holds unit {u}, which the new sums lack"));
            }
        }
        let mut whole = Some(sums);
        for shard in 0..shards {
            let (first, count) = self.shard_range(shard);
            // As merging does: the dropped count on the first shard only.
            let header = AccumulatorHeader {
                units: units.clone(),
                dropped: if first == 0 { dropped } else { 0 },
                ..self.empty_header(shard, tile)
            };
            let sums = match shards {
                1 => whole.take().unwrap_or_default(),
                _ => {
                    let (from, to) = (first as usize * 3, (first + count) as usize * 3);
                    let all = whole.as_deref().unwrap_or_default();
                    all.chunks_exact(bins * 3).flat_map(|px| &px[from..to]).copied().collect()
                }
            };
            replace_file(&self.accumulator_path(shard, tile), &Accumulator { header, sums }.encode())?;
        }
        let mut done = self.done.lock().expect("lock");
        for u in units {
            done.set(u as usize);
        }
        Ok(())
    }

    fn mergeable_unit(&self, unit_index: u32) -> Result<Unit, StoreError> {
        let unit = *self.units.get(unit_index as usize).ok_or_else(|| StoreError::UnknownUnit {
            job: self.job.id.clone(),
            unit: unit_index,
            units: self.units.len(),
        })?;
        if self.is_cancelled() {
            return Err(StoreError::Cancelled(self.job.id.clone()));
        }
        Ok(unit)
    }

    /// Adds a checked histogram of `unit` into every shard that lacks it,
    /// under the tile's lock (merges of other tiles run meanwhile): what
    /// [`JobStore::merge_traced`] does, with no chunk to keep.
    fn merge(&self, unit: Unit, decoded: &TileHistogram) -> Result<Ingest, StoreError> {
        let unit_index = unit.index;
        if self.is_done(unit_index) {
            return Ok(Ingest::Duplicate);
        }
        let tiles = self.job.tile_count() as usize;
        let tile = unit_index as usize % tiles;
        let _guard = self.tile_locks[tile].lock().expect("lock");
        if self.deleted.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(StoreError::UnknownJob(self.job.id.clone()));
        }
        let mut merged_any = false;
        for shard in 0..self.shard_count() {
            let mut acc = self
                .stored_accumulator(shard, tile)?
                .unwrap_or_else(|| Accumulator::empty(self.empty_header(shard, tile)));
            // false: this shard already has the unit (a crash between shards, or a retry)
            if add_unit(&mut acc, unit_index, decoded.data(), decoded.dropped) {
                replace_file(&self.accumulator_path(shard, tile), &acc.encode())?;
                merged_any = true;
            }
        }
        self.done.lock().expect("lock").set(unit_index as usize);
        Ok(if merged_any { Ingest::Merged } else { Ingest::Duplicate })
    }

    /// The sums of (shard, tile) over every merged unit (its accumulator and
    /// the tile's kept uploads), if any unit has reached it.
    pub fn read_accumulator(&self, shard: usize, tile: usize) -> Result<Option<Accumulator>, StoreError> {
        // Under the tile's lock: a fold between reading the accumulator and
        // listing the kept files would hide the units it moved.
        let _guard = self.tile_locks[tile].lock().expect("lock");
        let kept = self.kept_chunks(tile)?;
        self.with_kept(shard, tile, self.stored_accumulator(shard, tile)?, &kept)
    }

    /// The accumulator file of (shard, tile) alone, if there is one.
    /// One of another job, tile or shard (a file copied in by hand) is an
    /// error: its sums would be added in the wrong layout.
    fn stored_accumulator(&self, shard: usize, tile: usize) -> Result<Option<Accumulator>, StoreError> {
        let path = self.accumulator_path(shard, tile);
        let acc = match fs::read(&path) {
            Ok(bytes) => {
                Accumulator::decode(&bytes).map_err(|source| StoreError::Accumulator { path: path.clone(), source })?
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreError::Io { path, source: e }),
        };
        self.check_stored_header(shard, tile, &acc.header, path)?;
        Ok(Some(acc))
    }

    /// The header of the accumulator file of (shard, tile) alone, if there
    /// is one (checked as [`JobStore::stored_accumulator`] checks it); the
    /// caller holds the tile's lock.
    fn stored_header(&self, shard: usize, tile: usize) -> Result<Option<AccumulatorHeader>, StoreError> {
        let path = self.accumulator_path(shard, tile);
        match fs::File::open(&path) {
            Ok(file) => {
                let header = Accumulator::read_header(std::io::BufReader::new(file))
                    .map_err(|source| StoreError::Accumulator { path: path.clone(), source })?;
                self.check_stored_header(shard, tile, &header, path)?;
                Ok(Some(header))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::Io { path, source }),
        }
    }

    /// Refuses the header of an accumulator file of another job, tile or
    /// shard (a file copied in by hand) found at (shard, tile)'s `path`.
    fn check_stored_header(
        &self,
        shard: usize,
        tile: usize,
        h: &AccumulatorHeader,
        path: PathBuf,
    ) -> Result<(), StoreError> {
        let (first, count) = self.shard_range(shard);
        if h.job != self.job.id || h.tile != self.units[tile].tile || h.first_bin != first || h.bin_count != count {
            return Err(StoreError::ForeignAccumulator { path });
        }
        Ok(())
    }

    /// The header [`JobStore::read_accumulator`] would give for (shard, tile),
    /// if any unit has reached it, without reading sums (of the kept uploads
    /// only their EXR headers, and only for shard 0, which counts `dropped`).
    pub fn read_accumulator_header(&self, shard: usize, tile: usize) -> Result<Option<AccumulatorHeader>, StoreError> {
        let _guard = self.tile_locks[tile].lock().expect("lock");
        let stored = self.stored_header(shard, tile)?;
        let kept = self.kept_chunks(tile)?;
        let mut header = match stored {
            Some(header) => header,
            None if kept.is_empty() => return Ok(None),
            None => self.empty_header(shard, tile),
        };
        for k in kept {
            let Err(position) = header.units.binary_search(&k.unit) else { continue };
            // Only the first shard counts `dropped`: the others need no read.
            let dropped = if header.first_bin == 0 {
                let file = fs::File::open(&k.path).map_err(io(&k.path))?;
                let info = self.chunk_info(&self.units[k.unit as usize]);
                read_chunk_summary(std::io::BufReader::new(file), &info)
                    .map_err(|source| StoreError::KeptChunk { path: k.path.clone(), source })?
                    .dropped
            } else {
                0
            };
            list_unit(&mut header, position, k.unit, dropped);
        }
        Ok(Some(header))
    }

    /// Total dropped contributions of merged units.
    pub fn dropped(&self) -> Result<u64, StoreError> {
        let mut total = 0;
        for tile in 0..self.job.tile_count() as usize {
            total += self.read_accumulator_header(0, tile)?.map_or(0, |h| h.dropped);
        }
        Ok(total)
    }
}

/// Adds one unit's sums to `acc` unless it lists the unit already, and lists
/// it: `records` holds every bin of each pixel of the tile (RGB, pixel-major,
/// as a tile histogram), of which `acc` takes its shard's bins; `dropped`
/// counts on the first shard only. Whether it added.
fn add_unit(acc: &mut Accumulator, unit: u32, records: &[f64], dropped: u64) -> bool {
    let Err(position) = acc.header.units.binary_search(&unit) else { return false };
    let (first, stride) = (acc.header.first_bin as usize * 3, acc.header.bin_count as usize * 3);
    let record_len = records.len() / acc.header.tile.pixel_count().max(1);
    for (sums, px) in acc.sums.chunks_exact_mut(stride).zip(records.chunks_exact(record_len)) {
        for (s, v) in sums.iter_mut().zip(&px[first..first + stride]) {
            *s += v;
        }
    }
    list_unit(&mut acc.header, position, unit, dropped);
    true
}

/// Lists `unit` at `position` of the header's sorted unit list; its
/// `dropped` count is kept by the first shard only (so each counts once).
fn list_unit(header: &mut AccumulatorHeader, position: usize, unit: u32, dropped: u64) {
    header.units.insert(position, unit);
    if header.first_bin == 0 {
        header.dropped += dropped;
    }
}
