//! Videos: a stream of RGB frames written as an animated GIF (the `gif`
//! crate, pure Rust, each frame quantised to its own 256 colours) or as an
//! H.264 mp4 encoded by ffmpeg (Debian's package), and text written on a
//! frame (the caption of `dac record`).
//!
//! A GIF's frame delay is a whole number of hundredths of a second, so a
//! GIF plays at `100 / round(100 / fps)` frames per second (exactly `fps`
//! when it divides 100: 1, 2, 4, 5, 10, 20, 25, 50, 100); an mp4 plays at
//! `fps` exactly. GIF frames are quantised on a second thread while the
//! caller makes the next frame.

use std::io::Write;
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow, bail};
use plotters::prelude::*;

use super::{FAMILY, ensure_font};

/// How a video is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VideoFormat {
    /// An animated GIF, looping.
    Gif,
    /// H.264 in an mp4 container, by ffmpeg.
    Mp4,
}

impl VideoFormat {
    /// `gif` or `mp4`.
    pub fn parse(s: &str) -> Result<VideoFormat> {
        match s {
            "gif" => Ok(VideoFormat::Gif),
            "mp4" => Ok(VideoFormat::Mp4),
            other => bail!("unknown video format {other:?}: gif or mp4"),
        }
    }

    /// The format a file name's extension names (`.gif`, `.mp4`), if any.
    pub fn of_path(path: &Path) -> Option<VideoFormat> {
        match path.extension()?.to_str()? {
            "gif" => Some(VideoFormat::Gif),
            "mp4" => Some(VideoFormat::Mp4),
            _ => None,
        }
    }

    /// The file extension: `gif` or `mp4`.
    pub fn extension(self) -> &'static str {
        match self {
            VideoFormat::Gif => "gif",
            VideoFormat::Mp4 => "mp4",
        }
    }

    /// The frame rate a video asked to play at `fps` really has (see the
    /// module docs).
    pub fn played_fps(self, fps: u32) -> f64 {
        match self {
            VideoFormat::Gif => 100.0 / f64::from(gif_delay(fps)),
            VideoFormat::Mp4 => f64::from(fps),
        }
    }
}

/// A GIF frame's delay in hundredths of a second for `fps` (at least 1).
fn gif_delay(fps: u32) -> u16 {
    (100.0 / f64::from(fps.max(1))).round().clamp(1.0, 65535.0) as u16
}

/// A GIF encoder's error: its I/O error itself (whose message the
/// encoder's would repeat), else the encoder's message.
fn gif_error(e: gif::EncodingError) -> anyhow::Error {
    match e {
        gif::EncodingError::Io(io) => anyhow::Error::new(io),
        other => anyhow!("{other}"),
    }
}

/// The message when `--format mp4` finds no ffmpeg.
pub const NO_FFMPEG_HINT: &str = "an mp4 needs ffmpeg on PATH (Debian's package ffmpeg; \
     `bash scripts/setup.sh --tests` installs it); a GIF needs nothing";

enum Sink {
    Gif {
        frames: Option<SyncSender<Vec<u8>>>,
        worker: Option<JoinHandle<Result<()>>>,
    },
    Mp4 {
        child: Child,
        stdin: Option<ChildStdin>,
        /// The file ffmpeg writes, for messages.
        path: String,
    },
}

/// A video being written, a frame at a time ([`VideoWriter::push`]), done
/// by [`VideoWriter::finish`].
pub struct VideoWriter {
    width: u32,
    height: u32,
    frames: usize,
    sink: Sink,
}

