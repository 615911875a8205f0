//! The EXR chunk codec: a tile histogram as a valid OpenEXR file, and its strict decoder.
//!
//! Layout (ARCHITECTURE.md, "The EXR chunk"):
//! - one part per time-bin shard, named `bins_FIRST-LAST`;
//! - display window = the full frame, data window = the tile's rectangle;
//! - channels `tNNNN.R`, `tNNNN.G`, `tNNNN.B` per bin (absolute bin index,
//!   zero-padded to at least 4 digits), 32-bit float, ZIP compression;
//! - values are sums of sample contributions (divide by the job's total
//!   samples per pixel for radiance);
//! - on every part a string-vector attribute `lux.chunk` of `key=value`
//!   entries: `job`, `unit`, `sampleStart`, `sampleCount`, `bins`,
//!   `dropped`, `firstBin`, `binCount`.
//!
//! Decoding checks every one of these against what the receiver expects and
//! answers a typed [`ChunkError`]; it never panics and never returns partial data.

use crate::histogram::TileHistogram;
use crate::job::{TileRect, Unit};
use exr::prelude::*;
use std::collections::HashMap;
use std::io::Cursor;
use std::result::Result;

/// Everything a chunk's headers say; what the encoder writes and the decoder checks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkInfo {
    pub job_id: String,
    pub unit: Unit,
    pub frame_width: u32,
    pub frame_height: u32,
    /// The job's total bin count; the chunk carries all of them.
    pub bins: u32,
}

