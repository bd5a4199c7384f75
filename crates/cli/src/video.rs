//! Video input and output through the `ffmpeg`/`ffprobe` programs run as subprocesses
//! (not part of the paper, which reads live cameras; this is how recorded pairs arrive).
//!
//! Why a subprocess rather than a binding: it needs no FFmpeg development headers at build
//! time, works with whatever FFmpeg the platform has, and a crash in a decoder cannot take the
//! tool down with it. Frames cross the pipe as raw pixels (`-f rawvideo`) and are read in
//! exact frame-sized chunks, so memory stays one frame per stream.
//!
//! - Colour is decoded as `rgb24` (any source depth; 10/16-bit colour is reduced to 8 bits).
//! - Thermal is decoded as `gray16le` when the stream's pixel format is a deep grey
//!   (`gray10le`, `gray12le`, `gray16le`, ...), else as `gray`: an 8-bit grey stays as is and a
//!   pseudo-colour (palette) thermal video is read by its luminance.
//! - `THERMOVIS_FFMPEG` / `THERMOVIS_FFPROBE` name other programs (tests use them to check
//!   the error when FFmpeg is missing).

use crate::sequence::ThermalImage;
use anyhow::{bail, Context, Result};
use image::{GrayImage, ImageBuffer, RgbImage};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::thread::JoinHandle;

/// Most of FFmpeg's stderr kept for an error message.
const STDERR_KEEP: usize = 4000;

pub fn ffmpeg_program() -> String {
    std::env::var("THERMOVIS_FFMPEG").unwrap_or_else(|_| "ffmpeg".into())
}

pub fn ffprobe_program() -> String {
    std::env::var("THERMOVIS_FFPROBE").unwrap_or_else(|_| "ffprobe".into())
}

fn spawn_error(program: &str, why: &str, e: std::io::Error) -> anyhow::Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        anyhow::anyhow!(
            "cannot run {program} (needed {why}): program not found; install FFmpeg (e.g. apt-get install ffmpeg)"
        )
    } else {
        anyhow::anyhow!("cannot run {program} (needed {why}): {e}")
    }
}

/// What `ffprobe` says about a file's first video stream.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    pub pix_fmt: String,
    /// Frames, when the container records it (MP4 does, Matroska usually not).
    pub frames: Option<u64>,
    /// Frames per second, when known.
    pub fps: Option<f64>,
}

impl VideoInfo {
    /// A deep grey stream, decoded to 16 bits.
    pub fn is_deep_gray(&self) -> bool {
        let f = self.pix_fmt.as_str();
        (f.starts_with("gray") && f != "gray" && f != "gray8" && !f.contains("f32"))
            || f.starts_with("y16")
    }
}

fn check_file(path: &Path) -> Result<()> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !meta.is_file() {
        bail!("{} is not a file", path.display());
    }
    if meta.len() == 0 {
        bail!("{} is empty (0 bytes)", path.display());
    }
    Ok(())
}

fn last_lines(s: &str) -> String {
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.is_empty() {
        return "FFmpeg stopped without a message".into();
    }
    let start = lines.len().saturating_sub(2);
    lines[start..].join(" / ")
}

/// A command for an FFmpeg process that lives as long as the run: in a process group of its
/// own, so that Ctrl-C at the terminal (sent to the whole foreground group) reaches only
/// thermovis, which stops before its next frame and ends the child itself (on drop). In the
/// terminal's group, FFmpeg stopped first and the run failed on a broken pipe to its video
/// writer instead of reporting the interruption.
fn child_command(program: &str) -> Command {
    let mut cmd = Command::new(program);
    #[cfg(unix)]
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    cmd
}

/// The FFmpeg children alive now, by process id (each leads a process group of its own),
/// so that a forced exit (a second Ctrl-C, which skips every drop) can end them: the
/// terminal's signal does not reach them, and orphaned, a writer would go on filling its
/// file in the run's staging folder.
static CHILDREN: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

fn children() -> std::sync::MutexGuard<'static, Vec<u32>> {
    CHILDREN.lock().unwrap_or_else(|e| e.into_inner())
}

