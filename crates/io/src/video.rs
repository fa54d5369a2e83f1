//! Video files, network streams and cameras through the `ffmpeg` program (Debian package `ffmpeg`):
//! `ffmpeg` decodes the input and pipes raw 8-bit gray frames (`-f rawvideo -pix_fmt gray`) to us; the
//! frame size comes from `ffprobe` or is given. Frame `k`'s time is its presentation timestamp, which
//! ffmpeg's `showinfo` filter reports on stderr (so dropped frames and variable-rate video show as gaps),
//! relative to the first frame's; a frame whose timestamp does not come is placed one interval (of the
//! stream's rate from `ffprobe`) per frame after the last timed one. A given `--fps` puts frame `k` at
//! `k / fps` instead. Its belt speed comes from a [`SpeedModel`].

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::speed::{CoverageWarner, SpeedModel};
use crate::{FrameStream, StreamFrame};
use flowtwin_core::frame::Frame;

/// The largest frame accepted (pixels): a guard against a nonsense size.
const MAX_PIXELS: u64 = 1 << 28;
/// Decoder messages forwarded as warnings before the rest are only counted.
const MAX_DECODER_MESSAGES: usize = 20;
/// How long a frame read from ffmpeg waits for its timestamp line on stderr.
const PTS_WAIT: Duration = Duration::from_millis(500);

/// What ffmpeg's stderr thread has gathered: the frames' timestamps not yet taken (by frame number
/// from `pts_base` on; `None` for a frame without one) and the messages of level warning and above.
#[derive(Debug, Default)]
struct Decoded {
    first_pts_s: Option<f64>,
    pts_base: usize,
    pts_s: std::collections::VecDeque<Option<f64>>,
    messages: Vec<String>,
    done: bool,
}

impl Decoded {
    fn record(&mut self, n: usize, t: Option<f64>) {
        if n == 0 {
            self.first_pts_s = t;
        }
        if n < self.pts_base {
            return;
        }
        let i = n - self.pts_base;
        if self.pts_s.len() <= i {
            self.pts_s.resize(i + 1, None);
        }
        self.pts_s[i] = t;
    }

    fn has(&self, k: usize) -> bool {
        k < self.pts_base + self.pts_s.len()
    }

    /// Frame `k`'s timestamp, forgetting every earlier one.
    fn take(&mut self, k: usize) -> Option<f64> {
        while self.pts_base < k && !self.pts_s.is_empty() {
            self.pts_s.pop_front();
            self.pts_base += 1;
        }
        if self.pts_base == k {
            self.pts_base += 1;
            self.pts_s.pop_front().flatten()
        } else {
            None
        }
    }
}

/// One line of `ffmpeg -loglevel level+info` stderr.
#[derive(Debug, Clone, PartialEq)]
enum StderrLine {
    /// `showinfo`'s line for frame `n`: its presentation time, s (`None`: `NOPTS`).
    Pts(usize, Option<f64>),
    /// A warning or error, its level tag removed.
    Message(String),
    /// Information (stream banners, filter set-up): not shown.
    Info,
}

/// The value after `key` up to the next blank (showinfo pads numbers with blanks after the colon).
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let rest = line.split(key).nth(1)?.trim_start();
    rest.split_whitespace().next()
}

fn parse_stderr_line(line: &str) -> StderrLine {
    let line = line.trim();
    // An optional `[context @ 0x…] ` prefix, then the level tag.
    let (context, rest) = match line.strip_prefix('[').and_then(|r| r.split_once("] ")) {
        Some((ctx, rest)) if ctx.contains(" @ ") => (Some(ctx), rest),
        _ => (None, line),
    };
    let (level, text) = match rest.strip_prefix('[').and_then(|r| r.split_once("] ")) {
        Some((level, text)) => (Some(level), text),
        None => (None, rest),
    };
    let showinfo = context.is_some_and(|c| c.starts_with("Parsed_showinfo"));
    if showinfo
        && level == Some("info")
        && text.starts_with("n:")
        && let Some(n) = field(text, "n:").and_then(|n| n.parse::<usize>().ok())
    {
        let t = field(text, "pts_time:")
            .and_then(|t| t.parse::<f64>().ok())
            .filter(|t| t.is_finite());
        return StderrLine::Pts(n, t);
    }
    match level {
        Some("warning" | "error" | "fatal" | "panic") => {
            let text = match context {
                Some(c) => format!("[{c}] {text}"),
                None => text.to_owned(),
            };
            StderrLine::Message(text.trim().to_owned())
        }
        Some(_) => StderrLine::Info,
        // Untagged lines ("Last message repeated N times") carry nothing of their own.
        None => StderrLine::Info,
    }
}