impl ChunkInfo {
    /// What a chunk of `unit` of the job `job_id`, rendered with `settings`, says about itself.
    pub fn for_unit(job_id: &str, unit: Unit, settings: &crate::settings::RenderSettings) -> ChunkInfo {
        ChunkInfo {
            job_id: job_id.to_string(),
            unit,
            frame_width: settings.width(),
            frame_height: settings.height(),
            bins: settings.bins().count(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChunkError {
    #[error("not a readable OpenEXR file: {0}")]
    Malformed(String),
    #[error("unsupported EXR layout: {0}")]
    Unsupported(String),
    #[error("compression {0} is lossy; chunks must use a lossless one (none, RLE, ZIP, ZIPS, PIZ)")]
    LossyCompression(String),
    #[error("display window {found} does not match the {expected_width}×{expected_height} frame")]
    DisplayWindow { found: String, expected_width: u32, expected_height: u32 },
    #[error("data window {found} does not match the unit's tile {expected:?}")]
    DataWindow { found: String, expected: TileRect },
    #[error("header field {name} is missing (from the lux.chunk attribute)")]
    MissingAttribute { name: String },
    #[error("header field {name}: expected {expected}, found {found}")]
    AttributeMismatch { name: String, expected: String, found: String },
    #[error("channel {0} is missing")]
    MissingChannel(String),
    #[error("channel {0} is not expected in this chunk")]
    UnexpectedChannel(String),
    #[error("channel {channel} holds {found} samples; chunks use 32-bit float")]
    ChannelType { channel: String, found: String },
    #[error("the parts' bin ranges do not cover bins 0..{bins} exactly once")]
    ShardCoverage { bins: u32 },
    #[error("channel {channel} at pixel ({x}, {y}) is not finite")]
    NonFinite { channel: String, x: u32, y: u32 },
    #[error("channel {channel} at pixel ({x}, {y}) is negative ({value})")]
    Negative { channel: String, x: u32, y: u32, value: f32 },
    #[error("value {value} at tile pixel ({x}, {y}) bin {bin} does not fit a 32-bit float")]
    NotRepresentable { value: f64, x: u32, y: u32, bin: u32 },
    #[error("shard size must be ≥ 1 bin")]
    ZeroShard,
    #[error("job ids in chunks must be non-empty printable ASCII without spaces")]
    InvalidJobId,
}

/// Digits of the bin number in channel names.
fn bin_digits(bins: u32) -> usize {
    bins.saturating_sub(1).to_string().len().max(4)
}

/// Channel name of bin `k`, colour channel `c` (0 = R, 1 = G, 2 = B).
pub fn channel_name(bins: u32, k: u32, c: usize) -> String {
    format!("t{k:0width$}.{}", ["R", "G", "B"][c], width = bin_digits(bins))
}

/// The one custom header attribute of every part: a string vector of
/// `key=value` entries in this fixed order. One ordered attribute, not eight
/// separate ones, because the exr crate writes separate custom attributes in
/// hash-map order, and a re-encoded unit must give identical bytes.
pub const CHUNK_ATTRIBUTE: &str = "lux.chunk";
pub const FIELD_JOB: &str = "job";
pub const FIELD_UNIT: &str = "unit";
pub const FIELD_SAMPLE_START: &str = "sampleStart";
pub const FIELD_SAMPLE_COUNT: &str = "sampleCount";
pub const FIELD_BINS: &str = "bins";
pub const FIELD_DROPPED: &str = "dropped";
pub const FIELD_FIRST_BIN: &str = "firstBin";
pub const FIELD_BIN_COUNT: &str = "binCount";
const FIELDS: [&str; 8] = [
    FIELD_JOB,
    FIELD_UNIT,
    FIELD_SAMPLE_START,
    FIELD_SAMPLE_COUNT,
    FIELD_BINS,
    FIELD_DROPPED,
    FIELD_FIRST_BIN,
    FIELD_BIN_COUNT,
];

/// A chunk as an in-memory OpenEXR image (one layer per shard), before
/// compression. Public so tools and tests can inspect or alter a chunk.
pub type ChunkImage = Image<Layers<AnyChannels<FlatSamples>>>;

/// Encodes `hist` (which must be the unit's tile with `info.bins` bins) as an
/// OpenEXR file with one part per `shard_bins` bins.
pub fn encode_chunk(hist: &TileHistogram, info: &ChunkInfo, shard_bins: u32) -> Result<Vec<u8>, ChunkError> {
    write_chunk_image(&chunk_image(hist, info, shard_bins)?)
}

/// Compresses and serialises a chunk image.
pub fn write_chunk_image(image: &ChunkImage) -> Result<Vec<u8>, ChunkError> {
    let mut out = Cursor::new(Vec::new());
    image.write().to_buffered(&mut out).map_err(|e| ChunkError::Malformed(format!("encoding failed: {e}")))?;
    Ok(out.into_inner())
}

/// The image [`encode_chunk`] writes.
pub fn chunk_image(hist: &TileHistogram, info: &ChunkInfo, shard_bins: u32) -> Result<ChunkImage, ChunkError> {
    if shard_bins == 0 {
        return Err(ChunkError::ZeroShard);
    }
    if info.job_id.is_empty() || !info.job_id.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(ChunkError::InvalidJobId);
    }
    let rect = hist.rect();
    assert_eq!(rect, info.unit.tile, "histogram is not the unit's tile");
    assert_eq!(hist.bins(), info.bins, "histogram bin count differs from the job's");
    let bins = info.bins;
    let pixels = rect.pixel_count();

    let shared =
        ImageAttributes::new(IntegerBounds::new((0, 0), (info.frame_width as usize, info.frame_height as usize)));

    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let mut layers = Layers::new();
    let mut first = 0u32;
    while first < bins {
        let count = shard_bins.min(bins - first);
        let mut channels = Vec::with_capacity(count as usize * 3);
        for k in first..first + count {
            for c in 0..3 {
                let mut samples = Vec::with_capacity(pixels);
                for (i, px) in hist.data().chunks_exact(hist.pixel_stride()).enumerate() {
                    let v = px[k as usize * 3 + c];
                    let f = v as f32;
                    if !f.is_finite() {
                        let (x, y) = ((i % rect.width as usize) as u32, (i / rect.width as usize) as u32);
                        return Err(ChunkError::NotRepresentable { value: v, x, y, bin: k });
                    }
                    samples.push(f);
                }
                channels.push(AnyChannel::new(channel_name(bins, k, c).as_str(), FlatSamples::F32(samples)));
            }
        }
        let mut attributes = LayerAttributes::named(format!("bins_{first}-{}", first + count - 1).as_str());
        attributes.layer_position = Vec2(rect.x0 as i32, rect.y0 as i32);
        // Every part carries the job's fields, so one part read alone is self-describing.
        let values = [
            info.job_id.clone(),
            info.unit.index.to_string(),
            info.unit.samples.start.to_string(),
            info.unit.samples.count.to_string(),
            bins.to_string(),
            hist.dropped.to_string(),
            first.to_string(),
            count.to_string(),
        ];
        let mut entries = Vec::with_capacity(FIELDS.len());
        for (key, value) in FIELDS.iter().zip(values) {
            entries.push(Text::new_or_none(format!("{key}={value}")).ok_or(ChunkError::InvalidJobId)?);
        }
        attributes.other.insert(Text::from(CHUNK_ATTRIBUTE), AttributeValue::TextVector(entries));
        layers.push(Layer::new(
            (rect.width as usize, rect.height as usize),
            attributes,
            encoding,
            AnyChannels::sort(channels.into()),
        ));
        first += count;
    }
    Ok(Image::from_layers(shared, layers))
}

/// Rounds every sum of `hist` to the 32-bit float its chunk would carry, as
/// encoding then decoding would, without the EXR round trip: `lux render`
/// merges its traced units this way, so its volume equals the one the same
/// units make through chunks. Fails, leaving `hist` unusable, on a sum that
/// [`encode_chunk`] or [`decode_chunk`] would refuse (beyond f32, or negative).
pub fn round_as_chunk(hist: &mut TileHistogram) -> Result<(), ChunkError> {
    let (width, stride, bins) = (hist.rect().width as usize, hist.pixel_stride(), hist.bins());
    for (i, v) in hist.data_mut().iter_mut().enumerate() {
        let f = *v as f32;
        if !f.is_finite() || f < 0.0 {
            let (px, k, c) = (i / stride, ((i % stride) / 3) as u32, i % 3);
            let (x, y) = ((px % width) as u32, (px / width) as u32);
            return Err(if f < 0.0 {
                ChunkError::Negative { channel: channel_name(bins, k, c), x, y, value: f }
            } else {
                ChunkError::NotRepresentable { value: *v, x, y, bin: k }
            });
        }
        *v = f as f64;
    }
    Ok(())
}

/// Decodes and checks a chunk against what the receiver expects.
pub fn decode_chunk(bytes: &[u8], expected: &ChunkInfo) -> Result<TileHistogram, ChunkError> {
    // The exr crate reports malformed input as errors; the catch is a second
    // line of defence, since a decoder that panics on hostile bytes would take
    // its caller down with it.
    match std::panic::catch_unwind(|| decode_unguarded(bytes, expected)) {
        Ok(result) => result,
        Err(_) => Err(ChunkError::Malformed("the EXR decoder failed on this input".into())),
    }
}

fn malformed(e: exr::error::Error) -> ChunkError {
    ChunkError::Malformed(e.to_string())
}

/// One part of a chunk whose headers were checked: its index among the
/// file's headers and the bins it holds.
#[derive(Debug, Clone, Copy)]
struct CheckedPart {
    layer: usize,
    first: u32,
    count: u32,
}

/// What a chunk's headers say once they match the expectation: parts that
/// cover the job's bins exactly once, and the dropped count they agree on.
struct CheckedHeaders {
    parts: Vec<CheckedPart>,
    dropped: u64,
}

/// Checks every header of a chunk against what the receiver expects; nothing
/// is decompressed before this passes.
fn check_headers(meta: &exr::meta::MetaData, expected: &ChunkInfo) -> Result<CheckedHeaders, ChunkError> {
    let tile = expected.unit.tile;
    let bins = expected.bins;
    let mut parts: Vec<CheckedPart> = Vec::new();
    let mut dropped: Option<u64> = None;
    for (layer, header) in meta.headers.iter().enumerate() {
        if header.deep {
            return Err(ChunkError::Unsupported("deep data".into()));
        }
        if header.compression.may_loose_data() {
            return Err(ChunkError::LossyCompression(format!("{:?}", header.compression)));
        }
        if let exr::meta::BlockDescription::Tiles(t) = header.blocks {
            if t.level_mode != exr::meta::attribute::LevelMode::Singular {
                return Err(ChunkError::Unsupported("mip or rip maps".into()));
            }
        }
        let display = header.shared_attributes.display_window;
        if display.position != Vec2(0, 0)
            || display.size != Vec2(expected.frame_width as usize, expected.frame_height as usize)
        {
            return Err(ChunkError::DisplayWindow {
                found: format!("{:?} + {:?}", display.position, display.size),
                expected_width: expected.frame_width,
                expected_height: expected.frame_height,
            });
        }
        let pos = header.own_attributes.layer_position;
        let size = header.layer_size;
        if pos != Vec2(tile.x0 as i32, tile.y0 as i32) || size != Vec2(tile.width as usize, tile.height as usize) {
            return Err(ChunkError::DataWindow { found: format!("origin {pos:?} size {size:?}"), expected: tile });
        }
        let fields = chunk_fields(&header.own_attributes.other)?;
        check_field(&fields, FIELD_JOB, &expected.job_id)?;
        check_field(&fields, FIELD_UNIT, &expected.unit.index.to_string())?;
        check_field(&fields, FIELD_SAMPLE_START, &expected.unit.samples.start.to_string())?;
        check_field(&fields, FIELD_SAMPLE_COUNT, &expected.unit.samples.count.to_string())?;
        check_field(&fields, FIELD_BINS, &bins.to_string())?;
        let part_dropped = field_u64(&fields, FIELD_DROPPED)?;
        match dropped {
            None => dropped = Some(part_dropped),
            Some(d) if d != part_dropped => {
                return Err(ChunkError::AttributeMismatch {
                    name: FIELD_DROPPED.into(),
                    expected: d.to_string(),
                    found: part_dropped.to_string(),
                });
            }
            Some(_) => {}
        }
        let first = field_u64(&fields, FIELD_FIRST_BIN)?;
        let count = field_u64(&fields, FIELD_BIN_COUNT)?;
        // Checked: both are the sender's numbers, up to u64::MAX.
        if count == 0 || first.checked_add(count).is_none_or(|end| end > bins as u64) {
            return Err(ChunkError::ShardCoverage { bins });
        }
        let (first, count) = (first as u32, count as u32);
        // Each of the part's bins × colours exactly once, nothing else; by
        // parsing each name, not by formatting every expected one (a
        // coordinator reading a kept chunk back checks its headers each time).
        let mut seen = vec![false; count as usize * 3];
        for ch in header.channels.list.iter() {
            let slot = parse_channel(ch.name.as_slice(), bins)
                .filter(|(k, _)| (first..first + count).contains(k))
                .map(|(k, c)| (k - first) as usize * 3 + c);
            if slot.is_none_or(|i| std::mem::replace(&mut seen[i], true)) {
                return Err(ChunkError::UnexpectedChannel(ch.name.to_string()));
            }
            if ch.sample_type != SampleType::F32 {
                let channel = ch.name.to_string();
                return Err(ChunkError::ChannelType { channel, found: format!("{:?}", ch.sample_type) });
            }
            if ch.sampling != Vec2(1, 1) {
                return Err(ChunkError::Unsupported(format!("subsampled channel {}", ch.name)));
            }
        }
        // Names sort by bin, then B < G < R: report the first missing one by name.
        let missing = seen
            .iter()
            .enumerate()
            .filter(|(_, s)| !**s)
            .map(|(i, _)| channel_name(bins, first + (i / 3) as u32, i % 3));
        if let Some(missing) = missing.min() {
            return Err(ChunkError::MissingChannel(missing));
        }
        parts.push(CheckedPart { layer, first, count });
    }
    parts.sort_unstable_by_key(|p| p.first);
    let mut next = 0;
    for part in &parts {
        if part.first != next {
            return Err(ChunkError::ShardCoverage { bins });
        }
        next = part.first + part.count;
    }
    if next != bins {
        return Err(ChunkError::ShardCoverage { bins });
    }
    Ok(CheckedHeaders { parts, dropped: dropped.unwrap_or(0) })
}

fn decode_unguarded(bytes: &[u8], expected: &ChunkInfo) -> Result<TileHistogram, ChunkError> {
    // Headers first: nothing is decompressed until they match the expectation.
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), true).map_err(malformed)?;
    let tile = expected.unit.tile;
    let bins = expected.bins;
    let dropped = check_headers(&meta, expected)?.dropped;

    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        // One thread per chunk: a coordinator decodes many uploads at once,
        // and exr's parallel reader built a thread pool for every chunk.
        .non_parallel()
        .pedantic()
        .from_buffered(Cursor::new(bytes))
        .map_err(malformed)?;

    let mut hist = TileHistogram::new(tile, bins);
    let stride = hist.pixel_stride();
    let width = tile.width as usize;
    // Each channel is checked whole (in channel order, so the first bad one
    // is named), then copied in blocks of pixels: one channel at a time over
    // the whole tile wrote one value per 4.8 KB pixel record (200 bins) and
    // was most of the decoder's own time.
    let mut sources: Vec<(usize, &[f32])> = Vec::new();
    for layer in image.layer_data.iter() {
        for channel in layer.channel_data.list.iter() {
            let name = channel.name.to_string();
            let (k, c) =
                parse_channel(name.as_bytes(), bins).ok_or_else(|| ChunkError::UnexpectedChannel(name.clone()))?;
            let FlatSamples::F32(samples) = &channel.sample_data else {
                return Err(ChunkError::ChannelType { channel: name, found: "non-f32".into() });
            };
            if samples.len() != tile.pixel_count() {
                return Err(ChunkError::Malformed(format!("channel {name} has {} samples", samples.len())));
            }
            if let Some(i) = samples.iter().position(|v| !v.is_finite() || *v < 0.0) {
                let (x, y, v) = ((i % width) as u32, (i / width) as u32, samples[i]);
                return Err(if v.is_finite() {
                    ChunkError::Negative { channel: name, x, y, value: v }
                } else {
                    ChunkError::NonFinite { channel: name, x, y }
                });
            }
            sources.push((k as usize * 3 + c, samples));
        }
    }
    const BLOCK_PIXELS: usize = 64;
    for (b, block) in hist.data_mut().chunks_mut(BLOCK_PIXELS * stride).enumerate() {
        let first = b * BLOCK_PIXELS;
        for (offset, samples) in &sources {
            for (px, &v) in block.chunks_exact_mut(stride).zip(&samples[first..]) {
                px[*offset] = v as f64;
            }
        }
    }
    hist.dropped = dropped;
    Ok(hist)
}

/// What [`validate_chunk`] found in a chunk that passed every check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkSummary {
    /// Non-finite contributions the worker dropped (the `dropped` field).
    pub dropped: u64,
}

