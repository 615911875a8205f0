//! The movie (`video.mp4`): encoded in process (H.264) from the frames as they are made, or by ffmpeg from the PNGs when asked.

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

/// Runs ffmpeg when it is the encoder; the report always carries the ffmpeg
/// command, for a person to run it by hand. The in-process movie is a
/// [`MovieStream`] the frames writer feeds.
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
        if self.encoder == MovieEncoder::Ffmpeg {
            report.video = encode_with_ffmpeg(&frame.out, &pattern)?;
        }
        Ok(())
    }
}

/// The in-process movie, fed each frame's sRGB bytes in bin order as the
/// frames are made (so no PNG is read back), written to
/// `.video.mp4.partial` and renamed into place whole by [`MovieStream::finish`];
/// dropped unfinished (finalisation failed), it removes the partial file.
pub struct MovieStream {
    movie: Option<H264Movie<std::io::BufWriter<std::fs::File>>>,
    partial: PathBuf,
    target: PathBuf,
    /// Why there will be no movie: the encoder refused (a frame past
    /// H.264's or MP4's size limits); the frames and EXRs stand.
    refused: Option<MovieError>,
    seconds: f64,
}

impl std::fmt::Debug for MovieStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MovieStream").field("target", &self.target).field("refused", &self.refused).finish()
    }
}

impl MovieStream {
    /// Starts `video.mp4` for `frame`'s frames.
    pub fn start(frame: &Frame) -> Result<MovieStream, FinalizeError> {
        let target = frame.out.join(VIDEO_FILE);
        let partial = frame.out.join(format!(".{VIDEO_FILE}.partial"));
        let mut stream = MovieStream { movie: None, partial, target, refused: None, seconds: 0.0 };
        // Before any other output: the folder may not exist yet.
        std::fs::create_dir_all(&frame.out).map_err(|e| stream.io_error(e))?;
        let file = std::fs::File::create(&stream.partial).map_err(|e| stream.io_error(e))?;
        match H264Movie::new(std::io::BufWriter::new(file), frame.width, frame.height) {
            Ok(movie) => stream.movie = Some(movie),
            Err(e) => stream.refuse(e),
        }
        Ok(stream)
    }

    /// Appends the next frame (`width × height` sRGB bytes, row-major).
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), FinalizeError> {
        let Some(movie) = &mut self.movie else { return Ok(()) };
        let started = std::time::Instant::now();
        let pushed = movie.push(rgb);
        self.seconds += started.elapsed().as_secs_f64();
        pushed.or_else(|e| self.failed(e))
    }

    /// Closes the movie and moves it into place; the report gets its path,
    /// or why the encoder made none.
    pub fn finish(mut self, frames: u32, report: &mut FinalReport) -> Result<(), FinalizeError> {
        if let Some(movie) = self.movie.take() {
            match movie.finish() {
                Ok(writer) => {
                    let file = writer.into_inner().map_err(|e| self.io_error(e.into_error()))?;
                    // Made durable with the other outputs, before render.json.
                    drop(file);
                    std::fs::rename(&self.partial, &self.target).map_err(|e| self.io_error(e))?;
                    tracing::info!(frames, seconds = self.seconds, "movie encoded");
                    report.video = Some(self.target.clone());
                }
                Err(e) => self.failed(e)?,
            }
        }
        if let Some(e) = &self.refused {
            tracing::warn!(error = %e, "no movie");
            report.movie_error = Some(e.to_string());
        }
        Ok(())
    }

    /// An encoder error: a write that failed is the output's error (a full
    /// disk pauses the job, as for the other outputs); the rest is the
    /// encoder refusing, which leaves the job without a movie.
    fn failed(&mut self, e: MovieError) -> Result<(), FinalizeError> {
        match e {
            MovieError::Mux(mp4::Error::IoError(source)) => Err(self.io_error(source)),
            other => {
                self.refuse(other);
                Ok(())
            }
        }
    }

    fn refuse(&mut self, e: MovieError) {
        self.movie = None;
        let _ = std::fs::remove_file(&self.partial);
        self.refused = Some(e);
    }

    fn io_error(&self, source: std::io::Error) -> FinalizeError {
        StoreError::Io { path: self.target.clone(), source }.into()
    }
}

impl Drop for MovieStream {
    fn drop(&mut self) {
        // Finished, the partial file was renamed away; otherwise it is half a movie.
        let _ = std::fs::remove_file(&self.partial);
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
