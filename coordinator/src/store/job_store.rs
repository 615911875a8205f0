//! One job's durable state: its record, its accumulators, which units they hold, and merging a chunk into them.

use super::accumulator::{Accumulator, AccumulatorHeader};
use super::files::{atomic_write, io, replace_file};
use super::{JobRecord, StoreError};
use crate::job::Job;
use lux_common::chunk::{ChunkError, ChunkInfo, decode_chunk, round_as_chunk};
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

    /// Validates a chunk for unit `unit_index` and merges it into every
    /// shard that does not hold it yet. Bad chunks change nothing.
    pub fn ingest(&self, unit_index: u32, bytes: &[u8]) -> Result<Ingest, StoreError> {
        let unit = self.mergeable_unit(unit_index)?;
        // Validate before anything else, duplicates included: a bad body is
        // an error even for a unit that is already merged.
        let decoded = decode_chunk(bytes, &self.chunk_info(&unit))?;
        self.merge(unit, &decoded)
    }

    /// Merges a unit traced in this process (`lux render`) without the chunk
    /// round trip: its sums are rounded to f32 as its chunk would carry them
    /// ([`round_as_chunk`]), so the store ends up with the same bytes as
    /// [`JobStore::ingest`] of that chunk. Same bookkeeping, same crash safety.
    /// `hist` is left rounded: what the store added.
    pub fn merge_traced(&self, unit_index: u32, hist: &mut TileHistogram) -> Result<Ingest, StoreError> {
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
        self.merge(unit, hist)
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
    /// under the tile's lock (merges of other tiles run meanwhile).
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
        let stride = decoded.pixel_stride();
        let mut merged_any = false;
        for shard in 0..self.shard_count() {
            let (first, count) = self.shard_range(shard);
            let path = self.accumulator_path(shard, tile);
            let mut acc = match fs::read(&path) {
                Ok(bytes) => {
                    let acc = Accumulator::decode(&bytes)
                        .map_err(|source| StoreError::Accumulator { path: path.clone(), source })?;
                    if acc.header.job != self.job.id || acc.header.tile != unit.tile || acc.header.first_bin != first {
                        return Err(StoreError::ForeignAccumulator { path });
                    }
                    acc
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Accumulator::empty(AccumulatorHeader {
                    job: self.job.id.clone(),
                    tile: unit.tile,
                    first_bin: first,
                    bin_count: count,
                    units: Vec::new(),
                    dropped: 0,
                }),
                Err(e) => return Err(StoreError::Io { path, source: e }),
            };
            let Err(position) = acc.header.units.binary_search(&unit_index) else {
                continue; // this shard already has the unit (a crash between shards, or a retry)
            };
            let acc_stride = count as usize * 3;
            for (px, sums) in decoded.data().chunks_exact(stride).zip(acc.sums.chunks_exact_mut(acc_stride)) {
                for (s, v) in sums.iter_mut().zip(&px[first as usize * 3..(first + count) as usize * 3]) {
                    *s += v;
                }
            }
            acc.header.units.insert(position, unit_index);
            if shard == 0 {
                acc.header.dropped += decoded.dropped;
            }
            replace_file(&path, &acc.encode())?;
            merged_any = true;
        }
        self.done.lock().expect("lock").set(unit_index as usize);
        Ok(if merged_any { Ingest::Merged } else { Ingest::Duplicate })
    }

    /// The accumulator of (shard, tile), if any unit has reached it.
    pub fn read_accumulator(&self, shard: usize, tile: usize) -> Result<Option<Accumulator>, StoreError> {
        let path = self.accumulator_path(shard, tile);
        match fs::read(&path) {
            Ok(bytes) => {
                Accumulator::decode(&bytes).map(Some).map_err(|source| StoreError::Accumulator { path, source })
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(StoreError::Io { path, source: e }),
        }
    }

    /// The header of the accumulator of (shard, tile), if any unit has reached it (its data is not read).
    pub fn read_accumulator_header(&self, shard: usize, tile: usize) -> Result<Option<AccumulatorHeader>, StoreError> {
        let path = self.accumulator_path(shard, tile);
        match fs::File::open(&path) {
            Ok(file) => Accumulator::read_header(std::io::BufReader::new(file))
                .map(Some)
                .map_err(|source| StoreError::Accumulator { path, source }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(StoreError::Io { path, source: e }),
        }
    }

    /// Total dropped contributions of merged units.
    pub fn dropped(&self) -> Result<u64, StoreError> {
        let mut total = 0;
        for tile in 0..self.job.tile_count() as usize {
            let path = self.accumulator_path(0, tile);
            if let Ok(file) = fs::File::open(&path) {
                total += Accumulator::read_header(std::io::BufReader::new(file))
                    .map_err(|source| StoreError::Accumulator { path, source })?
                    .dropped;
            }
        }
        Ok(total)
    }
}
