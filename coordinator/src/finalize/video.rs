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

/// A [`MovieStream`] on a thread of its own, handed the frames in bin order:
/// the encoder is serial, and on its own thread it runs while the other
/// outputs are written instead of after them (at 640 × 480 it had left one
/// of 2 cores idle for about a second). The frames waiting for it are at
/// most the `queue` given to [`MovieThread::start`].
#[derive(Debug)]
pub struct MovieThread {
    target: PathBuf,
    frames: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    worker: Option<std::thread::JoinHandle<Result<MovieStream, FinalizeError>>>,
}

impl MovieThread {
    /// [`MovieStream::start`] (its errors come back here), then the thread.
    pub fn start(frame: &Frame, queue: usize) -> Result<MovieThread, FinalizeError> {
        let mut stream = MovieStream::start(frame)?;
        let target = stream.target.clone();
        let (frames, received) = std::sync::mpsc::sync_channel::<Vec<u8>>(queue);
        let span = tracing::Span::current();
        let worker = std::thread::Builder::new()
            .name("lux-movie".into())
            .spawn(move || {
                let _span = span.enter();
                for rgb in received {
                    stream.push(&rgb)?;
                }
                Ok(stream)
            })
            .map_err(|e| output_error(&target, format!("cannot start the movie encoder: {e}")))?;
        Ok(MovieThread { target, frames: Some(frames), worker: Some(worker) })
    }

    /// Hands one frame (sRGB bytes) to the encoder, waiting while the queue
    /// is full; an error the encoder stopped on comes back here.
    pub fn push(&mut self, rgb: Vec<u8>) -> Result<(), FinalizeError> {
        match &self.frames {
            Some(frames) if frames.send(rgb).is_err() => self.join().map(drop),
            _ => Ok(()),
        }
    }

    /// Waits for the encoder to take every frame, then finishes the movie.
    pub fn finish(mut self, frames: u32, report: &mut FinalReport) -> Result<(), FinalizeError> {
        self.join()?.finish(frames, report)
    }

    /// Ends the queue and waits for the encoder to finish it (or to have stopped).
    fn join(&mut self) -> Result<MovieStream, FinalizeError> {
        drop(self.frames.take());
        match self.worker.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            // A panic in the encoder is a bug: raise it here.
            Some(Err(panic)) => std::panic::resume_unwind(panic),
            None => Err(output_error(&self.target, "the movie encoder has already stopped")),
        }
    }
}

impl Drop for MovieThread {
    /// An error elsewhere: the encoder stops, and its stream removes the partial movie.
    fn drop(&mut self) {
        drop(self.frames.take());
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::finalize::tonemap::ExposureRule;

    fn frame(out: &Path) -> Frame {
        Frame { width: 40, height: 24, bins: 12, out: out.to_path_buf() }
    }

    /// Twelve different frames, so a frame lost or out of order changes the movie.
    fn frames(frame: &Frame) -> Vec<Vec<u8>> {
        (0..frame.bins as usize)
            .map(|f| (0..frame.width * frame.height * 3).map(|i| ((i * 7 + f * 31) % 251) as u8).collect())
            .collect()
    }

    fn report() -> FinalReport {
        FinalReport {
            exposure: 1.0,
            auto_exposure: 1.0,
            exposure_rule: ExposureRule::Q995AllPixels,
            exposure_stops: 0.0,
            emitter_pixels: 0,
            steady_exposure: 1.0,
            energy_curve: Vec::new(),
            store_reads: 0,
            frames: 12,
            dropped_contributions: 0,
            video: None,
            movie_error: None,
            video_command: String::new(),
        }
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("lux-movie-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// The movie made on its own thread (queue shorter than the movie, so
    /// the pushes wait for it) is, byte for byte, the movie made on the
    /// caller's.
    #[test]
    fn the_movie_thread_makes_the_movie_the_stream_makes() {
        let (a, b) = (temp_dir("stream"), temp_dir("thread"));
        let mut stream = MovieStream::start(&frame(&a)).expect("stream");
        let mut thread = MovieThread::start(&frame(&b), 3).expect("thread");
        for rgb in frames(&frame(&a)) {
            stream.push(&rgb).expect("push");
            thread.push(rgb).expect("push");
        }
        let (mut ra, mut rb) = (report(), report());
        stream.finish(12, &mut ra).expect("finish");
        thread.finish(12, &mut rb).expect("finish");
        let (va, vb) = (ra.video.expect("a movie"), rb.video.expect("a movie"));
        let (bytes_a, bytes_b) = (std::fs::read(&va).expect("read"), std::fs::read(&vb).expect("read"));
        assert!(bytes_a.len() > 1000, "{} bytes", bytes_a.len());
        assert!(bytes_a == bytes_b, "the movies differ");
        let _ = (std::fs::remove_dir_all(&a), std::fs::remove_dir_all(&b));
    }

    /// Finalisation failing elsewhere drops the movie unfinished: the
    /// encoder's thread is joined and the half-written movie removed.
    #[test]
    fn a_movie_thread_dropped_unfinished_leaves_no_movie() {
        let dir = temp_dir("dropped");
        let mut thread = MovieThread::start(&frame(&dir), 2).expect("thread");
        for rgb in frames(&frame(&dir)).into_iter().take(5) {
            thread.push(rgb).expect("push");
        }
        assert!(dir.join(format!(".{VIDEO_FILE}.partial")).exists(), "the partial movie is being written");
        drop(thread);
        let left: Vec<_> = std::fs::read_dir(&dir).expect("dir").flatten().map(|e| e.file_name()).collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