/// A presentation time within a quarter interval of the frame grid `n / fps` is that grid time: containers
/// round timestamps (Matroska to the millisecond, 1 ms is 6 mm of belt at 6 m/s), and a constant-rate
/// video then keeps exact `k / fps` times while a lost frame still shows as a whole interval missing.
/// Times off the grid (variable-rate video) stay as they are.
fn on_grid(t_s: f64, fps: f64) -> f64 {
    let n = (t_s * fps).round();
    if (t_s - n / fps).abs() <= 0.25 / fps {
        n / fps
    } else {
        t_s
    }
}

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error(
        "cannot run `{program}`: {source} (install it: apt-get install -y ffmpeg, or give --ffmpeg PATH)"
    )]
    Spawn {
        program: String,
        source: std::io::Error,
    },
    #[error("{input}: ffprobe cannot read it: {reason}")]
    Probe { input: String, reason: String },
    #[error("{input}: ffmpeg gave no frame{detail}")]
    NoFrames { input: String, detail: String },
    #[error("--video-size {0}: expected WIDTHxHEIGHT, e.g. 1280x720")]
    BadSize(String),
    #[error("--fps {0}: must be a positive number of frames per second")]
    BadFps(f64),
    #[error("{input}: {reason}")]
    Invalid { input: String, reason: String },
}

/// How to open a video.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct VideoOptions {
    /// A file path or a URL ffmpeg understands (`rtsp://…`, `/dev/video0` with `format = v4l2`).
    pub input: String,
    /// Frame size; `None`: ask ffprobe.
    pub size: Option<(u32, u32)>,
    /// Frames per second for the frame times; `None`: the stream's rate from ffprobe.
    pub fps: Option<f64>,
    /// ffmpeg's input format (`-f`), for devices.
    pub format: Option<String>,
    /// The ffmpeg program (ffprobe is looked for beside it).
    pub ffmpeg: PathBuf,
}

impl VideoOptions {
    pub fn new(input: impl Into<String>) -> VideoOptions {
        VideoOptions {
            input: input.into(),
            size: None,
            fps: None,
            format: None,
            ffmpeg: PathBuf::from("ffmpeg"),
        }
    }

    fn ffprobe(&self) -> PathBuf {
        let name = self
            .ffmpeg
            .file_name()
            .map(|n| n.to_string_lossy().replacen("ffmpeg", "ffprobe", 1))
            .unwrap_or_else(|| "ffprobe".into());
        self.ffmpeg.with_file_name(name)
    }
}

/// `WIDTHxHEIGHT`.
pub fn parse_size(s: &str) -> Result<(u32, u32), VideoError> {
    let bad = || VideoError::BadSize(s.to_owned());
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(bad());
    }
    Ok((w, h))
}

/// What ffprobe says about the first video stream.
#[derive(Debug, Clone, Copy, PartialEq)]
struct VideoInfo {
    pub width: u32,
    pub height: u32,
    /// Frames per second, when the stream states it.
    pub fps: Option<f64>,
}

/// A rate as ffprobe prints it: `60/1`, `30000/1001`, `0/0` (unknown).
fn parse_rate(s: &str) -> Option<f64> {
    let (n, d) = s.trim().split_once('/').unwrap_or((s.trim(), "1"));
    let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
    let r = n / d;
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Asks ffprobe for the size and frame rate of the input's first video stream.
fn probe(opts: &VideoOptions) -> Result<VideoInfo, VideoError> {
    let program = opts.ffprobe();
    let mut cmd = Command::new(&program);
    cmd.args(["-v", "error", "-select_streams", "v:0"]);
    cmd.args([
        "-show_entries",
        "stream=width,height,r_frame_rate,avg_frame_rate",
        "-of",
        "default=noprint_wrappers=1",
    ]);
    if let Some(f) = &opts.format {
        cmd.args(["-f", f]);
    }
    cmd.arg(&opts.input).stdin(Stdio::null());
    let out = cmd.output().map_err(|source| VideoError::Spawn {
        program: program.display().to_string(),
        source,
    })?;
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    let probe_err = |reason: String| VideoError::Probe {
        input: opts.input.clone(),
        reason,
    };
    if !out.status.success() {
        return Err(probe_err(first_line(&err, "ffprobe failed")));
    }
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name)?.strip_prefix('='))
            .map(str::trim)
    };
    let (Some(w), Some(h)) = (
        field("width").and_then(|v| v.parse::<u32>().ok()),
        field("height").and_then(|v| v.parse::<u32>().ok()),
    ) else {
        return Err(probe_err(format!(
            "no video stream with a size{}",
            if err.trim().is_empty() {
                String::new()
            } else {
                format!(" ({})", first_line(&err, ""))
            }
        )));
    };
    let fps = field("avg_frame_rate")
        .and_then(parse_rate)
        .or_else(|| field("r_frame_rate").and_then(parse_rate));
    Ok(VideoInfo {
        width: w,
        height: h,
        fps,
    })
}

