//! Turntables: frames of a volume turning about the vertical axis, written
//! as they come (never held all at once) to an animated GIF, a numbered PNG
//! sequence, or an MP4 through ffmpeg where it is installed. The CLI's
//! `render --turntable N` and the viewer's File ▸ Export turntable write them.

use crate::error::{Error, Result};
use crate::image::Image;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The most frames a turntable may have.
pub const MAX_FRAMES: usize = 3600;

/// What a turntable is written as, from its path's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.gif`: one animated GIF that loops (each frame quantised to 256 colours).
    Gif,
    /// `.png`: `NAME-000.png`, `NAME-001.png`, … beside the path given.
    PngSequence,
    /// `.mp4`: H.264 through `ffmpeg`.
    Mp4,
}

impl Format {
    /// The format `path` names; an error naming the file for anything else.
    pub fn of(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("gif") => Ok(Format::Gif),
            Some("png") => Ok(Format::PngSequence),
            Some("mp4") => Ok(Format::Mp4),
            _ => Err(Error::file(
                path,
                "a turntable is written as .gif, .png (a numbered sequence) or .mp4",
            )),
        }
    }
}

/// Checks a turntable's frame count and rate: 1 to `MAX_FRAMES` frames,
/// 1 to 50 frames per second (what a GIF's centisecond delays can show).
pub fn check(frames: usize, fps: f32) -> Result<()> {
    if !(1..=MAX_FRAMES).contains(&frames) {
        return Err(Error::invalid(format!(
            "--turntable must be 1 to {MAX_FRAMES} frames, got {frames}"
        )));
    }
    if !(fps.is_finite() && (1.0..=50.0).contains(&fps)) {
        return Err(Error::invalid(format!(
            "--fps must be 1 to 50 frames per second, got {fps}"
        )));
    }
    Ok(())
}

/// The azimuth of each of `frames` frames, a full turn from `start` (degrees).
pub fn azimuths(start: f32, frames: usize) -> Vec<f32> {
    (0..frames)
        .map(|i| start + 360.0 * i as f32 / frames as f32)
        .collect()
}

/// Frame `i`'s file in a PNG sequence: `spin.png` → `spin-007.png` (three
/// digits at least, more when the count needs them, so they sort).
pub fn sequence_path(path: &Path, i: usize, frames: usize) -> PathBuf {
    let digits = frames.saturating_sub(1).to_string().len().max(3);
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "frame".into());
    path.with_file_name(format!("{stem}-{i:0digits$}.png"))
}

enum Sink {
    Gif(gif::Encoder<std::io::BufWriter<std::fs::File>>, u16),
    Png,
    Mp4(std::process::Child),
}

/// Writes a turntable's frames one at a time.
pub struct Writer {
    sink: Sink,
    path: PathBuf,
    size: (u32, u32),
    frames: usize,
    /// Frames pushed so far.
    pushed: usize,
    /// The PNG sequence's files so far.
    written: Vec<PathBuf>,
}

