//! Where the frames come from: a simulated preset (the default), a frame-sequence directory or a
//! video; resolved into a [`FrameSource`] with its calibration.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;

use super::values;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_io::FrameSource;
use flowtwin_io::recorded::{RecordedInput, Recording};
use flowtwin_sim::Simulator;

/// Where the frames come from: a simulated preset (the default), a frame-sequence directory or a video.
#[derive(Debug, Clone, clap::Args)]
#[command(next_help_heading = "Input")]
pub struct InputArgs {
    /// Simulated scene: low-speed (the default), high-speed, empty-belt, harsh, realistic (6 m/s through
    /// a real sensor), realistic-slow (1.2 m/s).
    ///
    /// Used when no recorded input (--frames DIR, --video) is given; assets/presets/NAME.toml.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// A simulated scene from a file in the presets' format instead of a preset (e.g. a preset
    /// with `material.repeat_mm` set, so that a long run never runs out of material).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["preset", "video"])]
    pub scene: Option<PathBuf>,
    /// A frame-sequence directory (images + frames.csv), or a number of frames.
    ///
    /// With a preset or a video, N limits the frames processed.
    #[arg(long, value_name = "DIR|N")]
    pub frames: Option<String>,
    /// Random seed of the simulated scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Calibration file (calibration.toml; needed for --video).
    ///
    /// Default: DIR/calibration.toml for a frame sequence, the simulator's own for presets.
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// A video file, stream URL or camera, read through ffmpeg (e.g. belt.mkv, rtsp://…, /dev/video0).
    #[arg(long, value_name = "PATH_OR_URL", conflicts_with = "preset")]
    pub video: Option<String>,
    /// Frames per second of a video or of images without frames.csv.
    ///
    /// Given, frame k of a video is at k / fps (its timestamps are ignored); not given, a video's frames
    /// are timed by their presentation timestamps.
    #[arg(long, allow_negative_numbers = true, value_parser = values::fps)]
    pub fps: Option<f64>,
    /// Constant belt speed (m/s) for a video or images without frames.csv.
    ///
    /// Overrides the speeds of frames.csv.
    #[arg(long, value_name = "M/S", allow_negative_numbers = true, conflicts_with = "speed_csv", value_parser = values::belt_speed)]
    pub speed: Option<f64>,
    /// Belt speed log: CSV `timestamp_s,belt_speed_m_s`, interpolated to the frame times.
    ///
    /// Overrides the speeds of frames.csv; outside the log the end samples' speeds hold, with a warning.
    #[arg(long, value_name = "FILE")]
    pub speed_csv: Option<PathBuf>,
    /// Frame size of the video as WIDTHxHEIGHT (default: from ffprobe; other sizes are scaled to it).
    #[arg(long, value_name = "WxH", value_parser = values::frame_size, hide_short_help = true)]
    pub video_size: Option<(u32, u32)>,
    /// ffmpeg's input format for --video (`-f`), e.g. v4l2 for /dev/video0.
    #[arg(long, value_name = "FMT", hide_short_help = true)]
    pub video_format: Option<String>,
    /// The ffmpeg program for --video (ffprobe is looked for beside it).
    #[arg(
        long,
        value_name = "PATH",
        default_value = "ffmpeg",
        hide_short_help = true
    )]
    pub ffmpeg: PathBuf,
    /// Let frames.csv name images outside its directory (absolute paths, `..`); off, such rows are
    /// skipped so that a sequence from elsewhere cannot make the run read any file.
    #[arg(long, hide_short_help = true)]
    pub allow_outside_paths: bool,
}

/// A resolved input.
pub struct Input {
    pub source: Arc<dyn FrameSource>,
    pub calibration: Calibration,
    /// A short name for output files (the preset or the directory's name).
    pub name: String,
    /// The simulator, for ground truth and its known empty belt.
    pub simulator: Option<Arc<Simulator>>,
    /// Warnings found while reading the input's index.
    pub warnings: Vec<String>,
    /// The most frames to process (`--frames N` with a video).
    pub limit: Option<usize>,
    /// The files the run reads (calibration, speed log, a video file), which no output may overwrite.
    pub files: Vec<PathBuf>,
    /// The frame-sequence directory, which no output may be written into.
    pub dir: Option<PathBuf>,
}

impl InputArgs {
    /// What the input is, for the recording's properties (`sim:high-speed seed 1`, a directory, a URL).
    pub fn describe(&self) -> String {
        if let Some(v) = &self.video {
            return v.clone();
        }
        match &self.frames {
            Some(f) if f.parse::<usize>().is_err() => f.clone(),
            _ => {
                let scene = match &self.scene {
                    Some(file) => file.display().to_string(),
                    None => self.preset.clone().unwrap_or_else(|| "low-speed".into()),
                };
                format!("sim:{scene} seed {}", self.seed)
            }
        }
    }

