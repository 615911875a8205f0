//! The bytes of an RGB OpenEXR file: one part, scanlines, RLE-compressed one line per block.
//!
//! Written by hand rather than through the `exr` crate, whose writer passed
//! every pixel through a closure, built a token list per block and copied
//! the bytes several times: on the default 640 × 480 × 200-bin render it
//! was half of finalisation (README, "The EXR files encoded by hand").
//! The layout is OpenEXR's ("OpenEXR File Layout"): the magic number and
//! version, the header's attributes, the offset table, then each block as
//! its y, its byte count and its bytes. A line's bytes are its channels in
//! the channel list's (alphabetical) order, B, G and R, each channel's
//! values little-endian. RLE first splits a block's bytes into the even
//! and the odd ones, replaces each byte by its difference from the byte
//! before plus 128, and then codes runs; a block that does not shrink is
//! stored as it is, which readers tell by its size. `exr`'s reader and the
//! OpenEXR library both read these files (tests below; README).

use super::exr_bins::ExrPrecision;
use exr::prelude::f16;

/// `imf::Compression::RLE_COMPRESSION`.
const RLE: u8 = 1;
/// OpenEXR's RLE runs: at least this many equal bytes make a run...
const MIN_RUN: usize = 3;
/// ...and a run or a literal holds at most this many (its count byte is signed).
const MAX_RUN: usize = 127;

/// The whole file of a `width` × `height` row-major RGB plane (`plane[(y·width + x)·3 + c]`).
pub fn rgb_file(width: usize, height: usize, plane: &[f64], precision: ExrPrecision) -> Vec<u8> {
    assert!(width > 0 && height > 0 && plane.len() == width * height * 3, "an RGB plane of {width} × {height}");
    let value_bytes = precision.value_bytes();
    let line_bytes = width * 3 * value_bytes;
    let mut out = Vec::with_capacity(512 + height * (16 + line_bytes / 2));
    out.extend_from_slice(&20_000_630_i32.to_le_bytes());
    out.extend_from_slice(&[2, 0, 0, 0]); // version 2, single-part scanline image
    write_header(&mut out, width, height, precision);
    // The offset table: one u64 per block, and an RLE block is one scanline.
    let table = out.len();
    out.resize(table + 8 * height, 0);

    let mut line = vec![0u8; line_bytes];
    let mut reordered = Vec::with_capacity(line_bytes);
    let mut packed = Vec::with_capacity(line_bytes + line_bytes / MAX_RUN + 1);
    // Black lines are most lines of most bins: their block is the same
    // every time, so it is coded once.
    rle_compress(&line, &mut reordered, &mut packed);
    let black_block = if packed.len() < line_bytes { packed.clone() } else { line.clone() };
    for (y, row) in plane.chunks_exact(width * 3).enumerate() {
        let offset = out.len() as u64;
        out[table + 8 * y..][..8].copy_from_slice(&offset.to_le_bytes());
        out.extend_from_slice(&(y as i32).to_le_bytes());
        // Positive zeros only: a negative zero's sign bit is a byte of its own.
        if row.iter().all(|v| v.to_bits() == 0) {
            out.extend_from_slice(&(black_block.len() as i32).to_le_bytes());
            out.extend_from_slice(&black_block);
            continue;
        }
        for (c, channel) in [2, 1, 0].into_iter().zip(line.chunks_exact_mut(width * value_bytes)) {
            let values = row.iter().skip(c).step_by(3);
            match precision {
                ExrPrecision::Float => {
                    for (bytes, &v) in channel.chunks_exact_mut(4).zip(values) {
                        bytes.copy_from_slice(&(v as f32).to_le_bytes());
                    }
                }
                ExrPrecision::Half => {
                    for (bytes, &v) in channel.chunks_exact_mut(2).zip(values) {
                        bytes.copy_from_slice(&f16::from_f64(v).to_le_bytes());
                    }
                }
            }
        }
        rle_compress(&line, &mut reordered, &mut packed);
        let data = if packed.len() < line.len() { &packed } else { &line };
        out.extend_from_slice(&(data.len() as i32).to_le_bytes());
        out.extend_from_slice(data);
    }
    out
}

/// The header: the attributes every scanline file must have, then its end.
fn write_header(out: &mut Vec<u8>, width: usize, height: usize, precision: ExrPrecision) {
    let pixel_type = precision.pixel_type();
    let mut channels = Vec::new();
    for name in [b'B', b'G', b'R'] {
        channels.extend_from_slice(&[name, 0]);
        channels.extend_from_slice(&pixel_type.to_le_bytes());
        channels.extend_from_slice(&[0, 0, 0, 0]); // pLinear, reserved
        channels.extend_from_slice(&1_i32.to_le_bytes()); // x sampling
        channels.extend_from_slice(&1_i32.to_le_bytes()); // y sampling
    }
    channels.push(0);
    let mut window = Vec::with_capacity(16);
    for v in [0, 0, width as i32 - 1, height as i32 - 1] {
        window.extend_from_slice(&v.to_le_bytes());
    }
    attribute(out, "channels", "chlist", &channels);
    attribute(out, "compression", "compression", &[RLE]);
    attribute(out, "dataWindow", "box2i", &window);
    attribute(out, "displayWindow", "box2i", &window);
    attribute(out, "lineOrder", "lineOrder", &[0]); // increasing y
    attribute(out, "pixelAspectRatio", "float", &1.0_f32.to_le_bytes());
    attribute(out, "screenWindowCenter", "v2f", &[0; 8]);
    attribute(out, "screenWindowWidth", "float", &1.0_f32.to_le_bytes());
    out.push(0);
}