fn first_line(text: &str, default: &str) -> String {
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or(default)
        .to_owned()
}

/// The video as a [`FrameStream`]: an `ffmpeg` child process, its stdout read frame by frame.
pub(crate) struct VideoStream {
    input: String,
    width: u32,
    height: u32,
    fps: f64,
    speed: SpeedModel,
    coverage: CoverageWarner,
    child: Option<Child>,
    stdout: Option<ChildStdout>,
    /// ffmpeg's stderr, parsed by a thread.
    decoded: Arc<(Mutex<Decoded>, Condvar)>,
    messages_seen: usize,
    /// A frame came without its timestamp (warned once).
    pts_missing: bool,
    /// Frames are timed by their presentation timestamps (no `--fps` given), else at `k / fps`.
    use_pts: bool,
    /// The last frame's number and time.
    last_timed: Option<(usize, f64)>,
    stderr_thread: Option<JoinHandle<()>>,
    /// The first frame, read by `open` to check that the input works.
    first: Option<StreamFrame>,
    next_index: usize,
    ended: bool,
}

impl std::fmt::Debug for VideoStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoStream")
            .field("input", &self.input)
            .field("size", &(self.width, self.height))
            .field("fps", &self.fps)
            .finish_non_exhaustive()
    }
}

/// The input's frame size and rate: as given, or probed where not; a given rate must be positive, the
/// size usable, and some rate known.
fn stream_info(opts: &VideoOptions) -> Result<(VideoInfo, f64), VideoError> {
    if let Some(f) = opts.fps
        && !(f.is_finite() && f > 0.0)
    {
        return Err(VideoError::BadFps(f));
    }
    let info = match (opts.size, opts.fps) {
        (Some((w, h)), Some(fps)) => VideoInfo {
            width: w,
            height: h,
            fps: Some(fps),
        },
        _ => {
            let p = probe(opts)?;
            VideoInfo {
                width: opts.size.map_or(p.width, |s| s.0),
                height: opts.size.map_or(p.height, |s| s.1),
                fps: opts.fps.or(p.fps),
            }
        }
    };
    let Some(fps) = info.fps else {
        return Err(VideoError::Invalid {
            input: opts.input.clone(),
            reason: "the stream states no frame rate: give --fps".into(),
        });
    };
    if info.width == 0
        || info.height == 0
        || u64::from(info.width) * u64::from(info.height) > MAX_PIXELS
    {
        return Err(VideoError::Invalid {
            input: opts.input.clone(),
            reason: format!("unusable frame size {}x{}", info.width, info.height),
        });
    }
    Ok((info, fps))
}

