//! Video files from packed RGB frames. GIF is written in pure Rust (the image-rs `gif`
//! crate: a fixed 252-colour palette, and each frame keeps only the pixels that changed,
//! the rest transparent, which LZW then squeezes to little); MP4 (H.264) and animated
//! WebP go through the system's `ffmpeg` (libx264 / libwebp on one thread), found as
//! `$ROADTEST_FFMPEG` or on `PATH`. No H.264 encoder is written in Rust and kept up, and
//! binding libx264 would put a C build in every build of the tool; a machine without
//! ffmpeg still gets GIF.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// A video container and codec.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VideoKind {
    /// H.264 in MP4, through ffmpeg.
    Mp4,
    /// Animated WebP, through ffmpeg.
    Webp,
    /// Animated GIF, pure Rust.
    Gif,
}

impl VideoKind {
    /// The kind a file name asks for, by its extension.
    pub fn of(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "mp4" => Some(Self::Mp4),
            "webp" => Some(Self::Webp),
            "gif" => Some(Self::Gif),
            _ => None,
        }
    }

    /// Its media type, for a page that embeds it.
    pub fn mime(self) -> &'static str {
        match self {
            Self::Mp4 => "video/mp4",
            Self::Webp => "image/webp",
            Self::Gif => "image/gif",
        }
    }

    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Mp4 => "mp4",
            Self::Webp => "webp",
            Self::Gif => "gif",
        }
    }
}

/// Why a video could not be written.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// MP4 or WebP asked for where no ffmpeg runs.
    #[error(
        ".{0} is encoded by ffmpeg, which was not found (install it, e.g. apt-get install ffmpeg, or set ROADTEST_FFMPEG to its path); .gif is written without it"
    )]
    NoFfmpeg(&'static str),
    /// ffmpeg failed.
    #[error("ffmpeg ({path}) failed: {message}")]
    Ffmpeg {
        /// The ffmpeg that ran.
        path: String,
        /// What it said.
        message: String,
    },
    /// The GIF encoder failed.
    #[error("GIF encoding failed: {0}")]
    Gif(String),
    /// A frame of the wrong size.
    #[error("a frame of {got} bytes for a {width}x{height} video ({} expected)", width * height * 3)]
    FrameSize {
        /// Bytes given.
        got: usize,
        /// Frame width.
        width: usize,
        /// Frame height.
        height: usize,
    },
}

/// The ffmpeg to use: `$ROADTEST_FFMPEG`, else `ffmpeg` on `PATH`, if it runs.
pub fn ffmpeg() -> Option<PathBuf> {
    let candidate = std::env::var_os("ROADTEST_FFMPEG")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("ffmpeg"));
    let ran = Command::new(&candidate)
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    matches!(ran, Ok(s) if s.success()).then_some(candidate)
}

/// Frames in, a video file's bytes out ([`Self::finish`]).
pub struct VideoWriter {
    width: usize,
    height: usize,
    inner: Inner,
}

enum Inner {
    Ffmpeg {
        child: Child,
        path: PathBuf,
        out: PathBuf,
    },
    Gif {
        encoder: gif::Encoder<Vec<u8>>,
        lut: Vec<u8>,
        previous: Vec<u8>,
        delay_cs: u16,
    },
}

/// The GIF's palette index for "unchanged since the last frame".
const TRANSPARENT: u8 = 255;
/// Levels per channel of the fixed palette (6 x 7 x 6 = 252 colours).
const LEVELS: [usize; 3] = [6, 7, 6];

fn palette() -> Vec<u8> {
    let mut out = Vec::with_capacity(256 * 3);
    for r in 0..LEVELS[0] {
        for g in 0..LEVELS[1] {
            for b in 0..LEVELS[2] {
                for (v, n) in [(r, LEVELS[0]), (g, LEVELS[1]), (b, LEVELS[2])] {
                    out.push((v * 255 / (n - 1)) as u8);
                }
            }
        }
    }
    out.resize(256 * 3, 0);
    out
}

/// Palette index of every colour at 5 bits a channel.
fn palette_lut() -> Vec<u8> {
    // The nearest level to the middle of the 5-bit bucket.
    let round = |v5: usize, n: usize| {
        (((v5 * 8 + 4) * (n - 1)) as f64 / 255.0)
            .round()
            .min((n - 1) as f64) as usize
    };
    let mut lut = vec![0u8; 32 * 32 * 32];
    for r in 0..32 {
        for g in 0..32 {
            for b in 0..32 {
                let (ri, gi, bi) = (
                    round(r, LEVELS[0]),
                    round(g, LEVELS[1]),
                    round(b, LEVELS[2]),
                );
                lut[(r << 10) | (g << 5) | b] = ((ri * LEVELS[1] + gi) * LEVELS[2] + bi) as u8;
            }
        }
    }
    lut
}