/// Checks a chunk as strictly as [`decode_chunk`] (every header, every block,
/// every value finite and non-negative) without building its histogram: what
/// a coordinator needs before it keeps the bytes as they came.
pub fn validate_chunk(bytes: &[u8], expected: &ChunkInfo) -> Result<ChunkSummary, ChunkError> {
    let dropped = visit_guarded(Cursor::new(bytes), expected, 0..expected.bins, |_, _, _| {})?;
    Ok(ChunkSummary { dropped })
}

/// What a chunk's headers say, checked as [`decode_chunk`] checks them,
/// without reading its pixels: for a chunk that was validated when it was
/// kept, read back from the start of its file.
pub fn read_chunk_summary(reader: impl std::io::Read, expected: &ChunkInfo) -> Result<ChunkSummary, ChunkError> {
    let meta = exr::meta::MetaData::read_from_buffered(reader, true).map_err(malformed)?;
    Ok(ChunkSummary { dropped: check_headers(&meta, expected)?.dropped })
}

/// Adds bins `bins` of a chunk into `sums`, laid out as an accumulator
/// (pixel-major, each pixel's bins of RGB contiguous, `bins.len() × 3` values
/// per pixel), checking what it reads as [`decode_chunk`] does. Only the parts
/// holding those bins are read (seeking past the rest) and decompressed. Returns the chunk's dropped count. On
/// an error `sums` may hold part of the chunk: callers discard it.
pub fn add_chunk_bins(
    chunk: impl std::io::Read + std::io::Seek,
    expected: &ChunkInfo,
    bins: std::ops::Range<u32>,
    sums: &mut [f64],
) -> Result<u64, ChunkError> {
    let stride = bins.len() * 3;
    if bins.is_empty() || bins.end > expected.bins || sums.len() != expected.unit.tile.pixel_count() * stride {
        return Err(ChunkError::Malformed(format!(
            "bins {bins:?} into {} sums do not fit a {}-bin chunk of {} pixels",
            sums.len(),
            expected.bins,
            expected.unit.tile.pixel_count()
        )));
    }
    visit_guarded(chunk, expected, bins, |px, offset, v| sums[px * stride + offset] += v as f64)
}