/// ffmpeg decoding the input's first video stream to raw gray frames of `info`'s size on its stdout;
/// without a given rate, `showinfo` puts every frame's timestamp on its stderr.
fn ffmpeg_command(opts: &VideoOptions, info: &VideoInfo) -> Command {
    let mut cmd = Command::new(&opts.ffmpeg);
    cmd.args([
        "-hide_banner",
        "-nostdin",
        "-nostats",
        "-loglevel",
        "level+info",
    ]);
    if let Some(f) = &opts.format {
        cmd.args(["-f", f]);
    }
    cmd.arg("-i").arg(&opts.input);
    cmd.args(["-map", "0:v:0", "-fps_mode", "passthrough"]);
    let timing = if opts.fps.is_none() { ",showinfo" } else { "" };
    cmd.args([
        "-vf",
        &format!("scale={}:{}{timing}", info.width, info.height),
    ]);
    cmd.args(["-f", "rawvideo", "-pix_fmt", "gray", "-"]);
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// A thread reading ffmpeg's stderr into `decoded`: the frames' timestamps and its messages, `done`
/// at the end; every change is signalled on the condition variable.
fn spawn_stderr_reader(
    err: std::process::ChildStderr,
    decoded: Arc<(Mutex<Decoded>, Condvar)>,
) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let (lock, ready) = &*decoded;
        for line in BufReader::new(err).lines() {
            let Ok(line) = line else { break };
            let parsed = parse_stderr_line(&line);
            if let Ok(mut d) = lock.lock() {
                match parsed {
                    StderrLine::Pts(n, t) => d.record(n, t),
                    StderrLine::Message(m) => d.messages.push(m),
                    StderrLine::Info => continue,
                }
                ready.notify_all();
            }
        }
        if let Ok(mut d) = lock.lock() {
            d.done = true;
        }
        ready.notify_all();
    })
}

impl VideoStream {
    /// Starts ffmpeg (probing the size and rate first when they are not given) and reads the first
    /// frame: an input ffmpeg cannot read is an error here, not a stream of warnings.
    pub fn open(opts: &VideoOptions, speed: SpeedModel) -> Result<VideoStream, VideoError> {
        let (info, fps) = stream_info(opts)?;
        let mut child =
            ffmpeg_command(opts, &info)
                .spawn()
                .map_err(|source| VideoError::Spawn {
                    program: opts.ffmpeg.display().to_string(),
                    source,
                })?;
        let stdout = child.stdout.take();
        let decoded = Arc::new((Mutex::new(Decoded::default()), Condvar::new()));
        let stderr_thread = child
            .stderr
            .take()
            .map(|err| spawn_stderr_reader(err, decoded.clone()));
        let mut stream = VideoStream {
            input: opts.input.clone(),
            width: info.width,
            height: info.height,
            fps,
            speed,
            coverage: CoverageWarner::default(),
            child: Some(child),
            stdout,
            decoded,
            messages_seen: 0,
            pts_missing: false,
            use_pts: opts.fps.is_none(),
            last_timed: None,
            stderr_thread,
            first: None,
            next_index: 0,
            ended: false,
        };
        match stream.read_next() {
            Some(f) if f.frame.is_ok() => {
                stream.first = Some(f);
                Ok(stream)
            }
            other => {
                let mut detail = other
                    .and_then(|f| f.frame.err())
                    .map(|e| format!(": {e}"))
                    .unwrap_or_default();
                let notes = stream.close();
                if let Some(n) = notes.first() {
                    detail.push_str(&format!(" ({n})"));
                }
                Err(VideoError::NoFrames {
                    input: opts.input.clone(),
                    detail,
                })
            }
        }
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// ffmpeg's messages since the last call, as warnings on frame `k`.
    fn decoder_messages(&mut self, k: usize) -> Vec<String> {
        let Ok(d) = self.decoded.0.lock() else {
            return Vec::new();
        };
        let m = &d.messages;
        let mut out = Vec::new();
        while self.messages_seen < m.len() {
            let i = self.messages_seen;
            self.messages_seen += 1;
            if i < MAX_DECODER_MESSAGES {
                out.push(format!("frame {k}: {}: ffmpeg: {}", self.input, m[i]));
            } else if i == MAX_DECODER_MESSAGES {
                out.push(format!(
                    "frame {k}: {}: further ffmpeg messages are not shown",
                    self.input
                ));
            }
        }
        out
    }

    fn read_next(&mut self) -> Option<StreamFrame> {
        if self.ended {
            return None;
        }
        let stdout = self.stdout.as_mut()?;
        let k = self.next_index;
        let len = self.width as usize * self.height as usize;
        let mut buf = vec![0u8; len];
        let mut got = 0usize;
        while got < len {
            match stdout.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.ended = true;
                    return Some(self.frame_at(
                        k,
                        Err(format!(
                            "frame {k}: {}: cannot read from ffmpeg: {e}",
                            self.input
                        )),
                    ));
                }
            }
        }
        if got == 0 {
            self.ended = true;
            return None;
        }
        self.next_index += 1;
        if got < len {
            self.ended = true;
            return Some(self.frame_at(
                k,
                Err(format!(
                    "frame {k}: {}: the stream ended inside the frame ({got} of {len} bytes)",
                    self.input
                )),
            ));
        }
        let frame = ::image::GrayImage::from_raw(self.width, self.height, buf)
            .map(Frame::Gray)
            .ok_or_else(|| format!("frame {k}: {}: bad frame buffer", self.input));
        Some(self.frame_at(k, frame))
    }

    /// Frame `k`'s presentation time relative to frame 0's, once the stderr thread has it, on the
    /// nominal frame grid ([`on_grid`]). After a frame without one, no frame waits for its line.
    fn pts_s(&self, k: usize) -> Option<f64> {
        let (lock, ready) = &*self.decoded;
        let d = lock.lock().ok()?;
        let wait = if self.pts_missing {
            Duration::ZERO
        } else {
            PTS_WAIT
        };
        let (mut d, _) = ready
            .wait_timeout_while(d, wait, |d| !d.has(k) && !d.done)
            .ok()?;
        let t = d.take(k)?;
        Some(on_grid(t - d.first_pts_s?, self.fps))
    }

    fn frame_at(&mut self, k: usize, frame: Result<Frame, String>) -> StreamFrame {
        let mut warnings = Vec::new();
        let pts = if self.use_pts { self.pts_s(k) } else { None };
        let t = match pts {
            Some(t) => t,
            None if !self.use_pts => k as f64 / self.fps,
            None => {
                if !self.pts_missing {
                    self.pts_missing = true;
                    warnings.push(format!(
                        "frame {k}: {}: ffmpeg gave no timestamp for it; such frames are placed 1 / {} s per frame after the last timed one",
                        self.input, self.fps
                    ));
                }
                // After the last frame's time, never before it (lost frames put the stream ahead of k/fps).
                match self.last_timed {
                    Some((k0, t0)) => t0 + (k - k0) as f64 / self.fps,
                    None => k as f64 / self.fps,
                }
            }
        };
        self.last_timed = Some((k, t));
        let (v, note) = self.coverage.check(&self.speed, k, t);
        warnings.extend(self.decoder_messages(k));
        warnings.extend(note);
        StreamFrame {
            frame,
            timestamp_s: t,
            belt_speed_m_s: v,
            warnings,
        }
    }
}

