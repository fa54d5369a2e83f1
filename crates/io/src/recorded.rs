//! A recorded or live input opened from what a user names: a frame-sequence directory (with or without
//! `frames.csv`) or a video, stream or camera read through ffmpeg, with its calibration and its belt
//! speed. `flowtwin run` and the plant service open their inputs through [`RecordedInput::open`], so the
//! two read a directory or a stream the same way.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::{Calibration, CalibrationError};

use crate::frames::{self, FramesError};
use crate::speed::{self, SpeedError, SpeedModel};
use crate::video::{VideoError, VideoOptions, VideoStream};
use crate::{FrameSource, StreamSource};

/// Frames probed for the sequence's size and layout before giving up.
const PROBE_TRIES: usize = 10;

/// What the frames are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Recording {
    /// A frame-sequence directory: images and `frames.csv`, or images alone with a rate and a speed.
    Frames(PathBuf),
    /// A video file, stream URL or camera device, read through ffmpeg.
    Video(String),
}

/// A recorded or live input and how to read it.
#[derive(Debug, Clone)]
pub struct RecordedInput {
    pub recording: Recording,
    /// The calibration file; a frame sequence defaults to its own `calibration.toml`.
    pub calibration: Option<PathBuf>,
    /// Frames per second of a video (frame k at k / fps) or of images without `frames.csv`.
    pub fps: Option<f64>,
    /// A constant belt speed (m/s), over the speeds of `frames.csv`.
    pub speed_m_s: Option<f64>,
    /// A belt speed log (`timestamp_s,belt_speed_m_s`), over the speeds of `frames.csv`.
    pub speed_csv: Option<PathBuf>,
    /// A video's frame size (default: ffprobe's).
    pub video_size: Option<(u32, u32)>,
    /// ffmpeg's input format (`-f`) for a video, e.g. `v4l2`.
    pub video_format: Option<String>,
    /// The ffmpeg program (ffprobe is looked for beside it).
    pub ffmpeg: PathBuf,
    /// Let `frames.csv` name images outside its directory.
    pub allow_outside_paths: bool,
}

