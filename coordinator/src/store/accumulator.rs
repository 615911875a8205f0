//! The accumulator file: one tile's sums for one time-bin shard, with the list of units already in it.
//!
//! Layout: `LUXACC1\0`, a little-endian u64 header length, the JSON header,
//! a u64 payload length, the payload (f64 little-endian sums, pixel-major with
//! each pixel's shard bins contiguous, LZ4-compressed with its size
//! prepended), and a CRC-32 of everything before it. The header sits first so
//! a restart can read which units a file holds without reading its data.

use lux_common::job::TileRect;
use serde::{Deserialize, Serialize};
use std::io::Read;

const MAGIC: &[u8; 8] = b"LUXACC1\0";
/// Headers are small (a unit list); anything larger is corrupt.
const MAX_HEADER: u64 = 64 << 20;

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct AccumulatorHeader {
    pub job: String,
    pub tile: TileRect,
    pub first_bin: u32,
    pub bin_count: u32,
    /// Units whose samples are in the sums, ascending.
    pub units: Vec<u32>,
    /// Dropped (non-finite) contributions of those units.
    pub dropped: u64,
}

/// One tile × shard of sums.
#[derive(Debug, Clone, PartialEq)]
pub struct Accumulator {
    pub header: AccumulatorHeader,
    pub sums: Vec<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum AccumulatorError {
    #[error("not an accumulator file (bad magic)")]
    Magic,
    #[error("accumulator is truncated")]
    Truncated,
    #[error("accumulator checksum mismatch: the file is corrupt")]
    Checksum,
    #[error("accumulator header: {0}")]
    Header(String),
    #[error("accumulator payload: {0}")]
    Payload(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl Accumulator {
    pub fn empty(header: AccumulatorHeader) -> Accumulator {
        let len = header.tile.pixel_count() * header.bin_count as usize * 3;
        // Zeros written, not fresh zero pages (`vec!` asks for those): the
        // merge's add reads each page before it writes it, and a page never
        // touched then takes a second fault, whose TLB flush interrupts the
        // tracing threads of a `lux render` (see `finalize::volume`).
        let mut sums = Vec::with_capacity(len);
        sums.resize(len, 0.0);
        Accumulator { header, sums }
    }

    pub fn encode(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&self.header).expect("a header always serialises");
        let payload = lz4_flex::compress_prepend_size(&le_bytes(&self.sums));
        let mut out = Vec::with_capacity(8 + 16 + header.len() + payload.len() + 4);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&payload);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Accumulator, AccumulatorError> {
        if bytes.len() < 8 + 8 + 8 + 4 {
            return Err(if bytes.starts_with(MAGIC) { AccumulatorError::Truncated } else { AccumulatorError::Magic });
        }
        if &bytes[..8] != MAGIC {
            return Err(AccumulatorError::Magic);
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        if crc32fast::hash(body) != u32::from_le_bytes(crc.try_into().expect("4 bytes")) {
            return Err(AccumulatorError::Checksum);
        }
        let header_len = read_u64(body, 8)?;
        let header_end = 16usize
            .checked_add(usize::try_from(header_len).map_err(|_| AccumulatorError::Truncated)?)
            .ok_or(AccumulatorError::Truncated)?;
        let header: AccumulatorHeader =
            serde_json::from_slice(body.get(16..header_end).ok_or(AccumulatorError::Truncated)?)
                .map_err(|e| AccumulatorError::Header(e.to_string()))?;
        let payload_len = read_u64(body, header_end)? as usize;
        let payload = body.get(header_end + 8..).ok_or(AccumulatorError::Truncated)?;
        if payload.len() != payload_len {
            return Err(AccumulatorError::Truncated);
        }
        let expected = header.tile.pixel_count() * header.bin_count as usize * 3;
        let payload_error = |e: lz4_flex::block::DecompressError| AccumulatorError::Payload(e.to_string());
        let (size, compressed) = lz4_flex::block::uncompressed_size(payload).map_err(payload_error)?;
        if size != expected * 8 {
            return Err(AccumulatorError::Payload(format!("{size} bytes, expected {}", expected * 8)));
        }
        // Straight into the sums, not through a byte buffer and a copy: the
        // store's reads are most of finalising a multi-shard volume.
        let mut sums = vec![0.0f64; expected];
        let written =
            lz4_flex::block::decompress_into(compressed, bytemuck::cast_slice_mut(&mut sums)).map_err(payload_error)?;
        if written != size {
            return Err(AccumulatorError::Payload(format!("{written} bytes, expected {size}")));
        }
        sums.iter_mut().for_each(|v| *v = f64::from_le_bytes(v.to_ne_bytes()));
        Ok(Accumulator { header, sums })
    }

    /// Reads only the header of an accumulator file.
    pub fn read_header(mut file: impl Read) -> Result<AccumulatorHeader, AccumulatorError> {
        let mut start = [0u8; 16];
        file.read_exact(&mut start).map_err(|_| AccumulatorError::Truncated)?;
        if &start[..8] != MAGIC {
            return Err(AccumulatorError::Magic);
        }
        let len = u64::from_le_bytes(start[8..16].try_into().expect("8 bytes"));
        if len > MAX_HEADER {
            return Err(AccumulatorError::Header(format!("header of {len} bytes")));
        }
        let mut header = vec![0u8; len as usize];
        file.read_exact(&mut header).map_err(|_| AccumulatorError::Truncated)?;
        serde_json::from_slice(&header).map_err(|e| AccumulatorError::Header(e.to_string()))
    }
}

/// The sums as little-endian bytes: borrowed where that is the machine's order.
fn le_bytes(sums: &[f64]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(sums))
    } else {
        std::borrow::Cow::Owned(sums.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
}

fn read_u64(bytes: &[u8], at: usize) -> Result<u64, AccumulatorError> {
    let b = bytes.get(at..at + 8).ok_or(AccumulatorError::Truncated)?;
    Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Accumulator {
        let header = AccumulatorHeader {
            job: "abc".into(),
            tile: TileRect { x0: 64, y0: 0, width: 3, height: 2 },
            first_bin: 10,
            bin_count: 4,
            units: vec![1, 7],
            dropped: 2,
        };
        let mut acc = Accumulator::empty(header);
        for (i, v) in acc.sums.iter_mut().enumerate() {
            *v = i as f64 * 0.1 + 1e-300;
        }
        acc
    }

    #[test]
    fn round_trip_is_exact() {
        let acc = sample();
        let bytes = acc.encode();
        assert_eq!(Accumulator::decode(&bytes).expect("decode"), acc);
        assert_eq!(Accumulator::read_header(&bytes[..]).expect("header"), acc.header);
    }

    #[test]
    fn corruption_is_detected() {
        let bytes = sample().encode();
        let mut flipped = bytes.clone();
        flipped[bytes.len() / 2] ^= 1;
        assert!(matches!(Accumulator::decode(&flipped), Err(AccumulatorError::Checksum)));
        assert!(Accumulator::decode(&bytes[..bytes.len() - 9]).is_err());
        assert!(matches!(Accumulator::decode(b"definitely not an accumulator file"), Err(AccumulatorError::Magic)));
    }
}
