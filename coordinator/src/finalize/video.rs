//! The movie (`video.mp4`) from the frames, when ffmpeg is on PATH.

use super::{FinalReport, FinalizeError, Frame, OutputWriter, output_error};
use std::path::{Path, PathBuf};

/// Encodes the frames with ffmpeg when `enabled` and ffmpeg is found; the
/// report always carries the command, for a person to run it by hand.
#[derive(Debug)]
pub struct Video {
    pub enabled: bool,
}

impl OutputWriter for Video {
    fn finish(&mut self, frame: &Frame, report: &mut FinalReport) -> Result<(), FinalizeError> {
        let pattern = format!("frames/frame_%0{}d.png", frame.digits());
        report.video_command = format!(
            "ffmpeg -y -framerate 30 -i {pattern} -vf pad=ceil(iw/2)*2:ceil(ih/2)*2 -c:v libx264 -pix_fmt yuv420p -crf 18 video.mp4"
        );
        if self.enabled {
            report.video = encode_video(&frame.out, &pattern)?;
        }
        Ok(())
    }
}

/// `ffmpeg` on PATH, if any.
pub fn find_ffmpeg() -> Option<PathBuf> {
    std::env::var_os("PATH")?.to_str()?.split(':').map(|d| Path::new(d).join("ffmpeg")).find(|p| p.is_file())
}

fn encode_video(out: &Path, pattern: &str) -> Result<Option<PathBuf>, FinalizeError> {
    let Some(ffmpeg) = find_ffmpeg() else { return Ok(None) };
    let target = out.join("video.mp4");
    let status = std::process::Command::new(ffmpeg)
        .current_dir(out)
        .args(["-y", "-loglevel", "error", "-framerate", "30", "-i", pattern])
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
            "video.mp4",
        ])
        .status()
        .map_err(|e| output_error(&target, e))?;
    if !status.success() {
        return Err(output_error(&target, format!("ffmpeg exited with {status}")));
    }
    Ok(Some(target))
}
