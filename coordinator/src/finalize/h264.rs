//! The in-process movie: H.264 (OpenH264, compiled from source into the binary) in an MP4 file, one frame at a time.
//!
//! Every job gets its movie this way, local or on a cluster whose images
//! carry no ffmpeg. Frames stream through: one RGB frame, its YUV copy and
//! its encoded sample are in memory at a time, and the MP4 muxer keeps only
//! the sample tables (a few bytes per frame) until the end.

use bytes::Bytes;
use openh264::OpenH264API;
use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, IntraFramePeriod, RateControlMode, VuiConfig};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use std::io::{Seek, Write};

/// Frames per second of the movie (and of the ffmpeg command).
pub const MOVIE_FPS: u32 = 30;
/// A key frame every second, so a player can seek.
const KEY_FRAME_EVERY: u32 = MOVIE_FPS;
/// Smallest edge OpenH264 encodes (it refuses a frame under one macroblock).
const MIN_EDGE: usize = 16;
/// Target bits per pixel per frame: transient frames are mostly black with
/// one sharp wavefront, which a rate of ~0.2 bit/pixel keeps without blocks.
const BITS_PER_PIXEL: f64 = 0.2;

/// Why the movie could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum MovieError {
    #[error("H.264 encoder: {0}")]
    Encoder(String),
    #[error("MP4 muxer: {0}")]
    Mux(#[from] mp4::Error),
    #[error("the encoder gave no sequence or picture parameter set for the first frame")]
    NoParameterSets,
}

/// An H.264 MP4 being written, frame by frame.
pub struct H264Movie<W: Write + Seek> {
    encoder: Encoder,
    /// `None` until the first frame gave the parameter sets the track needs.
    mp4: Option<mp4::Mp4Writer<W>>,
    /// Until the muxer exists.
    sink: Option<W>,
    /// Image size, pixels, and the size the encoder sees: even (4:2:0
    /// chroma) and at least [`MIN_EDGE`]; the padding repeats the last row
    /// and column.
    width: usize,
    height: usize,
    even_width: usize,
    even_height: usize,
    frames: u32,
    /// Reused per frame: the padded RGB and its YUV.
    padded: Vec<u8>,
    yuv: YUVBuffer,
}

impl<W: Write + Seek> std::fmt::Debug for H264Movie<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H264Movie").field("width", &self.width).field("height", &self.height).finish()
    }
}

impl<W: Write + Seek> H264Movie<W> {
    /// A movie of `width × height` sRGB frames written into `sink`.
    pub fn new(sink: W, width: usize, height: usize) -> Result<Self, MovieError> {
        let pad = |v: usize| (v.div_ceil(2) * 2).max(MIN_EDGE);
        let (even_width, even_height) = (pad(width), pad(height));
        let bps = (BITS_PER_PIXEL * (even_width * even_height) as f64 * MOVIE_FPS as f64).clamp(1e5, 2e9);
        let config = EncoderConfig::new()
            .rate_control_mode(RateControlMode::Off)
            .bitrate(BitRate::from_bps(bps as u32))
            .max_frame_rate(FrameRate::from_hz(MOVIE_FPS as f32))
            // Every frame is a frame of the movie: a skipped one would shorten it.
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(KEY_FRAME_EVERY))
            // What the RGB → YUV conversion below does: BT.601, limited range.
            .vui(VuiConfig::bt601());
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| MovieError::Encoder(e.to_string()))?;
        Ok(H264Movie {
            encoder,
            mp4: None,
            sink: Some(sink),
            width,
            height,
            even_width,
            even_height,
            frames: 0,
            padded: vec![0; even_width * even_height * 3],
            yuv: YUVBuffer::new(even_width, even_height),
        })
    }

    /// Appends one frame: `rgb` is `width × height` sRGB bytes, row-major.
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), MovieError> {
        assert_eq!(rgb.len(), self.width * self.height * 3, "a frame of the movie's size");
        let (w, ew) = (self.width, self.even_width);
        for y in 0..self.even_height {
            let src = &rgb[y.min(self.height - 1) * w * 3..][..w * 3];
            let dst = &mut self.padded[y * ew * 3..][..ew * 3];
            dst[..w * 3].copy_from_slice(src);
            let last = [src[w * 3 - 3], src[w * 3 - 2], src[w * 3 - 1]];
            for px in dst[w * 3..].chunks_exact_mut(3) {
                px.copy_from_slice(&last);
            }
        }
        self.yuv.read_rgb8(RgbSliceU8::new(&self.padded, (ew, self.even_height)));
        let stream = self.encoder.encode(&self.yuv).map_err(|e| MovieError::Encoder(e.to_string()))?.to_vec();
        let nals = split_annex_b(&stream);
        if self.mp4.is_none() {
            let sps = nals.iter().find(|n| nal_type(n) == NAL_SPS).ok_or(MovieError::NoParameterSets)?;
            let pps = nals.iter().find(|n| nal_type(n) == NAL_PPS).ok_or(MovieError::NoParameterSets)?;
            let sink = self.sink.take().expect("the sink until the muxer starts");
            self.mp4 = Some(start_mp4(sink, (self.even_width, self.even_height), sps, pps)?);
        }
        // AVCC samples: each NAL unit behind its 4-byte length; the parameter
        // sets live in the track header.
        let mut sample = Vec::new();
        let mut is_sync = false;
        for nal in nals.iter().filter(|n| !matches!(nal_type(n), NAL_SPS | NAL_PPS)) {
            is_sync |= nal_type(nal) == NAL_IDR;
            sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
            sample.extend_from_slice(nal);
        }
        let mp4 = self.mp4.as_mut().expect("started above");
        mp4.write_sample(
            1,
            &mp4::Mp4Sample {
                start_time: self.frames as u64,
                duration: 1,
                rendering_offset: 0,
                is_sync,
                bytes: Bytes::from(sample),
            },
        )?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the MP4's index and hands back the sink. A movie without a
    /// frame is refused: its track would have no parameter sets.
    pub fn finish(self) -> Result<W, MovieError> {
        let mut mp4 = self.mp4.ok_or(MovieError::NoParameterSets)?;
        mp4.write_end()?;
        Ok(mp4.into_writer())
    }
}