impl FrameStream for VideoStream {
    fn name(&self) -> &str {
        &self.input
    }

    fn next_frame(&mut self) -> Option<StreamFrame> {
        if let Some(f) = self.first.take() {
            return Some(f);
        }
        self.read_next()
    }

    fn close(&mut self) -> Vec<String> {
        let mut notes = Vec::new();
        let early = !self.ended;
        self.stdout = None;
        let status = self.child.take().map(|mut child| {
            if early {
                // Stopped before the end (Ctrl-C, a frame limit): ffmpeg is told to go.
                child.kill().ok();
            }
            child.wait()
        });
        // ffmpeg's last words (they may come after its last frame).
        if let Some(t) = self.stderr_thread.take() {
            t.join().ok();
        }
        if !early {
            let k = self.next_index;
            notes.extend(
                self.decoder_messages(k)
                    .into_iter()
                    .map(|m| m.replacen(&format!("frame {k}: "), "at the end: ", 1)),
            );
        }
        match status {
            Some(Ok(status)) if !status.success() && !early => notes.push(format!(
                "{}: ffmpeg ended with {status} after {} frames",
                self.input, self.next_index
            )),
            Some(Err(e)) => notes.push(format!("{}: cannot wait for ffmpeg: {e}", self.input)),
            _ => {}
        }
        self.ended = true;
        notes
    }
}