fn visit_guarded(
    chunk: impl std::io::Read + std::io::Seek,
    expected: &ChunkInfo,
    bins: std::ops::Range<u32>,
    put: impl FnMut(usize, usize, f32),
) -> Result<u64, ChunkError> {
    // As in decode_chunk: a panic in the decoder must not take the caller down.
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| visit_values(chunk, expected, bins, put))) {
        Ok(result) => result,
        Err(_) => Err(ChunkError::Malformed("the EXR decoder failed on this input".into())),
    }
}

/// Decompresses, block by block, the parts of a chunk that hold any of
/// `bins`, checks every value of them, and hands each value of a bin in
/// `bins` to `put(tile pixel, offset in the pixel's record, value)`, the
/// offset being `(bin − bins.start) × 3 + colour`. Every block of a part
/// read must be there exactly once. Returns the chunk's dropped count.
fn visit_values(
    chunk: impl std::io::Read + std::io::Seek,
    expected: &ChunkInfo,
    bins: std::ops::Range<u32>,
    mut put: impl FnMut(usize, usize, f32),
) -> Result<u64, ChunkError> {
    use exr::block::reader::ChunksReader;
    let reader = exr::block::read(chunk, true).map_err(malformed)?;
    let checked = check_headers(reader.meta_data(), expected)?;
    let tile = expected.unit.tile;
    let (width, height) = (tile.width as usize, tile.height as usize);
    // Per header, for the parts read: each channel's name and, for a bin
    // in `bins`, its offset in a pixel's record (in the header's order).
    type Channels = Vec<(String, Option<usize>)>;
    let mut layouts: Vec<Option<Channels>> = vec![None; reader.meta_data().headers.len()];
    for part in &checked.parts {
        if part.first + part.count <= bins.start || part.first >= bins.end {
            continue;
        }
        let mut channels = Vec::new();
        for ch in reader.meta_data().headers[part.layer].channels.list.iter() {
            let name = ch.name.to_string();
            let (k, c) = parse_channel(name.as_bytes(), expected.bins)
                .ok_or_else(|| ChunkError::UnexpectedChannel(name.clone()))?;
            channels.push((name, bins.contains(&k).then(|| (k - bins.start) as usize * 3 + c)));
        }
        layouts[part.layer] = Some(channels);
    }
    let wanted = |layer: usize| layouts.get(layer).is_some_and(Option::is_some);
    let mut covered: Vec<(std::collections::HashSet<(usize, usize)>, usize)> =
        vec![(Default::default(), 0); layouts.len()];
    let chunks = reader.filter_chunks(true, |_, _, block| wanted(block.layer)).map_err(malformed)?;
    for block in chunks.sequential_decompressor(true) {
        let block = block.map_err(malformed)?;
        let index = block.index;
        let Some(Some(channels)) = layouts.get(index.layer) else {
            return Err(ChunkError::Malformed(format!("a block of part {} that was not asked for", index.layer)));
        };
        let (x0, y0) = (index.pixel_position.x(), index.pixel_position.y());
        let (w, h) = (index.pixel_size.x(), index.pixel_size.y());
        let (seen, area) = &mut covered[index.layer];
        if x0 + w > width || y0 + h > height || block.data.len() != h * channels.len() * w * 4 || !seen.insert((x0, y0))
        {
            return Err(ChunkError::Malformed(format!("part {}: block at ({x0}, {y0}) is out of place", index.layer)));
        }
        *area += w * h;
        // Each line of the block holds each channel's w samples in turn.
        let mut rows = block.data.chunks_exact(w * 4);
        for y in y0..y0 + h {
            for (name, offset) in channels {
                let row = rows.next().expect("the block's length was checked");
                for (i, b) in row.chunks_exact(4).enumerate() {
                    let v = f32::from_ne_bytes(b.try_into().expect("4 bytes"));
                    if !v.is_finite() || v < 0.0 {
                        let (x, y, channel) = ((x0 + i) as u32, y as u32, name.clone());
                        return Err(if v.is_finite() {
                            ChunkError::Negative { channel, x, y, value: v }
                        } else {
                            ChunkError::NonFinite { channel, x, y }
                        });
                    }
                    if let Some(offset) = offset {
                        put(y * width + x0 + i, *offset, v);
                    }
                }
            }
        }
    }
    for (layer, (_, area)) in covered.iter().enumerate() {
        if wanted(layer) && *area != width * height {
            return Err(ChunkError::Malformed(format!(
                "part {layer}: its blocks cover {area} of {} pixels",
                width * height
            )));
        }
    }
    Ok(checked.dropped)
}