fn attribute(out: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
    for text in [name, kind] {
        out.extend_from_slice(text.as_bytes());
        out.push(0);
    }
    out.extend_from_slice(&(value.len() as i32).to_le_bytes());
    out.extend_from_slice(value);
}

/// OpenEXR's RLE of `raw` into `packed` (`reordered` is scratch): the even
/// and odd bytes split, each byte's difference from the one before (+128),
/// then runs of at least [`MIN_RUN`] equal bytes as (count − 1, byte) and
/// the bytes between as (−count, bytes…).
fn rle_compress(raw: &[u8], reordered: &mut Vec<u8>, packed: &mut Vec<u8>) {
    let n = raw.len();
    reordered.clear();
    reordered.extend(raw.iter().step_by(2));
    reordered.extend(raw.iter().skip(1).step_by(2));
    let mut previous = reordered[0];
    for byte in &mut reordered[1..] {
        let value = *byte;
        *byte = value.wrapping_sub(previous).wrapping_add(128);
        previous = value;
    }
    let bytes = &reordered[..];
    packed.clear();
    let mut start = 0;
    while start < n {
        let end = run_end(bytes, start, MAX_RUN + 1);
        if end - start >= MIN_RUN {
            packed.push((end - start - 1) as u8);
            packed.push(bytes[start]);
            start = end;
        } else {
            let end = literal_end(bytes, start, end, MAX_RUN);
            packed.push((-((end - start) as i32)) as i8 as u8);
            packed.extend_from_slice(&bytes[start..end]);
            start = end;
        }
    }
}

/// Where the run of bytes equal to `bytes[start]` ends, at most `limit` bytes
/// from `start`. Eight bytes at a time: the first byte that differs is the
/// lowest non-zero byte of the words' xor.
#[inline]
fn run_end(bytes: &[u8], start: usize, limit: usize) -> usize {
    let stop = (start + limit).min(bytes.len());
    let splat = u64::from_le_bytes([bytes[start]; 8]);
    let mut end = start + 1;
    while end + 8 <= stop {
        let differ = word_at(bytes, end) ^ splat;
        if differ != 0 {
            return end + (differ.trailing_zeros() / 8) as usize;
        }
        end += 8;
    }
    while end < stop && bytes[end] == bytes[start] {
        end += 1;
    }
    end
}

/// Where a literal from `start` ends: at the first byte from `from` that
/// starts [`MIN_RUN`] equal bytes, at most `limit` bytes from `start`, or at
/// the end. Eight positions at a time: position i starts three equal bytes
/// where byte i of (w₀ ⊕ w₁) | (w₁ ⊕ w₂) is zero, wᵢ the word i bytes on.
#[inline]
fn literal_end(bytes: &[u8], start: usize, from: usize, limit: usize) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGHS: u64 = 0x8080_8080_8080_8080;
    let n = bytes.len();
    let stop = (start + limit).min(n);
    let mut end = from;
    // Whole words of positions, each needing its two bytes after.
    while end + 8 <= stop && end + 10 <= n {
        let (w0, w1, w2) = (word_at(bytes, end), word_at(bytes, end + 1), word_at(bytes, end + 2));
        let x = (w0 ^ w1) | (w1 ^ w2);
        // The lowest zero byte of x sets its high bit here (higher ones may be false alarms).
        let zero = x.wrapping_sub(ONES) & !x & HIGHS;
        if zero != 0 {
            return end + (zero.trailing_zeros() / 8) as usize;
        }
        end += 8;
    }
    while end < stop && !(end + 2 < n && bytes[end] == bytes[end + 1] && bytes[end + 1] == bytes[end + 2]) {
        end += 1;
    }
    end
}