impl VideoWriter {
    /// A writer of `kind` for frames of `width` x `height` at `fps`.
    pub fn new(kind: VideoKind, width: usize, height: usize, fps: u32) -> Result<Self, VideoError> {
        let inner = match kind {
            VideoKind::Gif => {
                let (w, h) = (width as u16, height as u16);
                let mut encoder = gif::Encoder::new(Vec::new(), w, h, &palette())
                    .map_err(|e| VideoError::Gif(e.to_string()))?;
                encoder
                    .set_repeat(gif::Repeat::Infinite)
                    .map_err(|e| VideoError::Gif(e.to_string()))?;
                Inner::Gif {
                    encoder,
                    lut: palette_lut(),
                    previous: Vec::new(),
                    delay_cs: (100 / fps.max(1)) as u16,
                }
            }
            VideoKind::Mp4 | VideoKind::Webp => {
                let path = ffmpeg().ok_or(VideoError::NoFfmpeg(kind.extension()))?;
                static NEXT: std::sync::atomic::AtomicUsize =
                    std::sync::atomic::AtomicUsize::new(0);
                let out = std::env::temp_dir().join(format!(
                    "roadtest-video-{}-{}.{}",
                    std::process::id(),
                    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
                    kind.extension()
                ));
                let size = format!("{width}x{height}");
                let rate = fps.to_string();
                let mut args: Vec<&str> = vec![
                    "-hide_banner",
                    "-loglevel",
                    "error",
                    "-y",
                    "-f",
                    "rawvideo",
                    "-pix_fmt",
                    "rgb24",
                    "-s",
                    &size,
                    "-r",
                    &rate,
                    "-i",
                    "-",
                    "-threads",
                    "1",
                ];
                match kind {
                    VideoKind::Mp4 => args.extend([
                        "-c:v",
                        "libx264",
                        "-preset",
                        "veryfast",
                        "-crf",
                        "26",
                        "-pix_fmt",
                        "yuv420p",
                        "-movflags",
                        "+faststart",
                        "-f",
                        "mp4",
                    ]),
                    _ => args.extend([
                        "-c:v",
                        "libwebp_anim",
                        "-quality",
                        "70",
                        "-loop",
                        "0",
                        "-f",
                        "webp",
                    ]),
                }
                let child = Command::new(&path)
                    .args(&args)
                    .arg(&out)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .map_err(|e| VideoError::Ffmpeg {
                        path: path.display().to_string(),
                        message: e.to_string(),
                    })?;
                Inner::Ffmpeg { child, path, out }
            }
        };
        Ok(Self {
            width,
            height,
            inner,
        })
    }

    /// Add one frame of packed RGB.
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), VideoError> {
        if rgb.len() != self.width * self.height * 3 {
            return Err(VideoError::FrameSize {
                got: rgb.len(),
                width: self.width,
                height: self.height,
            });
        }
        match &mut self.inner {
            Inner::Ffmpeg { child, path, .. } => {
                let stdin = child.stdin.as_mut().expect("ffmpeg's stdin is piped");
                if let Err(e) = stdin.write_all(rgb) {
                    // ffmpeg has gone: what it said is worth more than the broken pipe.
                    let message = what_it_said(child).unwrap_or_else(|| e.to_string());
                    return Err(VideoError::Ffmpeg {
                        path: path.display().to_string(),
                        message,
                    });
                }
            }
            Inner::Gif {
                encoder,
                lut,
                previous,
                delay_cs,
            } => {
                let mut index: Vec<u8> = rgb
                    .chunks_exact(3)
                    .map(|p| {
                        let k = ((p[0] as usize >> 3) << 10)
                            | ((p[1] as usize >> 3) << 5)
                            | (p[2] as usize >> 3);
                        lut[k]
                    })
                    .collect();
                let full = index.clone();
                if previous.len() == index.len() {
                    for (i, p) in index.iter_mut().zip(previous.iter()) {
                        if i == p {
                            *i = TRANSPARENT;
                        }
                    }
                }
                let frame = gif::Frame {
                    width: self.width as u16,
                    height: self.height as u16,
                    buffer: std::borrow::Cow::Borrowed(&index),
                    delay: *delay_cs,
                    transparent: Some(TRANSPARENT),
                    dispose: gif::DisposalMethod::Keep,
                    ..gif::Frame::default()
                };
                encoder
                    .write_frame(&frame)
                    .map_err(|e| VideoError::Gif(e.to_string()))?;
                *previous = full;
            }
        }
        Ok(())
    }

    /// The finished file's bytes.
    pub fn finish(self) -> Result<Vec<u8>, VideoError> {
        match self.inner {
            Inner::Gif { encoder, .. } => encoder
                .into_inner()
                .map_err(|e| VideoError::Gif(e.to_string())),
            Inner::Ffmpeg {
                mut child,
                path,
                out,
            } => {
                drop(child.stdin.take());
                let failed = |message: String| VideoError::Ffmpeg {
                    path: path.display().to_string(),
                    message,
                };
                let done = child
                    .wait_with_output()
                    .map_err(|e| failed(e.to_string()))?;
                let bytes = std::fs::read(&out);
                let _ = std::fs::remove_file(&out);
                if !done.status.success() {
                    return Err(failed(format!(
                        "{}: {}",
                        done.status,
                        String::from_utf8_lossy(&done.stderr).trim()
                    )));
                }
                bytes.map_err(|e| failed(format!("{}: {e}", out.display())))
            }
        }
    }
}