/// The bin and colour of a channel named as [`channel_name`] names it (the
/// bin zero-padded to exactly its width), or `None`.
fn parse_channel(name: &[u8], bins: u32) -> Option<(u32, usize)> {
    let rest = name.strip_prefix(b"t")?;
    let dot = rest.iter().position(|&b| b == b'.')?;
    let (digits, colour) = (&rest[..dot], &rest[dot + 1..]);
    if digits.len() != bin_digits(bins) || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let k = digits.iter().try_fold(0u32, |k, &d| k.checked_mul(10)?.checked_add(u32::from(d - b'0')))?;
    let c = match colour {
        b"R" => 0,
        b"G" => 1,
        b"B" => 2,
        _ => return None,
    };
    (k < bins).then_some((k, c))
}

/// The `key=value` entries of a part's lux.chunk attribute; every key known, none twice.
fn chunk_fields(attributes: &HashMap<Text, AttributeValue>) -> Result<HashMap<String, String>, ChunkError> {
    let entries = match attributes.get(&Text::from(CHUNK_ATTRIBUTE)) {
        Some(AttributeValue::TextVector(entries)) => entries,
        Some(other) => {
            return Err(ChunkError::AttributeMismatch {
                name: CHUNK_ATTRIBUTE.into(),
                expected: "a string vector".into(),
                found: format!("{other:?}"),
            });
        }
        None => return Err(ChunkError::MissingAttribute { name: CHUNK_ATTRIBUTE.into() }),
    };
    let mut fields = HashMap::new();
    for entry in entries {
        let entry = entry.to_string();
        let bad = |found: &str| ChunkError::AttributeMismatch {
            name: CHUNK_ATTRIBUTE.into(),
            expected: "distinct key=value entries with known keys".into(),
            found: found.into(),
        };
        let (key, value) = entry.split_once('=').ok_or_else(|| bad(&entry))?;
        if !FIELDS.contains(&key) || fields.insert(key.to_string(), value.to_string()).is_some() {
            return Err(bad(&entry));
        }
    }
    Ok(fields)
}

fn field<'a>(fields: &'a HashMap<String, String>, name: &str) -> Result<&'a str, ChunkError> {
    fields.get(name).map(String::as_str).ok_or_else(|| ChunkError::MissingAttribute { name: name.into() })
}

fn check_field(fields: &HashMap<String, String>, name: &str, expected: &str) -> Result<(), ChunkError> {
    let found = field(fields, name)?;
    if found == expected {
        Ok(())
    } else {
        Err(ChunkError::AttributeMismatch { name: name.into(), expected: expected.into(), found: found.into() })
    }
}

fn field_u64(fields: &HashMap<String, String>, name: &str) -> Result<u64, ChunkError> {
    let found = field(fields, name)?;
    found.parse().map_err(|_| ChunkError::AttributeMismatch {
        name: name.into(),
        expected: "a non-negative integer".into(),
        found: found.into(),
    })
}