/// An FFmpeg child, listed in [`CHILDREN`] while it lives.
struct Ffmpeg(Child);

impl Ffmpeg {
    fn new(child: Child) -> Self {
        children().push(child.id());
        Ffmpeg(child)
    }
}

impl std::ops::Deref for Ffmpeg {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Ffmpeg {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Ffmpeg {
    fn drop(&mut self) {
        let id = self.0.id();
        children().retain(|&p| p != id);
    }
}

/// Ends every FFmpeg child at once (SIGKILL to its process group), for a forced exit.
pub fn kill_children() {
    #[cfg(unix)]
    for &pid in children().iter() {
        if let Ok(pid) = i32::try_from(pid) {
            use nix::sys::signal::{killpg, Signal};
            let _ = killpg(nix::unistd::Pid::from_raw(pid), Signal::SIGKILL);
        }
    }
}

/// Reads a video's size, pixel format, frame count and rate with `ffprobe`.
pub fn probe(path: &Path) -> Result<VideoInfo> {
    check_file(path)?;
    let program = ffprobe_program();
    let out = Command::new(&program)
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,pix_fmt,nb_frames,r_frame_rate",
            "-of",
            "default=noprint_wrappers=1",
        ])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error(&program, &format!("to read {}", path.display()), e))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        bail!(
            "{} is not a video FFmpeg can read: {}",
            path.display(),
            last_lines(&stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k).and_then(|r| r.strip_prefix('=')))
            .map(|v| v.trim().to_string())
    };
    let (Some(w), Some(h)) = (field("width"), field("height")) else {
        bail!("{} has no video stream", path.display());
    };
    let (width, height) = match (w.parse::<u32>(), h.parse::<u32>()) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => bail!("{}: video size '{w}x{h}' is not usable", path.display()),
    };
    let fps = field("r_frame_rate").and_then(|r| {
        let (a, b) = r.split_once('/')?;
        let (a, b): (f64, f64) = (a.parse().ok()?, b.parse().ok()?);
        (b > 0.0 && a > 0.0).then_some(a / b)
    });
    Ok(VideoInfo {
        width,
        height,
        pix_fmt: field("pix_fmt").unwrap_or_default(),
        frames: field("nb_frames").and_then(|n| n.parse().ok()),
        fps,
    })
}

/// Collects a child's stderr on a thread (an undrained pipe would block FFmpeg), keeping
/// the end of it.
fn drain(mut r: impl Read + Send + 'static) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        while let Ok(n) = r.read(&mut chunk) {
            if n == 0 {
                break;
            }
            buf.extend_from_slice(&chunk[..n]);
            if buf.len() > 2 * STDERR_KEEP {
                buf.drain(..buf.len() - STDERR_KEEP);
            }
        }
        String::from_utf8_lossy(&buf).into_owned()
    })
}

/// Pixel layout a reader decodes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decode {
    Rgb24,
    Gray8,
    Gray16,
}

impl Decode {
    fn pix_fmt(self) -> &'static str {
        match self {
            Decode::Rgb24 => "rgb24",
            Decode::Gray8 => "gray",
            Decode::Gray16 => "gray16le",
        }
    }
    fn bytes_per_pixel(self) -> usize {
        match self {
            Decode::Rgb24 => 3,
            Decode::Gray8 => 1,
            Decode::Gray16 => 2,
        }
    }
}

/// Decodes one video file frame by frame through `ffmpeg ... -f rawvideo -`.
pub struct VideoReader {
    path: PathBuf,
    pub info: VideoInfo,
    decode: Decode,
    child: Option<Ffmpeg>,
    stdout: Option<ChildStdout>,
    stderr: Option<JoinHandle<String>>,
    /// Frames returned so far.
    pub index: u64,
    done: bool,
}

impl VideoReader {
    pub fn open(path: &Path, decode: Decode) -> Result<Self> {
        Self::open_with(path, decode, &ffmpeg_program())
    }