impl VideoWriter {
    /// Starts `path`: `width` x `height` frames played at `fps`. An mp4
    /// needs ffmpeg ([`NO_FFMPEG_HINT`] otherwise) and an even width and
    /// height (H.264's 4:2:0 colour).
    pub fn create(
        path: &Path,
        format: VideoFormat,
        width: u32,
        height: u32,
        fps: u32,
    ) -> Result<VideoWriter> {
        if width == 0 || height == 0 || width > 4096 || height > 4096 {
            bail!("a video of {width}x{height} pixels: both sides must be in 1..=4096");
        }
        if fps == 0 || fps > 1000 {
            bail!("a video at {fps} frames per second: the rate must be in 1..=1000");
        }
        let sink = match format {
            VideoFormat::Gif => {
                let file = std::fs::File::create(path)
                    .with_context(|| format!("creating {}", path.display()))?;
                let (w, h) = (width as u16, height as u16);
                let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[])
                    .with_context(|| format!("starting {}", path.display()))?;
                enc.set_repeat(gif::Repeat::Infinite)?;
                let (tx, rx) = sync_channel::<Vec<u8>>(4);
                let delay = gif_delay(fps);
                let what = path.display().to_string();
                let worker = std::thread::spawn(move || -> Result<()> {
                    for rgb in rx {
                        let mut frame = gif::Frame::from_rgb_speed(w, h, &rgb, 10);
                        frame.delay = delay;
                        enc.write_frame(&frame)
                            .map_err(gif_error)
                            .with_context(|| format!("writing a frame of {what}"))?;
                    }
                    let mut out = enc
                        .into_inner()
                        .map_err(anyhow::Error::new)
                        .with_context(|| format!("finishing {what}"))?;
                    out.flush().with_context(|| format!("writing {what}"))?;
                    Ok(())
                });
                Sink::Gif {
                    frames: Some(tx),
                    worker: Some(worker),
                }
            }
            VideoFormat::Mp4 => {
                if width % 2 == 1 || height % 2 == 1 {
                    bail!(
                        "an mp4 of {width}x{height}: H.264's 4:2:0 colour needs an even width \
                         and height"
                    );
                }
                let mut child = Command::new("ffmpeg")
                    .args(["-nostdin", "-v", "error", "-y", "-f", "rawvideo"])
                    .args(["-pix_fmt", "rgb24", "-s", &format!("{width}x{height}")])
                    .args(["-framerate", &fps.to_string(), "-i", "pipe:0", "-an"])
                    .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "20"])
                    .args(["-pix_fmt", "yuv420p", "-f", "mp4"])
                    .arg(path)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .map_err(|e| match e.kind() {
                        std::io::ErrorKind::NotFound => anyhow!("{NO_FFMPEG_HINT}"),
                        _ => anyhow!("starting ffmpeg: {e}"),
                    })?;
                let stdin = child.stdin.take();
                Sink::Mp4 {
                    child,
                    stdin,
                    path: path.display().to_string(),
                }
            }
        };
        Ok(VideoWriter {
            width,
            height,
            frames: 0,
            sink,
        })
    }

    /// Appends a frame: `height` rows of `width` RGB pixels, top row first.
    pub fn push(&mut self, rgb: &[u8]) -> Result<()> {
        let want = 3 * self.width as usize * self.height as usize;
        if rgb.len() != want {
            bail!(
                "a frame of {} bytes for a {}x{} video ({want} bytes)",
                rgb.len(),
                self.width,
                self.height
            );
        }
        match &mut self.sink {
            Sink::Gif { frames, worker } => {
                let sent = frames
                    .as_ref()
                    .map(|tx| tx.send(rgb.to_vec()).is_ok())
                    .unwrap_or(false);
                if !sent {
                    // The worker stopped: its error says why.
                    drop(frames.take());
                    let w = worker.take().expect("the GIF worker");
                    w.join().map_err(|_| anyhow!("the GIF encoder stopped"))??;
                    bail!("the GIF encoder stopped");
                }
            }
            Sink::Mp4 { child, stdin, path } => {
                let pipe = stdin.as_mut().expect("ffmpeg's input");
                if pipe.write_all(rgb).is_err() {
                    drop(stdin.take());
                    let out = child.wait_with_output_stderr();
                    bail!("ffmpeg stopped writing {path}: {out}");
                }
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Ends the video (waits for the encoder) and returns the frame count.
    pub fn finish(mut self) -> Result<usize> {
        match &mut self.sink {
            Sink::Gif { frames, worker } => {
                drop(frames.take());
                if let Some(w) = worker.take() {
                    w.join().map_err(|_| anyhow!("the GIF encoder stopped"))??;
                }
            }
            Sink::Mp4 { child, stdin, path } => {
                drop(stdin.take());
                let status = child.wait().context("waiting for ffmpeg")?;
                if !status.success() {
                    let err = child.wait_with_output_stderr();
                    bail!("ffmpeg failed writing {path} ({status}): {err}");
                }
            }
        }
        Ok(self.frames)
    }
}

/// A video dropped before [`VideoWriter::finish`] (an error on the way)
/// stops its encoder: the GIF worker is joined, ffmpeg is killed.
impl Drop for VideoWriter {
    fn drop(&mut self) {
        match &mut self.sink {
            Sink::Gif { frames, worker } => {
                drop(frames.take());
                if let Some(w) = worker.take() {
                    let _ = w.join();
                }
            }
            Sink::Mp4 { child, stdin, .. } => {
                if stdin.take().is_some() {
                    let _ = child.kill();
                }
                let _ = child.wait();
            }
        }
    }
}

/// What a child process wrote to its piped stderr (first line kept short).
trait StderrText {
    fn wait_with_output_stderr(&mut self) -> String;
}

impl StderrText for Child {
    fn wait_with_output_stderr(&mut self) -> String {
        use std::io::Read;
        let _ = self.wait();
        let mut text = String::new();
        if let Some(mut e) = self.stderr.take() {
            let _ = e.read_to_string(&mut text);
        }
        let text = text.trim();
        if text.is_empty() {
            "no message".to_string()
        } else {
            text.lines().take(3).collect::<Vec<_>>().join(" / ")
        }
    }
}

/// Writes `lines` in white on a dark translucent band at the top left of
/// the frame (`height` rows of `width` RGB pixels), the text's height
/// `height / 24` pixels (20 at 480), or less where the widest line would
/// not fit.
pub fn caption(rgb: &mut [u8], width: u32, height: u32, lines: &[String]) -> Result<()> {
    if rgb.len() != 3 * width as usize * height as usize {
        bail!(
            "caption: a frame of {} bytes is not {width}x{height} RGB",
            rgb.len()
        );
    }
    if lines.is_empty() {
        return Ok(());
    }
    ensure_font()?;
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    let widest = |size: u32| {
        let style = TextStyle::from((FAMILY, size).into_font());
        lines
            .iter()
            .map(|l| {
                root.estimate_text_size(l, &style)
                    .map(|(w, _)| w)
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0)
    };
    // height / 24 pixels, smaller (down to 8) where the widest line would
    // not fit the frame.
    let mut size = (height / 24).max(8);
    let room = width.saturating_sub(2 * (size / 3).max(2));
    let w0 = widest(size);
    if w0 > room {
        size = ((size as f64 * room as f64 / w0 as f64).floor() as u32).max(8);
    }
    let style = TextStyle::from((FAMILY, size).into_font()).color(&WHITE);
    let pad = (size / 3).max(2) as i32;
    let line_h = (size as f64 * 1.25).round() as i32;
    let text_w = widest(size) as i32;
    let band = Rectangle::new(
        [
            (0, 0),
            (text_w + 2 * pad, line_h * lines.len() as i32 + 2 * pad),
        ],
        RGBAColor(0, 0, 0, 0.55).filled(),
    );
    root.draw(&band).map_err(|e| anyhow!("caption: {e}"))?;
    for (k, line) in lines.iter().enumerate() {
        root.draw_text(line, &style, (pad, pad + k as i32 * line_h))
            .map_err(|e| anyhow!("caption: {e}"))?;
    }
    root.present().map_err(|e| anyhow!("caption: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gif_delays_are_hundredths() {
        assert_eq!(gif_delay(50), 2);
        assert_eq!(gif_delay(25), 4);
        assert_eq!(gif_delay(30), 3);
        assert_eq!(gif_delay(1000), 1);
        assert_eq!(VideoFormat::Gif.played_fps(25), 25.0);
        assert!((VideoFormat::Gif.played_fps(30) - 100.0 / 3.0).abs() < 1e-12);
        assert_eq!(VideoFormat::Mp4.played_fps(30), 30.0);
    }

    #[test]
    fn formats_parse_and_follow_extensions() {
        assert_eq!(VideoFormat::parse("gif").unwrap(), VideoFormat::Gif);
        assert!(VideoFormat::parse("avi").is_err());
        assert_eq!(
            VideoFormat::of_path(Path::new("a/b.mp4")),
            Some(VideoFormat::Mp4)
        );
        assert_eq!(VideoFormat::of_path(Path::new("a/b")), None);
    }

    #[test]
    fn a_gif_holds_every_frame_pushed() {
        let dir = std::env::temp_dir().join(format!("dac-video-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.gif");
        let mut w = VideoWriter::create(&path, VideoFormat::Gif, 8, 6, 25).unwrap();
        for k in 0..3u8 {
            w.push(&[80 * k; 3 * 8 * 6]).unwrap();
        }
        assert!(w.push(&[0; 5]).is_err());
        assert_eq!(w.finish().unwrap(), 3);
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut dec = opts.read_info(std::fs::File::open(&path).unwrap()).unwrap();
        let mut n = 0;
        while let Some(f) = dec.read_next_frame().unwrap() {
            assert_eq!((f.width, f.height, f.delay), (8, 6, 4));
            assert_eq!(f.buffer[0], 80 * n as u8);
            n += 1;
        }
        assert_eq!(n, 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_caption_changes_the_top_left_only() {
        let (w, h) = (480u32, 240u32);
        let lines = ["step 12".to_string(), "return 3.5".to_string()];
        let mut rgb = vec![100u8; 3 * (w * h) as usize];
        caption(&mut rgb, w, h, &lines).unwrap();
        let px = |rgb: &[u8], x: u32, y: u32| rgb[3 * (y * w + x) as usize];
        assert!(px(&rgb, 2, 2) < 100, "the band darkens the corner");
        assert_eq!(px(&rgb, w - 1, h - 1), 100, "the far corner is untouched");
        let bright = |rgb: &[u8], width: u32| {
            (0..h)
                .flat_map(|y| (0..width).map(move |x| (x, y)))
                .filter(|&(x, y)| px(rgb, x, y) > 200)
                .count()
        };
        let text = bright(&rgb, w);
        assert!(text > 20, "white text: {text} bright pixels");
        // A line too long for a narrow frame at height / 24 = 20 pixels is
        // drawn smaller, all of it inside: the band ends before the
        // frame's right edge (at 20 pixels it would run past it).
        let (nw, nh) = (240u32, 480u32);
        let long = ["hopper-medium-expert  checkpoint 10000".to_string()];
        let mut small = vec![100u8; 3 * (nw * nh) as usize];
        caption(&mut small, nw, nh, &long).unwrap();
        let at = |x: u32, y: u32| small[3 * (y * nw + x) as usize];
        assert!(at(2, 2) < 100, "a band");
        assert_eq!(at(nw - 1, 2), 100, "the band stops inside the frame");
    }
}