/// An opened input.
pub struct OpenedInput {
    pub source: Arc<dyn FrameSource>,
    pub calibration: Calibration,
    /// A short name for output files: the directory's or the video file's name, else `video`.
    pub name: String,
    /// Remarks found while opening (the index's dropped rows, the stream's rate).
    pub warnings: Vec<String>,
    /// The files the input reads (calibration, speed log, a video file), which no output may overwrite.
    pub files: Vec<PathBuf>,
    /// The frame-sequence directory, which no output may be written into.
    pub dir: Option<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("--video {video}: a calibration is needed: give --calib FILE (calibration.toml)")]
    NoCalibrationGiven { video: String },
    #[error("{}: no calibration (give --calib FILE or put calibration.toml there)", path.display())]
    NoCalibrationFile { path: PathBuf },
    #[error("--video {video}: the belt speed is needed: give --speed M/S or --speed-csv FILE")]
    NoSpeed { video: String },
    #[error("{calibration}: the ROI {roi} lies outside the {width}x{height} frames of {input}")]
    RoiOutside {
        calibration: String,
        roi: Roi,
        width: u32,
        height: u32,
        input: String,
    },
    #[error("{}: frames.csv lists no frame", dir.display())]
    NoFrames { dir: PathBuf },
    #[error(
        "{reason} (a directory of images without frames.csv needs --fps and --speed or --speed-csv)"
    )]
    NoIndex { reason: String },
    #[error(transparent)]
    Frames(#[from] FramesError),
    #[error(transparent)]
    Speed(#[from] SpeedError),
    #[error(transparent)]
    Video(#[from] VideoError),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

impl RecordedInput {
    /// A frame sequence or a video with every other setting at its default.
    pub fn new(recording: Recording) -> RecordedInput {
        RecordedInput {
            recording,
            calibration: None,
            fps: None,
            speed_m_s: None,
            speed_csv: None,
            video_size: None,
            video_format: None,
            ffmpeg: PathBuf::from("ffmpeg"),
            allow_outside_paths: false,
        }
    }

    /// Opens the input: reads its index or starts its decoder, loads the calibration and checks that
    /// the calibration's ROI fits the frames.
    pub fn open(&self) -> Result<OpenedInput, OpenError> {
        match &self.recording {
            Recording::Frames(dir) => self.open_dir(dir),
            Recording::Video(url) => self.open_video(url),
        }
    }

    /// The belt speed given besides the input, if any, with the speed log's remarks.
    fn speed_model(&self) -> Result<Option<(SpeedModel, Vec<String>)>, SpeedError> {
        if let Some(path) = &self.speed_csv {
            let (log, warnings) = speed::read_speed_csv(path)?;
            return Ok(Some((SpeedModel::Log(log), warnings)));
        }
        match self.speed_m_s {
            Some(v) => Ok(Some((SpeedModel::constant(v)?, Vec::new()))),
            None => Ok(None),
        }
    }

    /// The calibration: the one given, else `DIR/calibration.toml`.
    fn load_calibration(&self, dir: Option<&Path>) -> Result<Calibration, OpenError> {
        let path = match (&self.calibration, dir) {
            (Some(p), _) => p.clone(),
            (None, Some(d)) => d.join("calibration.toml"),
            (None, None) => {
                return Err(OpenError::NoCalibrationGiven {
                    video: self.describe(),
                });
            }
        };
        if self.calibration.is_none() && !path.exists() {
            return Err(OpenError::NoCalibrationFile { path });
        }
        Ok(Calibration::load(&path)?)
    }

    fn calibration_name(&self, dir: Option<&Path>) -> String {
        match (&self.calibration, dir) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(d)) => d.join("calibration.toml").display().to_string(),
            (None, None) => "the calibration".into(),
        }
    }

    /// The input as the user named it.
    pub fn describe(&self) -> String {
        match &self.recording {
            Recording::Frames(dir) => dir.display().to_string(),
            Recording::Video(url) => url.clone(),
        }
    }

    fn read_files(&self) -> Vec<PathBuf> {
        self.calibration
            .iter()
            .chain(&self.speed_csv)
            .cloned()
            .collect()
    }

    fn open_video(&self, url: &str) -> Result<OpenedInput, OpenError> {
        let Some((speed, mut warnings)) = self.speed_model()? else {
            return Err(OpenError::NoSpeed { video: url.into() });
        };
        let calibration = self.load_calibration(None)?;
        let mut opts = VideoOptions::new(url);
        opts.size = self.video_size;
        opts.fps = self.fps;
        opts.format = self.video_format.clone();
        opts.ffmpeg = self.ffmpeg.clone();
        let stream = VideoStream::open(&opts, speed)?;
        let (width, height) = stream.size();
        if !calibration.roi.fits(width, height) {
            return Err(OpenError::RoiOutside {
                calibration: self.calibration_name(None),
                roi: calibration.roi,
                width,
                height,
                input: url.into(),
            });
        }
        let fps = stream.fps();
        // A file's stem; a URL, device or filter graph is just "video".
        let name = Some(Path::new(url))
            .filter(|p| p.is_file())
            .and_then(Path::file_stem)
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "video".into());
        if self.fps.is_none() {
            warnings.push(format!(
                "{url}: {width}x{height} at {fps:.3} frames/s (the stream's rate; frames are timed by their timestamps, give --fps to place frame k at k / fps instead)"
            ))
        }
        let mut files = self.read_files();
        if Path::new(url).is_file() {
            files.push(PathBuf::from(url));
        }
        Ok(OpenedInput {
            source: Arc::new(StreamSource::new(Box::new(stream), Some(fps))),
            calibration,
            name,
            warnings,
            files,
            dir: None,
        })
    }

    /// The directory's frame list: its `frames.csv` (with the given speeds over its own), else its
    /// images at the given rate and speed.
    fn frame_list(&self, dir: &Path) -> Result<(frames::FrameList, Vec<String>), OpenError> {
        let speed = self.speed_model()?;
        let mut warnings = Vec::new();
        if !dir.join(frames::FRAMES_CSV).is_file() {
            return match (self.fps, speed) {
                (Some(fps), Some((model, w))) => {
                    warnings.extend(w);
                    Ok((frames::frame_list_from_images(dir, fps, &model)?, warnings))
                }
                _ => {
                    // The sequence's own error (no frames.csv), with what else would work.
                    let reason = frames::read_frame_list(dir)
                        .err()
                        .map_or_else(|| "no frames.csv".to_string(), |e| e.to_string());
                    Err(OpenError::NoIndex { reason })
                }
            };
        }
        let opts = frames::ListOptions {
            allow_outside_paths: self.allow_outside_paths,
        };
        let mut list = frames::read_frame_list_with(dir, opts)?;
        if self.fps.is_some() {
            warnings.push(format!(
                "--fps is not used: {} gives the timestamps",
                dir.join(frames::FRAMES_CSV).display()
            ));
        }
        if let Some((model, w)) = speed {
            warnings.extend(w);
            frames::apply_speed(&mut list, &model);
        }
        Ok((list, warnings))
    }

    fn open_dir(&self, dir: &Path) -> Result<OpenedInput, OpenError> {
        let (mut list, mut warnings) = self.frame_list(dir)?;
        warnings.splice(0..0, list.warnings.drain(..));
        if list.records.is_empty() {
            return Err(OpenError::NoFrames { dir: dir.into() });
        }
        let calibration = self.load_calibration(Some(dir))?;
        warnings.extend(frames::probe_reference(&mut list, PROBE_TRIES));
        if let Some(shape) = &list.reference
            && !calibration.roi.fits(shape.width, shape.height)
        {
            return Err(OpenError::RoiOutside {
                calibration: self.calibration_name(Some(dir)),
                roi: calibration.roi,
                width: shape.width,
                height: shape.height,
                input: dir.display().to_string(),
            });
        }
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frames".into());
        Ok(OpenedInput {
            source: Arc::new(list),
            calibration,
            name,
            warnings,
            files: self.read_files(),
            dir: Some(dir.to_owned()),
        })
    }
}