    /// [`VideoReader::open`] with a given `ffmpeg` program.
    fn open_with(path: &Path, decode: Decode, program: &str) -> Result<Self> {
        let info = probe(path)?;
        let mut child = child_command(program)
            .args(["-nostdin", "-v", "error", "-i"])
            .arg(path)
            .args([
                "-map",
                "0:v:0",
                "-f",
                "rawvideo",
                "-pix_fmt",
                decode.pix_fmt(),
                "-",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error(program, &format!("to read {}", path.display()), e))?;
        let stdout = child.stdout.take();
        let stderr = child.stderr.take().map(drain);
        Ok(VideoReader {
            path: path.to_path_buf(),
            info,
            decode,
            child: Some(Ffmpeg::new(child)),
            stdout,
            stderr,
            index: 0,
            done: false,
        })
    }

    /// A colour video.
    pub fn color(path: &Path) -> Result<Self> {
        Self::open(path, Decode::Rgb24)
    }

    /// A thermal video: deep grey kept at 16 bits, anything else read as 8-bit luminance.
    pub fn thermal(path: &Path) -> Result<Self> {
        let info = probe(path)?;
        Self::open(
            path,
            if info.is_deep_gray() {
                Decode::Gray16
            } else {
                Decode::Gray8
            },
        )
    }

    fn frame_bytes(&self) -> usize {
        self.info.width as usize * self.info.height as usize * self.decode.bytes_per_pixel()
    }

    /// Waits for FFmpeg and turns a failure into an error naming the file.
    fn finish(&mut self) -> Result<()> {
        self.done = true;
        self.stdout = None;
        let status = match self.child.take() {
            Some(mut c) => c
                .wait()
                .with_context(|| format!("ffmpeg reading {}", self.path.display()))?,
            None => return Ok(()),
        };
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        // At `-v error` FFmpeg only speaks up about damage ("File ended prematurely",
        // corrupt packets): a damaged video is an error, not a silently shorter run.
        if !status.success() || !stderr.trim().is_empty() {
            bail!(
                "cannot decode {} (truncated or corrupt?) after {} frame(s): {}",
                self.path.display(),
                self.index,
                last_lines(&stderr)
            );
        }
        if let Some(n) = self.info.frames.filter(|&n| self.index < n) {
            bail!(
                "{} is truncated: {} of the {n} frames its header announces",
                self.path.display(),
                self.index
            );
        }
        Ok(())
    }

    /// The next frame's raw bytes, `None` at the end of the video.
    pub fn next_raw(&mut self) -> Result<Option<Vec<u8>>> {
        if self.done {
            return Ok(None);
        }
        let n = self.frame_bytes();
        let mut buf = vec![0u8; n];
        let mut got = 0;
        let stdout = self.stdout.as_mut().context("video reader closed")?;
        while got < n {
            match stdout.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot read {}", self.path.display()))
                }
            }
        }
        if got == 0 {
            self.finish()?;
            if self.index == 0 {
                bail!("{} has no decodable frames", self.path.display());
            }
            return Ok(None);
        }
        if got < n {
            let index = self.index;
            // The short frame is the clearer message; FFmpeg's own complaint, if any, is moot.
            let _ = self.finish();
            bail!(
                "{}: frame {index} is truncated ({got} of {n} bytes)",
                self.path.display()
            );
        }
        self.index += 1;
        Ok(Some(buf))
    }

    pub fn next_color(&mut self) -> Result<Option<RgbImage>> {
        let (w, h) = (self.info.width, self.info.height);
        Ok(match self.next_raw()? {
            Some(raw) => Some(
                match self.decode {
                    Decode::Rgb24 => RgbImage::from_raw(w, h, raw),
                    Decode::Gray8 => GrayImage::from_raw(w, h, raw)
                        .map(|g| image::DynamicImage::ImageLuma8(g).to_rgb8()),
                    Decode::Gray16 => bail!("{}: not decoded as colour", self.path.display()),
                }
                .context("frame size")?,
            ),
            None => None,
        })
    }

    pub fn next_thermal(&mut self) -> Result<Option<ThermalImage>> {
        let (w, h) = (self.info.width, self.info.height);
        Ok(match self.next_raw()? {
            Some(raw) => Some(match self.decode {
                Decode::Gray8 => ThermalImage::U8(GrayImage::from_raw(w, h, raw).context("size")?),
                Decode::Gray16 => {
                    let px: Vec<u16> = raw
                        .chunks_exact(2)
                        .map(|c| u16::from_le_bytes([c[0], c[1]]))
                        .collect();
                    ThermalImage::U16(ImageBuffer::from_raw(w, h, px).context("size")?)
                }
                Decode::Rgb24 => bail!("{}: not decoded as thermal", self.path.display()),
            }),
            None => None,
        })
    }

    /// Skips `n` frames (a frame offset); fewer in the video is an error naming it.
    pub fn skip(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            if self.next_raw()?.is_none() {
                bail!(
                    "{} has only {} frame(s), fewer than the --frame-offset skips",
                    self.path.display(),
                    self.index
                );
            }
        }
        Ok(())
    }
}