#[inline]
fn word_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().expect("eight bytes"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::finalize::exr_bins::read_exr;
    use crate::finalize::test_planes::{radiances, xorshift};

    /// OpenEXR's RLE decoding and reordering, from the file layout's description.
    fn rle_decompress(packed: &[u8], n: usize) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut i = 0;
        while i < packed.len() {
            let count = packed[i] as i8;
            if count < 0 {
                bytes.extend_from_slice(&packed[i + 1..i + 1 + (-(count as i32)) as usize]);
                i += 1 + (-(count as i32)) as usize;
            } else {
                bytes.extend(std::iter::repeat_n(packed[i + 1], count as usize + 1));
                i += 2;
            }
        }
        assert_eq!(bytes.len(), n, "decoded length");
        for k in 1..n {
            bytes[k] = bytes[k - 1].wrapping_add(bytes[k]).wrapping_sub(128);
        }
        let half = n.div_ceil(2);
        (0..n).map(|k| if k % 2 == 0 { bytes[k / 2] } else { bytes[half + k / 2] }).collect()
    }

    /// OpenEXR's run coding of already reordered and predicted bytes, one
    /// byte at a time, as its file layout describes it: what [`run_end`] and
    /// [`literal_end`] do eight bytes at a time.
    fn rle_runs_bytewise(bytes: &[u8]) -> Vec<u8> {
        let (n, mut packed, mut start) = (bytes.len(), Vec::new(), 0);
        while start < n {
            let mut end = start + 1;
            while end < n && bytes[end] == bytes[start] && end - start < MAX_RUN + 1 {
                end += 1;
            }
            if end - start >= MIN_RUN {
                packed.extend_from_slice(&[(end - start - 1) as u8, bytes[start]]);
            } else {
                let triple = |i: usize| i + 2 < n && bytes[i] == bytes[i + 1] && bytes[i + 1] == bytes[i + 2];
                while end < n && !triple(end) && end - start < MAX_RUN {
                    end += 1;
                }
                packed.push((-((end - start) as i32)) as i8 as u8);
                packed.extend_from_slice(&bytes[start..end]);
            }
            start = end;
        }
        packed
    }

    /// Runs at every length around the count byte's limits, literals
    /// between them, and odd lengths, each decoded back to its bytes and
    /// coded as a byte-at-a-time scan codes them.
    #[test]
    fn rle_decodes_to_its_bytes_at_every_run_length() {
        let (mut reordered, mut packed) = (Vec::new(), Vec::new());
        let mut state = 7u64;
        let mut cases: Vec<Vec<u8>> = vec![vec![5], vec![5, 5], vec![1, 2, 3], vec![0; 1000]];
        for run in [1, 2, 3, 4, 126, 127, 128, 129, 130, 255, 256, 257, 300] {
            for literal in [0, 1, 2, 3, 127, 128, 129, 200] {
                let mut raw = Vec::new();
                for _ in 0..3 {
                    raw.extend(std::iter::repeat_n(0u8, 2 * run));
                    raw.extend((0..literal).map(|_| xorshift(&mut state) as u8));
                }
                raw.push(9);
                cases.push(raw);
            }
        }
        // Random mixtures of runs and literals of every length up to 300, so
        // every run and literal end falls at every place in a word.
        for _ in 0..3000 {
            let mut raw = Vec::new();
            let target = 1 + (xorshift(&mut state) % 700) as usize;
            while raw.len() < target {
                let length = 1 + (xorshift(&mut state) % 300) as usize;
                let value = (xorshift(&mut state) % 3) as u8;
                if xorshift(&mut state) % 2 == 0 {
                    raw.extend(std::iter::repeat_n(value, length));
                } else {
                    raw.extend((0..length).map(|_| (xorshift(&mut state) % 4) as u8));
                }
            }
            cases.push(raw);
        }
        let mut shrank = 0;
        for raw in &cases {
            rle_compress(raw, &mut reordered, &mut packed);
            assert_eq!(rle_decompress(&packed, raw.len()), *raw, "{} bytes", raw.len());
            // The word-at-a-time scans find the runs a byte-at-a-time scan finds.
            assert_eq!(packed, rle_runs_bytewise(&reordered), "{} bytes: not the bytewise runs", raw.len());
            shrank += usize::from(packed.len() < raw.len());
        }
        assert!(shrank > cases.len() / 2, "the runs compressed ({shrank} of {})", cases.len());
    }

    /// `exr`'s reader gets back the plane as the file stores it, in both
    /// precisions, for planes that compress (black, runs of equal values)
    /// and planes that do not (noise over twelve decades: raw blocks).
    #[test]
    fn files_read_back_as_the_plane() {
        let dir = std::env::temp_dir().join(format!("lux-exr-file-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        for (w, h) in [(1, 1), (3, 2), (32, 16), (161, 7)] {
            let n = w * h * 3;
            let planes = [
                vec![0.0; n],
                // Negative zeros are not black lines: their sign bits are stored.
                (0..n).map(|i| if i % 7 == 0 { -0.0 } else { 0.0 }).collect(),
                (0..n).map(|i| [0.25, 1.5, 3.0e-3][i % 3]).collect::<Vec<_>>(),
                radiances(n, 0.0, 0x9E37_79B9_7F4A_7C15 ^ n as u64),
                radiances(n, 0.8, 0x2545_F491_4F6C_DD1D ^ n as u64),
            ];
            for (p, plane) in planes.iter().enumerate() {
                for precision in [ExrPrecision::Float, ExrPrecision::Half] {
                    let path = dir.join(format!("{w}x{h}-{p}-{precision:?}.exr"));
                    std::fs::write(&path, rgb_file(w, h, plane, precision)).expect("write");
                    let back = read_exr(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                    let expected: Vec<u64> = plane.iter().map(|&v| (precision.stored(v) as f64).to_bits()).collect();
                    let back: Vec<u64> = back.iter().map(|v| v.to_bits()).collect();
                    assert_eq!(back, expected, "{}", path.display());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
