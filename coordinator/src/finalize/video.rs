//! The movie (`video.mp4`) from the frames: encoded in process (H.264), or by ffmpeg when asked.

use super::h264::{H264Movie, MOVIE_FPS, MovieError};
use super::{FinalReport, FinalizeError, Frame, OutputWriter, output_error};
use crate::store::StoreError;
use std::path::{Path, PathBuf};

/// Who encodes `video.mp4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MovieEncoder {
    /// In process (OpenH264 into MP4): every job, local or cluster, gets a movie.
    #[default]
    H264,
    /// ffmpeg's libx264 from the frame PNGs, when a person asks for it.
    Ffmpeg,
    /// No movie.
    None,
}

/// Encodes the frames with `encoder`; the report always carries the ffmpeg
/// command, for a person to run it by hand.
#[derive(Debug)]
pub struct Video {
    pub encoder: MovieEncoder,
}

/// The movie's file name in the output folder.
const VIDEO_FILE: &str = "video.mp4";

impl OutputWriter for Video {
    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError> {
        let pattern = format!("frames/frame_%0{}d.png", frame.digits());
        report.video_command = format!(
            "ffmpeg -y -framerate {MOVIE_FPS} -i {pattern} -vf pad=ceil(iw/2)*2:ceil(ih/2)*2 -c:v libx264 -pix_fmt yuv420p -crf 18 {VIDEO_FILE}"
        );
        match self.encoder {
            MovieEncoder::None => {}
            MovieEncoder::Ffmpeg => report.video = encode_with_ffmpeg(&frame.out, &pattern)?,
            MovieEncoder::H264 => match encode_h264(frame) {
                Ok(path) => report.video = Some(path),
                // The encoder refused (a frame past H.264's or MP4's size
                // limits): the frames and EXRs stand, the record says why
                // there is no movie.
                Err(Skipped::Encoder(e)) => {
                    tracing::warn!(error = %e, "no movie");
                    report.movie_error = Some(e.to_string());
                }
                Err(Skipped::Output(e)) => return Err(e),
            },
        }
        Ok(())
    }
}

enum Skipped {
    Encoder(MovieError),
    Output(FinalizeError),
}

/// Encodes the frame PNGs (one in memory at a time) into `video.mp4`,
/// written beside it and renamed into place whole.
fn encode_h264(frame: &Frame) -> Result<PathBuf, Skipped> {
    let target = frame.out.join(VIDEO_FILE);
    let partial = frame.out.join(format!(".{VIDEO_FILE}.partial"));
    // I/O errors stay I/O errors (a full disk pauses the job, as for the other outputs).
    let out_err = |e: std::io::Error| Skipped::Output(StoreError::Io { path: target.clone(), source: e }.into());
    let started = std::time::Instant::now();
    let result = (|| {
        let file = std::fs::File::create(&partial).map_err(out_err)?;
        let mut movie =
            H264Movie::new(std::io::BufWriter::new(file), frame.width, frame.height).map_err(Skipped::Encoder)?;
        for bin in 0..frame.bins {
            let path = frame.out.join("frames").join(format!("{}.png", frame.bin_name("frame_", bin)));
            let rgb = image::open(&path).map_err(|e| Skipped::Output(output_error(&path, e)))?.into_rgb8();
            movie.push(rgb.as_raw()).map_err(|e| classify(e, &target))?;
        }
        let file =
            movie.finish().map_err(|e| classify(e, &target))?.into_inner().map_err(|e| out_err(e.into_error()))?;
        file.sync_all().map_err(out_err)?;
        std::fs::rename(&partial, &target).map_err(out_err)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    } else {
        tracing::info!(frames = frame.bins, seconds = started.elapsed().as_secs_f64(), "movie encoded");
    }
    result.map(|()| target)
}

/// A write that failed is the output's error (a full disk); the rest is the encoder's.
fn classify(e: MovieError, target: &Path) -> Skipped {
    match e {
        MovieError::Mux(mp4::Error::IoError(source)) => {
            Skipped::Output(StoreError::Io { path: target.to_path_buf(), source }.into())
        }
        other => Skipped::Encoder(other),
    }
}

/// `ffmpeg` on PATH, if any.
pub fn find_ffmpeg() -> Option<PathBuf> {
    std::env::var_os("PATH")?.to_str()?.split(':').map(|d| Path::new(d).join("ffmpeg")).find(|p| p.is_file())
}

fn encode_with_ffmpeg(out: &Path, pattern: &str) -> Result<Option<PathBuf>, FinalizeError> {
    let Some(ffmpeg) = find_ffmpeg() else { return Ok(None) };
    let target = out.join(VIDEO_FILE);
    let fps = MOVIE_FPS.to_string();
    let status = std::process::Command::new(ffmpeg)
        .current_dir(out)
        .args(["-y", "-loglevel", "error", "-framerate", &fps, "-i", pattern])
        // yuv420p needs even dimensions; pad odd ones by a pixel.
        .args([
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-crf",
            "18",
            VIDEO_FILE,
        ])
        .status()
        .map_err(|e| output_error(&target, e))?;
    if !status.success() {
        return Err(output_error(&target, format!("ffmpeg exited with {status}")));
    }
    Ok(Some(target))
}