    /// The recorded input these options name (with `--video`, a video; else `--frames DIR`).
    pub fn recorded(&self, recording: Recording) -> RecordedInput {
        RecordedInput {
            recording,
            calibration: self.calib.clone(),
            fps: self.fps,
            speed_m_s: self.speed,
            speed_csv: self.speed_csv.clone(),
            video_size: self.video_size,
            video_format: self.video_format.clone(),
            ffmpeg: self.ffmpeg.clone(),
            allow_outside_paths: self.allow_outside_paths,
        }
    }

    fn resolve_recorded(
        &self,
        recording: Recording,
        limit: Option<usize>,
    ) -> anyhow::Result<Input> {
        let opened = self.recorded(recording).open()?;
        Ok(Input {
            source: opened.source,
            calibration: opened.calibration,
            name: opened.name,
            simulator: None,
            warnings: opened.warnings,
            limit,
            files: opened.files,
            dir: opened.dir,
        })
    }

    fn resolve_video(&self, url: &str) -> anyhow::Result<Input> {
        anyhow::ensure!(
            self.frames
                .as_deref()
                .is_none_or(|f| f.parse::<usize>().is_ok()),
            "--video and --frames DIR: give one input (with --video, --frames N limits the frames)"
        );
        let limit = match self.frames.as_deref().map(str::parse::<usize>) {
            Some(Ok(0)) => anyhow::bail!("--frames 0: at least one frame is needed"),
            Some(Ok(n)) => Some(n),
            _ => None,
        };
        self.resolve_recorded(Recording::Video(url.to_owned()), limit)
    }

    pub fn resolve(&self) -> anyhow::Result<Input> {
        if let Some(url) = &self.video {
            return self.resolve_video(url);
        }
        let dir = self.frames.as_deref().filter(|f| {
            (self.preset.is_none() && self.scene.is_none()) || f.parse::<usize>().is_err()
        });
        if let Some(dir) = dir.filter(|d| d.parse::<usize>().is_err() || Path::new(d).is_dir()) {
            return self.resolve_recorded(Recording::Frames(PathBuf::from(dir)), None);
        }
        for (given, flag) in [
            (self.fps.is_some(), "--fps"),
            (self.speed.is_some(), "--speed"),
            (self.speed_csv.is_some(), "--speed-csv"),
            (self.video_size.is_some(), "--video-size"),
            (self.video_format.is_some(), "--video-format"),
        ] {
            anyhow::ensure!(
                !given,
                "{flag} is for recorded input (--frames DIR or --video), not for a simulated scene"
            );
        }
        let (preset, mut config) = match &self.scene {
            Some(path) => {
                let config = super::simulate::read_scene(path)?;
                let name = path
                    .file_stem()
                    .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
                (name, config)
            }
            None => {
                let preset = self
                    .preset
                    .clone()
                    .unwrap_or_else(|| flowtwin_sim::DEFAULT_PRESET.to_string());
                let config = flowtwin_sim::SceneConfig::preset(&preset)?;
                (preset, config)
            }
        };
        if let Some(n) = &self.frames {
            let n: usize = n
                .parse()
                .with_context(|| format!("--frames {n}: not a directory nor a frame count"))?;
            anyhow::ensure!(n > 0, "--frames 0: at least one frame is needed");
            config.frames = n;
        }
        let simulator = Arc::new(Simulator::new(&config, self.seed)?);
        let calibration = match &self.calib {
            Some(p) => Calibration::load(p)?,
            None => simulator.calibration().clone(),
        };
        Ok(Input {
            source: simulator.clone(),
            calibration,
            name: preset,
            simulator: Some(simulator),
            warnings: Vec::new(),
            limit: None,
            files: self.calib.iter().cloned().collect(),
            dir: None,
        })
    }
}

impl Input {
    /// The empty belt the simulator built its scene on (every 5 mm across it).
    pub fn simulated_belt(&self) -> Option<BeltProfile> {
        let sim = self.simulator.as_ref()?;
        let h = sim.belt_half_extent_mm();
        let n = (2.0 * h / 5.0).ceil() as usize;
        let points = (0..=n)
            .map(|i| -h + 2.0 * h * i as f64 / n as f64)
            .map(|x| PlanePoint::new(x, sim.belt_y(x)))
            .collect();
        BeltProfile::new(points).ok()
    }
}