/// What a child that has gone said on stderr, with its exit status.
fn what_it_said(child: &mut Child) -> Option<String> {
    use std::io::Read;
    drop(child.stdin.take());
    let status = child.wait().ok()?;
    let mut said = String::new();
    child.stderr.as_mut()?.read_to_string(&mut said).ok()?;
    Some(format!("{status}: {}", said.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_lut_maps_primaries_and_greys_to_exact_palette_colours() {
        let (pal, lut) = (palette(), palette_lut());
        let look = |r: u8, g: u8, b: u8| {
            let k = ((r as usize >> 3) << 10) | ((g as usize >> 3) << 5) | (b as usize >> 3);
            let i = lut[k] as usize;
            [pal[3 * i], pal[3 * i + 1], pal[3 * i + 2]]
        };
        assert_eq!(look(0, 0, 0), [0, 0, 0]);
        assert_eq!(look(255, 255, 255), [255, 255, 255]);
        assert_eq!(look(255, 0, 0), [255, 0, 0]);
        assert_eq!(look(0, 0, 255), [0, 0, 255]);
        // Every index is a real colour, never the transparent one.
        assert!(lut.iter().all(|&i| (i as usize) < 252));
        // No colour is off by more than half a level step (255 / 5 / 2 = 25.5 per channel).
        for &(r, g, b) in &[(100u8, 150u8, 200u8), (30, 220, 90), (128, 128, 128)] {
            let got = look(r, g, b);
            for (want, have) in [r, g, b].iter().zip(got) {
                assert!(
                    (*want as i32 - have as i32).abs() <= 30,
                    "{r},{g},{b} -> {got:?}"
                );
            }
        }
    }

    #[test]
    fn a_gif_of_three_frames_decodes_to_three_frames_of_its_size() {
        let (w, h) = (32, 16);
        let mut v = VideoWriter::new(VideoKind::Gif, w, h, 10).unwrap();
        for k in 0..3u8 {
            let frame: Vec<u8> = (0..w * h)
                .flat_map(|i| [k * 100, (i % 256) as u8, 40])
                .collect();
            v.push(&frame).unwrap();
        }
        assert!(matches!(
            v.push(&[0; 5]),
            Err(VideoError::FrameSize { got: 5, .. })
        ));
        let bytes = v.finish().unwrap();
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::Indexed);
        let mut d = opts.read_info(&bytes[..]).unwrap();
        let mut frames = 0;
        while let Some(f) = d.read_next_frame().unwrap() {
            assert_eq!((f.width as usize, f.height as usize), (w, h));
            assert_eq!(f.delay, 10);
            frames += 1;
        }
        assert_eq!(frames, 3);
    }

    #[test]
    fn kinds_follow_the_extension() {
        assert_eq!(VideoKind::of(Path::new("a/b.MP4")), Some(VideoKind::Mp4));
        assert_eq!(VideoKind::of(Path::new("b.gif")), Some(VideoKind::Gif));
        assert_eq!(VideoKind::of(Path::new("b.webp")), Some(VideoKind::Webp));
        assert_eq!(VideoKind::of(Path::new("b.avi")), None);
        assert_eq!(VideoKind::of(Path::new("b")), None);
    }
}