impl Drop for VideoStream {
    fn drop(&mut self) {
        if self.child.is_some() {
            self.close();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stderr_lines_give_timestamps_and_warnings() {
        let pts = "[Parsed_showinfo_1 @ 0x555a6f297e80] [info] n:   8 pts:   1100 pts_time:1.1     pos:     2783 fmt:gray";
        assert_eq!(parse_stderr_line(pts), StderrLine::Pts(8, Some(1.1)));
        let nopts =
            "[Parsed_showinfo_1 @ 0x55] [info] n:  12 pts:NOPTS pts_time:NOPTS pos: 1 fmt:gray";
        assert_eq!(parse_stderr_line(nopts), StderrLine::Pts(12, None));
        // A banner naming a file with "[error] " in it is information, not an error.
        assert_eq!(
            parse_stderr_line("[info] Input #0, matroska,webm, from 'a [error] b.mkv':"),
            StderrLine::Info
        );
        assert_eq!(
            parse_stderr_line("    Last message repeated 3 times"),
            StderrLine::Info
        );
        assert_eq!(
            parse_stderr_line("[Parsed_showinfo_1 @ 0x55] [warning] odd frame"),
            StderrLine::Message("[Parsed_showinfo_1 @ 0x55] odd frame".into())
        );
        for info in [
            "[Parsed_showinfo_1 @ 0x55] [info] config in time_base: 1/1000, frame_rate: 10/1",
            "[Parsed_showinfo_1 @ 0x55] [info] color_range:pc color_space:unknown",
            "[info] Input #0, matroska,webm, from 'v.mkv':",
            "",
        ] {
            assert_eq!(parse_stderr_line(info), StderrLine::Info, "{info}");
        }
        assert_eq!(
            parse_stderr_line("[matroska,webm @ 0x55] [error] Read error at pos. 1234"),
            StderrLine::Message("[matroska,webm @ 0x55] Read error at pos. 1234".into())
        );
        assert_eq!(
            parse_stderr_line("[warning] Stream ends early"),
            StderrLine::Message("Stream ends early".into())
        );
    }

    #[test]
    fn timestamps_are_kept_by_frame_number() {
        let mut d = Decoded::default();
        d.record(0, Some(0.5));
        d.record(1, None); // NOPTS keeps its slot
        d.record(2, Some(0.6));
        assert!(d.has(2) && !d.has(3));
        assert_eq!(d.take(0), Some(0.5));
        assert_eq!(d.take(1), None);
        assert_eq!(d.take(2), Some(0.6));
        assert_eq!(d.first_pts_s, Some(0.5));
        // Taken entries are forgotten; a skipped number is dropped on the way.
        d.record(3, Some(0.7));
        d.record(4, Some(0.8));
        assert_eq!(d.take(4), Some(0.8));
        assert!(d.pts_s.is_empty() && d.pts_base == 5);
        d.record(4, Some(9.0)); // too late: ignored
        assert!(d.pts_s.is_empty());
    }

    #[test]
    fn timestamps_snap_to_the_frame_grid_only_when_near_it() {
        // Matroska's millisecond rounding at 60 fps: frame 1 at 0.017 s is 1/60.
        assert_eq!(on_grid(0.017, 60.0), 1.0 / 60.0);
        assert_eq!(on_grid(0.067, 60.0), 4.0 / 60.0);
        // Three frames lost: frame 9 → 13 intervals in, still on the grid.
        assert_eq!(on_grid(0.217, 60.0), 13.0 / 60.0);
        // Half-way between grid times (variable rate): kept.
        assert_eq!(on_grid(0.025, 60.0), 0.025);
        assert_eq!(on_grid(0.0, 60.0), 0.0);
    }

    #[test]
    fn sizes_and_rates_parse() {
        assert_eq!(parse_size("1280x720").unwrap(), (1280, 720));
        assert_eq!(parse_size(" 64X48 ").unwrap(), (64, 48));
        for bad in ["1280", "0x720", "ax7", "1280x", "100000x100000"] {
            assert!(
                matches!(parse_size(bad), Err(VideoError::BadSize(s)) if s == bad),
                "{bad}"
            );
        }
        assert_eq!(parse_rate("60/1"), Some(60.0));
        assert!((parse_rate("30000/1001").unwrap() - 29.97).abs() < 0.01);
        assert_eq!(parse_rate("0/0"), None);
        assert_eq!(parse_rate("25"), Some(25.0));
    }

    #[test]
    fn ffprobe_is_found_beside_ffmpeg() {
        let mut o = VideoOptions::new("x.mkv");
        assert_eq!(o.ffprobe(), PathBuf::from("ffprobe"));
        o.ffmpeg = PathBuf::from("/opt/ff/bin/ffmpeg");
        assert_eq!(o.ffprobe(), PathBuf::from("/opt/ff/bin/ffprobe"));
    }

    #[test]
    fn a_missing_program_is_one_clear_error() {
        let mut o = VideoOptions::new("x.mkv");
        o.ffmpeg = PathBuf::from("/nonexistent/ffmpeg");
        let e = VideoStream::open(&o, SpeedModel::Constant(1.0))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/ffprobe") && e.contains("apt-get"),
            "{e}"
        );
    }
}