impl Drop for VideoReader {
    fn drop(&mut self) {
        self.stdout = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The encoders this FFmpeg offers, in order of preference for our outputs.
fn pick_encoder() -> Result<&'static str> {
    let program = ffmpeg_program();
    let out = Command::new(&program)
        .args(["-hide_banner", "-v", "error", "-encoders"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error(&program, "to write video", e))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let has = |name: &str| {
        text.lines()
            .any(|l| l.split_whitespace().nth(1) == Some(name))
    };
    ["libx264", "mpeg4", "ffv1"]
        .into_iter()
        .find(|e| has(e))
        .context("this FFmpeg has none of the encoders libx264, mpeg4, ffv1")
}

/// Writes RGB frames as a video through `ffmpeg -f rawvideo -i -`, to a temporary name
/// renamed on [`VideoWriter::finish`] (dropped unfinished, the temporary file is removed).
pub struct VideoWriter {
    path: PathBuf,
    tmp: PathBuf,
    size: (u32, u32),
    child: Option<Ffmpeg>,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    pub frames: u64,
}

impl VideoWriter {
    /// An MP4 (libx264, else mpeg4) or, when only ffv1 exists, Matroska content under `path`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        let encoder = pick_encoder()?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
        let program = ffmpeg_program();
        let mut cmd = child_command(&program);
        cmd.args(["-nostdin", "-v", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgb24", "-s", &format!("{width}x{height}")])
            .args(["-r", &format!("{fps}"), "-i", "-", "-c:v", encoder]);
        match encoder {
            // yuv420p needs even sizes; pad by one pixel where needed.
            "libx264" | "mpeg4" => {
                cmd.args([
                    "-pix_fmt",
                    "yuv420p",
                    "-vf",
                    "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                ]);
                if encoder == "mpeg4" {
                    cmd.args(["-q:v", "3"]);
                }
                cmd.args(["-f", "mp4"]);
            }
            _ => {
                cmd.args(["-f", "matroska"]);
            }
        }
        let mut child = cmd
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error(&program, &format!("to write {}", path.display()), e))?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(drain);
        Ok(VideoWriter {
            path: path.to_path_buf(),
            tmp,
            size: (width, height),
            child: Some(Ffmpeg::new(child)),
            stdin,
            stderr,
            frames: 0,
        })
    }

    pub fn write(&mut self, frame: &RgbImage) -> Result<()> {
        if frame.dimensions() != self.size {
            bail!(
                "{}: frame {} is {}x{}, the video is {}x{}",
                self.path.display(),
                self.frames,
                frame.width(),
                frame.height(),
                self.size.0,
                self.size.1
            );
        }
        let stdin = self.stdin.as_mut().context("video writer closed")?;
        if let Err(e) = stdin.write_all(frame.as_raw()) {
            let stderr = self.close();
            return Err(e).with_context(|| {
                format!(
                    "cannot write {}: {}",
                    self.path.display(),
                    last_lines(&stderr)
                )
            });
        }
        self.frames += 1;
        Ok(())
    }

    fn close(&mut self) -> String {
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.wait();
        }
        self.stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }

    /// Closes the stream, waits for FFmpeg and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        self.stdin = None;
        let status = match self.child.take() {
            Some(mut c) => c.wait().ok(),
            None => None,
        };
        let stderr = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if !status.is_some_and(|s| s.success()) {
            bail!(
                "cannot write {}: {}",
                self.path.display(),
                last_lines(&stderr)
            );
        }
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Whether `ffmpeg` and `ffprobe` can be run (the demo writes its MP4 only then; tests skip
/// without them).
pub fn available() -> bool {
    [ffmpeg_program(), ffprobe_program()].iter().all(|p| {
        Command::new(p)
            .arg("-version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("thermovis-video-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn write_then_read_back_rgb_lossless_sizes_and_count() {
        if !available() {
            thermovis::test_support::skip(format_args!("skipping: ffmpeg/ffprobe not found"));
            return;
        }
        let d = tmp("rt");
        let p = d.join("v.mp4");
        let mut w = VideoWriter::create(&p, 33, 20, 10.0).unwrap();
        for k in 0..5u8 {
            w.write(&RgbImage::from_pixel(
                33,
                20,
                image::Rgb([k * 40, 128, 255 - k * 40]),
            ))
            .unwrap();
        }
        w.finish().unwrap();
        let mut r = VideoReader::color(&p).unwrap();
        // Padded to an even size by the writer.
        assert_eq!((r.info.width, r.info.height), (34, 20));
        let mut n = 0;
        while let Some(f) = r.next_color().unwrap() {
            let px = f.get_pixel(10, 10).0;
            assert!((px[0] as i32 - n * 40).abs() <= 6, "frame {n}: {px:?}");
            n += 1;
        }
        assert_eq!(n, 5);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn non_video_and_empty_files_are_named() {
        if !available() {
            thermovis::test_support::skip(format_args!("skipping: ffmpeg/ffprobe not found"));
            return;
        }
        let d = tmp("bad");
        let p = d.join("notes.mp4");
        std::fs::write(&p, b"this is not a video at all").unwrap();
        let e = format!("{:#}", VideoReader::color(&p).err().unwrap());
        assert!(e.contains("notes.mp4") && e.contains("not a video"), "{e}");
        let z = d.join("zero.mkv");
        std::fs::write(&z, b"").unwrap();
        let e = format!("{:#}", VideoReader::thermal(&z).err().unwrap());
        assert!(e.contains("zero.mkv") && e.contains("empty"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A stand-in `ffmpeg` that emits 100 bytes and exits: the reader must report a
    /// truncated frame naming the file (real FFmpeg only ever writes whole frames).
    #[test]
    fn a_partial_frame_is_an_error_naming_the_file() {
        if !available() {
            thermovis::test_support::skip(format_args!("skipping: ffmpeg/ffprobe not found"));
            return;
        }
        use std::os::unix::fs::PermissionsExt;
        let d = tmp("partial");
        let p = d.join("v.mp4");
        let mut w = VideoWriter::create(&p, 16, 8, 5.0).unwrap();
        w.write(&RgbImage::new(16, 8)).unwrap();
        w.finish().unwrap();
        let fake = d.join("fake-ffmpeg");
        std::fs::write(&fake, "#!/bin/sh\nhead -c 100 /dev/zero\n").unwrap();
        std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
        let mut r = VideoReader::open_with(&p, Decode::Rgb24, fake.to_str().unwrap()).unwrap();
        let e = format!("{:#}", r.next_color().err().unwrap());
        assert!(
            e.contains("v.mp4") && e.contains("truncated") && e.contains("100 of 384 bytes"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn deep_gray_formats() {
        let info = |f: &str| VideoInfo {
            width: 1,
            height: 1,
            pix_fmt: f.into(),
            frames: None,
            fps: None,
        };
        assert!(info("gray16le").is_deep_gray());
        assert!(info("gray12le").is_deep_gray());
        assert!(!info("gray").is_deep_gray());
        assert!(!info("yuv420p").is_deep_gray());
    }
}