impl Writer {
    /// Starts a turntable of `frames` frames of `width`×`height` at `fps`
    /// frames per second, in the format `path` names.
    pub fn create(path: &Path, width: u32, height: u32, frames: usize, fps: f32) -> Result<Writer> {
        check(frames, fps)?;
        let sink = match Format::of(path)? {
            Format::Gif => {
                let (w, h) = (u16::try_from(width), u16::try_from(height));
                let (Ok(w), Ok(h)) = (w, h) else {
                    return Err(Error::file(path, "a GIF is at most 65535 pixels a side"));
                };
                let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
                let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[])
                    .map_err(|e| Error::file(path, e.to_string()))?;
                enc.set_repeat(gif::Repeat::Infinite)
                    .map_err(|e| Error::file(path, e.to_string()))?;
                // Delays are in hundredths of a second.
                Sink::Gif(enc, (100.0 / fps).round().max(2.0) as u16)
            }
            Format::PngSequence => Sink::Png,
            Format::Mp4 => {
                let child = std::process::Command::new("ffmpeg")
                    .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"])
                    .args(["-s", &format!("{width}x{height}"), "-r", &fps.to_string(), "-i", "-"])
                    // H.264 in yuv420p wants even sides: pad by a row or column.
                    .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p"])
                    .arg(path)
                    .stdin(std::process::Stdio::piped())
                    .stdout(std::process::Stdio::null())
                    .spawn()
                    .map_err(|e| {
                        if e.kind() == std::io::ErrorKind::NotFound {
                            Error::file(
                                path,
                                "writing .mp4 needs ffmpeg, which is not installed (not on PATH); write .gif or .png frames instead",
                            )
                        } else {
                            Error::io(path, e)
                        }
                    })?;
                Sink::Mp4(child)
            }
        };
        Ok(Writer {
            sink,
            path: path.to_path_buf(),
            size: (width, height),
            frames,
            pushed: 0,
            written: Vec::new(),
        })
    }

    /// Adds the next frame (its colour; the background is already under it).
    pub fn push(&mut self, image: &Image) -> Result<()> {
        if (image.width, image.height) != self.size {
            return Err(Error::invalid(format!(
                "turntable frame of {}×{} pixels in a {}×{} turntable",
                image.width, image.height, self.size.0, self.size.1
            )));
        }
        let path = &self.path;
        match &mut self.sink {
            Sink::Gif(enc, delay) => {
                let rgb = image.to_rgb8();
                // Speed 10 of NeuQuant's 1–30: a good palette in a fraction of a render's time.
                let mut frame =
                    gif::Frame::from_rgb_speed(image.width as u16, image.height as u16, &rgb, 10);
                frame.delay = *delay;
                enc.write_frame(&frame)
                    .map_err(|e| Error::file(path, e.to_string()))?;
            }
            Sink::Png => {
                let p = sequence_path(path, self.pushed, self.frames);
                image.save_png(&p)?;
                self.written.push(p);
            }
            Sink::Mp4(child) => {
                let stdin = child.stdin.as_mut().expect("ffmpeg's stdin is piped");
                stdin
                    .write_all(&image.to_rgb8())
                    .map_err(|e| Error::file(path, format!("ffmpeg stopped taking frames: {e}")))?;
            }
        }
        self.pushed += 1;
        Ok(())
    }

    /// Ends the turntable; the files written (one, or the PNG sequence).
    pub fn finish(self) -> Result<Vec<PathBuf>> {
        if self.pushed != self.frames {
            return Err(Error::file(
                &self.path,
                format!("the turntable stopped after {} of {} frames", self.pushed, self.frames),
            ));
        }
        match self.sink {
            Sink::Gif(enc, _) => {
                let mut w = enc
                    .into_inner()
                    .map_err(|e| Error::file(&self.path, e.to_string()))?;
                w.flush().map_err(|e| Error::io(&self.path, e))?;
            }
            Sink::Png => return Ok(self.written),
            Sink::Mp4(mut child) => {
                drop(child.stdin.take());
                let status = child.wait().map_err(|e| Error::io(&self.path, e))?;
                if !status.success() {
                    return Err(Error::file(&self.path, format!("ffmpeg failed ({status})")));
                }
            }
        }
        Ok(vec![self.path])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_frames_and_names() {
        assert_eq!(Format::of(Path::new("a/spin.GIF")).unwrap(), Format::Gif);
        assert_eq!(Format::of(Path::new("spin.png")).unwrap(), Format::PngSequence);
        assert_eq!(Format::of(Path::new("spin.mp4")).unwrap(), Format::Mp4);
        let e = Format::of(Path::new("spin.avi")).unwrap_err().to_string();
        assert!(e.contains("spin.avi") && e.contains(".gif"), "{e}");
        assert_eq!(azimuths(10.0, 4), vec![10.0, 100.0, 190.0, 280.0]);
        assert_eq!(sequence_path(Path::new("d/spin.png"), 7, 36), Path::new("d/spin-007.png"));
        assert_eq!(sequence_path(Path::new("spin.png"), 12, 3600), Path::new("spin-0012.png"));
        assert!(check(0, 20.0).unwrap_err().to_string().contains("--turntable"));
        assert!(check(MAX_FRAMES + 1, 20.0).is_err());
        assert!(check(10, 0.5).unwrap_err().to_string().contains("--fps"));
        assert!(check(10, f32::NAN).is_err());
        check(36, 24.0).unwrap();
    }
}