/// The MP4 with its one video track, of `size` (pixels) and the first frame's parameter sets.
fn start_mp4<W: Write + Seek>(
    sink: W,
    size: (usize, usize),
    sps: &[u8],
    pps: &[u8],
) -> Result<mp4::Mp4Writer<W>, MovieError> {
    let brand = |s: &str| s.parse::<mp4::FourCC>().expect("a four-character code");
    let config = mp4::Mp4Config {
        major_brand: brand("isom"),
        minor_version: 512,
        compatible_brands: vec![brand("isom"), brand("iso2"), brand("avc1"), brand("mp41")],
        timescale: 1000,
    };
    let mut mp4 = mp4::Mp4Writer::write_start(sink, &config)?;
    let dim = |v: usize| u16::try_from(v).map_err(|_| MovieError::Encoder(format!("{v} pixels is past MP4's 65535")));
    mp4.add_track(&mp4::TrackConfig {
        track_type: mp4::TrackType::Video,
        // One tick per frame.
        timescale: MOVIE_FPS,
        language: "und".into(),
        media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
            width: dim(size.0)?,
            height: dim(size.1)?,
            seq_param_set: sps.to_vec(),
            pic_param_set: pps.to_vec(),
        }),
    })?;
    Ok(mp4)
}

const NAL_IDR: u8 = 5;
const NAL_SPS: u8 = 7;
const NAL_PPS: u8 = 8;

fn nal_type(nal: &[u8]) -> u8 {
    nal.first().map_or(0, |b| b & 0x1f)
}

/// The NAL units of an Annex B byte stream, without their start codes.
fn split_annex_b(stream: &[u8]) -> Vec<&[u8]> {
    let mut starts = Vec::new(); // (start-code offset, payload offset)
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            let code = if i > 0 && stream[i - 1] == 0 { i - 1 } else { i };
            starts.push((code, i + 3));
            i += 3;
        } else {
            i += 1;
        }
    }
    let ends = starts.iter().skip(1).map(|&(code, _)| code).chain([stream.len()]);
    starts.iter().zip(ends).map(|(&(_, payload), end)| &stream[payload..end]).filter(|n| !n.is_empty()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annex_b_splits_on_three_and_four_byte_start_codes() {
        let stream = [0, 0, 0, 1, 0x67, 1, 2, 0, 0, 1, 0x68, 3, 0, 0, 0, 1, 0x65, 4, 5];
        let nals = split_annex_b(&stream);
        assert_eq!(nals, vec![&[0x67, 1, 2][..], &[0x68, 3], &[0x65, 4, 5]]);
        assert_eq!(nals.iter().map(|n| nal_type(n)).collect::<Vec<_>>(), vec![NAL_SPS, NAL_PPS, NAL_IDR]);
    }

    /// Odd sizes (the CI's 47 × 35) encode: the edge is repeated to even.
    #[test]
    fn odd_sized_frames_encode_into_an_mp4() {
        assert_eq!(encode_size(47, 35), (48, 36, 5));
        // Under a macroblock: padded to 16.
        assert_eq!(encode_size(13, 9), (16, 16, 5));
        assert_eq!(encode_size(1, 1), (16, 16, 5));
    }

    /// The MP4 track's size and sample count after 5 frames of `w × h`.
    fn encode_size(w: usize, h: usize) -> (u16, u16, u32) {
        let mut movie = H264Movie::new(std::io::Cursor::new(Vec::new()), w, h).expect("encoder");
        for f in 0..5u8 {
            let frame: Vec<u8> = (0..w * h * 3).map(|i| (i as u8).wrapping_mul(f)).collect();
            movie.push(&frame).expect("frame");
        }
        let bytes = movie.finish().expect("finish").into_inner();
        let reader = mp4::Mp4Reader::read_header(std::io::Cursor::new(&bytes), bytes.len() as u64).expect("an MP4");
        let track = reader.tracks().values().next().expect("one track");
        (track.width(), track.height(), track.sample_count())
    }
}
