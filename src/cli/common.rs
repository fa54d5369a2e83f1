//! Options shared by the commands that run the image stage (`features`, later `run`, `bench`, `eval`).

use flowtwin::image::stage::{CentreLine, ImageParams, LineChoice, Method};

/// The image-stage options of `../shared/CONTRACT.md` (`--method`, `--threshold`, `--c2`, …).
#[derive(Debug, Clone, clap::Args)]
pub struct ImageArgs {
    /// Binarisation threshold (0–255): a pixel is laser when its gray value is above it.
    #[arg(long, default_value_t = 60, allow_negative_numbers = true, value_parser = parse_threshold)]
    pub threshold: u8,
    /// Algorithm 1, step 2: minimum Manhattan distance (px) between retained points (paper: 2).
    #[arg(long, default_value_t = 2, allow_negative_numbers = true, value_parser = parse_count)]
    pub c2: u32,
    /// Algorithm 1, step 3: collinearity tolerance (px) to the neighbours' line (paper: 0.5).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub c31: f64,
    /// Algorithm 1, step 3: Manhattan distance (px) after which a point is always kept (paper: 30).
    #[arg(long, default_value_t = 30, allow_negative_numbers = true, value_parser = parse_count)]
    pub c32: u32,
    /// `simplify` method: the largest vertical distance (px) of the polyline from the skeleton.
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    pub epsilon: f64,
    /// `subpixel` method: the largest vertical distance (px) of the polyline from the sub-pixel line.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub subpixel_epsilon: f64,
    /// The full-resolution line cross-sections and volume are measured on: skeleton (the paper's pixels),
    /// run (binary stripe midpoints) or gray (stripe centroids, the default); `subpixel` uses its own.
    #[arg(long, value_enum, default_value_t = CentreLine::Gray)]
    pub centre_line: CentreLine,
    /// Skeleton pieces smaller than this (px) lying above the line (dust, specks): removed before
    /// --line-choice topmost, counted for the dusty-frame warning with path (which passes over them); 0
    /// keeps everything, as the paper.
    #[arg(long, default_value_t = 6)]
    pub min_component: usize,
    /// After pruning, judge pieces of the line this many columns long or shorter against the line around
    /// them, and replace or drop those further than --continuity-offset (dust, glints, reflections in a
    /// gap of the line); 0 keeps them, as the paper.
    #[arg(long, default_value_t = 12)]
    pub continuity_piece: usize,
    /// Rows (px) a judged piece may lie from the line around it; also the jump that splits the line into
    /// pieces (see --continuity-piece).
    #[arg(long, default_value_t = 20)]
    pub continuity_offset: u16,
    /// Pieces up to this many columns are judged too, but only when they lie below the line (a reflection
    /// filling a gap of a faint line; see --continuity-piece).
    #[arg(long, default_value_t = 24)]
    pub continuity_sunk_piece: usize,
    /// How the line is chosen among the thinned skeleton's pixels of each column: path (the best path
    /// through all of them: dust above the line and reflections in its gaps are excursions it does not
    /// take) or topmost (the paper: the topmost pixel of each column).
    #[arg(long, value_enum, default_value_t = LineChoice::Path)]
    pub line_choice: LineChoice,
}

/// `--threshold`: a gray level.
fn parse_threshold(s: &str) -> Result<u8, String> {
    match s.trim().parse::<i64>() {
        Ok(v) if (0..=255).contains(&v) => Ok(v as u8),
        Ok(v) => Err(format!("{v} is outside 0–255 (a gray level)")),
        Err(_) => Err(format!("`{s}` is not a whole number from 0 to 255")),
    }
}

/// A whole number of pixels ≥ 0.
fn parse_count(s: &str) -> Result<u32, String> {
    match s.trim().parse::<i64>() {
        Ok(v) if v >= 0 && v <= i64::from(u32::MAX) => Ok(v as u32),
        Ok(v) => Err(format!("{v}: must be a whole number of pixels ≥ 0")),
        Err(_) => Err(format!("`{s}` is not a whole number of pixels")),
    }
}

/// The feature detector and its options, shared by `run`, `bench` and `tare`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// Feature detector: paper (Algorithm 1), paper-adjacent (Algorithm 1, step 2 on adjacent points), harris,
    /// fast, simplify or subpixel (tare with the one `run` uses).
    #[arg(long, value_enum, default_value_t = Method::Paper)]
    pub method: Method,
    #[command(flatten)]
    pub image: ImageArgs,
}

impl DetectorArgs {
    pub fn params(&self) -> anyhow::Result<ImageParams> {
        self.image.params(self.method)
    }
}

impl ImageArgs {
    /// The image-stage parameters for one detector.
    pub fn params(&self, method: Method) -> anyhow::Result<ImageParams> {
        anyhow::ensure!(
            self.c31.is_finite() && self.c31 >= 0.0,
            "--c31 {}: must be a finite number ≥ 0",
            self.c31
        );
        anyhow::ensure!(
            self.epsilon.is_finite() && self.epsilon >= 0.0,
            "--epsilon {}: must be a finite number ≥ 0",
            self.epsilon
        );
        let mut p = ImageParams {
            method,
            ..Default::default()
        };
        p.preprocess.threshold = self.threshold;
        p.centre_line = self.centre_line;
        p.min_component_px = self.min_component;
        p.continuity.max_piece_px = self.continuity_piece;
        p.continuity.max_offset_px = self.continuity_offset;
        p.continuity.max_sunk_piece_px = self.continuity_sunk_piece;
        p.line_choice = self.line_choice;
        p.paper.c2 = self.c2;
        p.paper.c31 = self.c31;
        p.paper.c32 = self.c32;
        p.simplify.epsilon = self.epsilon;
        anyhow::ensure!(
            self.subpixel_epsilon.is_finite() && self.subpixel_epsilon >= 0.0,
            "--subpixel-epsilon {}: must be a finite number ≥ 0",
            self.subpixel_epsilon
        );
        p.subpixel.epsilon = self.subpixel_epsilon;
        Ok(p)
    }
}

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;

use flowtwin::geometry::calibration::Calibration;
use flowtwin::geometry::cloud::PlanePoint;
use flowtwin::geometry::interpolate::InterpolationMethod;
use flowtwin::geometry::measure::BeltProfile;
use flowtwin::geometry::mesh::Triangulator;
use flowtwin::geometry::reconstruct::GeometryParams;
use flowtwin::io::frames;
use flowtwin::io::speed::{self, SpeedModel};
use flowtwin::io::video::{self, VideoOptions, VideoStream};
use flowtwin::pipeline::Source;
use flowtwin::sim::{self, Simulator};

/// Where the frames come from: a simulated preset (the default), a frame-sequence directory or a video.
#[derive(Debug, Clone, clap::Args)]
pub struct InputArgs {
    /// Simulated scene to run on when no directory is given: low-speed, high-speed, empty-belt, harsh.
    #[arg(long)]
    pub preset: Option<String>,
    /// A frame-sequence directory (images + frames.csv), or with a preset or video the number of frames.
    #[arg(long, value_name = "DIR|N")]
    pub frames: Option<String>,
    /// Random seed of the simulated scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Calibration file (default: DIR/calibration.toml; the simulator's own for presets; needed for --video).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// A video file, stream URL or camera read through ffmpeg (raw gray frames), e.g. belt.mkv, rtsp://…
    #[arg(long, value_name = "PATH_OR_URL", conflicts_with = "preset")]
    pub video: Option<String>,
    /// Frames per second of a directory of images without frames.csv, or of a video: given, frame k of a video
    /// is at k / fps (its timestamps are ignored); not given, a video's frames are timed by their timestamps.
    #[arg(long, allow_negative_numbers = true)]
    pub fps: Option<f64>,
    /// Constant belt speed (m/s) for a video or a directory of images without frames.csv (overrides frames.csv).
    #[arg(long, allow_negative_numbers = true, conflicts_with = "speed_csv")]
    pub speed: Option<f64>,
    /// Belt speed log, CSV `timestamp_s,belt_speed_m_s`, interpolated to the frame times (overrides frames.csv).
    #[arg(long, value_name = "FILE")]
    pub speed_csv: Option<PathBuf>,
    /// Frame size of the video as WIDTHxHEIGHT (default: from ffprobe; other sizes are scaled to it).
    #[arg(long, value_name = "WxH")]
    pub video_size: Option<String>,
    /// ffmpeg's input format for --video (`-f`), e.g. v4l2 for /dev/video0.
    #[arg(long, value_name = "FMT")]
    pub video_format: Option<String>,
    /// The ffmpeg program for --video (ffprobe is looked for beside it).
    #[arg(long, value_name = "PATH", default_value = "ffmpeg")]
    pub ffmpeg: PathBuf,
}

/// Frames probed for the sequence's size and layout before giving up.
const PROBE_TRIES: usize = 10;

/// A resolved input.
pub struct Input {
    pub source: Source,
    pub calibration: Calibration,
    /// A short name for output files (the preset or the directory's name).
    pub name: String,
    /// The simulator, for ground truth and its known empty belt.
    pub simulator: Option<Arc<Simulator>>,
    /// Warnings found while reading the input's index.
    pub warnings: Vec<String>,
    /// The most frames to process (`--frames N` with a video).
    pub limit: Option<usize>,
}

impl InputArgs {
    /// The belt speed given on the command line, if any.
    fn speed_model(&self) -> anyhow::Result<Option<(SpeedModel, Vec<String>)>> {
        if let Some(path) = &self.speed_csv {
            let (log, warnings) = speed::read_speed_csv(path)?;
            return Ok(Some((SpeedModel::Log(log), warnings)));
        }
        match self.speed {
            Some(v) => {
                anyhow::ensure!(
                    v.is_finite() && v >= 0.0,
                    "--speed {v}: must be a belt speed ≥ 0 m/s (a belt running backwards builds nothing)"
                );
                Ok(Some((SpeedModel::constant(v)?, Vec::new())))
            }
            None => Ok(None),
        }
    }

    fn check_fps(&self) -> anyhow::Result<()> {
        if let Some(f) = self.fps {
            anyhow::ensure!(
                f.is_finite() && f > 0.0,
                "--fps {f}: must be a positive number of frames per second"
            );
        }
        Ok(())
    }

    /// The calibration of recorded input: `--calib`, else `DIR/calibration.toml`.
    fn recorded_calibration(&self, dir: Option<&Path>) -> anyhow::Result<Calibration> {
        let path = match (&self.calib, dir) {
            (Some(p), _) => p.clone(),
            (None, Some(d)) => d.join("calibration.toml"),
            (None, None) => anyhow::bail!(
                "--video {}: a calibration is needed: give --calib FILE (calibration.toml)",
                self.video.as_deref().unwrap_or("")
            ),
        };
        if self.calib.is_none() && !path.exists() {
            anyhow::bail!(
                "{}: no calibration (give --calib FILE or put calibration.toml there)",
                path.display()
            );
        }
        Ok(Calibration::load(&path)?)
    }

    fn calibration_path(&self, dir: Option<&Path>) -> String {
        match (&self.calib, dir) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(d)) => d.join("calibration.toml").display().to_string(),
            (None, None) => "the calibration".into(),
        }
    }

    fn resolve_video(&self, url: &str) -> anyhow::Result<Input> {
        anyhow::ensure!(
            self.frames
                .as_deref()
                .is_none_or(|f| f.parse::<usize>().is_ok()),
            "--video and --frames DIR: give one input (with --video, --frames N limits the frames)"
        );
        self.check_fps()?;
        let limit = match self.frames.as_deref().map(str::parse::<usize>) {
            Some(Ok(0)) => anyhow::bail!("--frames 0: at least one frame is needed"),
            Some(Ok(n)) => Some(n),
            _ => None,
        };
        let Some((speed, mut warnings)) = self.speed_model()? else {
            anyhow::bail!(
                "--video {url}: the belt speed is needed: give --speed M/S or --speed-csv FILE"
            );
        };
        let calibration = self.recorded_calibration(None)?;
        let mut opts = VideoOptions::new(url);
        opts.size = self
            .video_size
            .as_deref()
            .map(video::parse_size)
            .transpose()?;
        opts.fps = self.fps;
        opts.format = self.video_format.clone();
        opts.ffmpeg = self.ffmpeg.clone();
        let stream = VideoStream::open(&opts, speed)?;
        let (w, h) = stream.size();
        anyhow::ensure!(
            calibration.roi.fits(w, h),
            "{}: the ROI {} lies outside the {w}x{h} frames of {url}",
            self.calibration_path(None),
            calibration.roi
        );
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
                "{url}: {w}x{h} at {fps:.3} frames/s (the stream's rate; frames are timed by their timestamps, give --fps to place frame k at k / fps instead)"
            ))
        }
        Ok(Input {
            source: Source::stream(Box::new(stream), Some(fps)),
            calibration,
            name,
            simulator: None,
            warnings,
            limit,
        })
    }

    fn resolve_dir(&self, dir: &Path) -> anyhow::Result<Input> {
        self.check_fps()?;
        let speed = self.speed_model()?;
        let has_csv = dir.join(frames::FRAMES_CSV).is_file();
        let mut warnings = Vec::new();
        let mut list = if has_csv {
            let mut list = frames::read_frame_list(dir)?;
            if self.fps.is_some() {
                warnings.push(format!(
                    "--fps is not used: {} gives the timestamps",
                    dir.join(frames::FRAMES_CSV).display()
                ));
            }
            if let Some((model, w)) = &speed {
                warnings.extend(w.iter().cloned());
                frames::apply_speed(&mut list, model);
            }
            list
        } else {
            match (self.fps, &speed) {
                (Some(fps), Some((model, w))) => {
                    warnings.extend(w.iter().cloned());
                    frames::frame_list_from_images(dir, fps, model)?
                }
                _ => {
                    // The contract's error (no frames.csv), with what else would work.
                    let e = frames::read_frame_list(dir)
                        .err()
                        .map_or_else(|| "no frames.csv".to_string(), |e| e.to_string());
                    anyhow::bail!(
                        "{e} (a directory of images without frames.csv needs --fps and --speed or --speed-csv)"
                    );
                }
            }
        };
        warnings.splice(0..0, list.warnings.drain(..));
        anyhow::ensure!(
            !list.records.is_empty(),
            "{}: frames.csv lists no frame",
            dir.display()
        );
        let calibration = self.recorded_calibration(Some(dir))?;
        warnings.extend(frames::probe_reference(&mut list, PROBE_TRIES));
        if let Some(shape) = &list.reference {
            anyhow::ensure!(
                calibration.roi.fits(shape.width, shape.height),
                "{}: the ROI {} lies outside the {}x{} frames of {}",
                self.calibration_path(Some(dir)),
                calibration.roi,
                shape.width,
                shape.height,
                dir.display()
            );
        }
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frames".into());
        Ok(Input {
            source: Source::Sequence(Arc::new(list)),
            calibration,
            name,
            simulator: None,
            warnings,
            limit: None,
        })
    }

    pub fn resolve(&self) -> anyhow::Result<Input> {
        if let Some(url) = &self.video {
            return self.resolve_video(url);
        }
        let dir = self
            .frames
            .as_deref()
            .filter(|f| self.preset.is_none() || f.parse::<usize>().is_err());
        if let Some(dir) = dir.filter(|d| d.parse::<usize>().is_err() || Path::new(d).is_dir()) {
            return self.resolve_dir(Path::new(dir));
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
        let preset = self
            .preset
            .clone()
            .unwrap_or_else(|| sim::DEFAULT_PRESET.to_string());
        let mut config = sim::SceneConfig::preset(&preset)?;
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
            source: Source::Simulator(simulator.clone()),
            calibration,
            name: preset,
            simulator: Some(simulator),
            warnings: Vec::new(),
            limit: None,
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

/// The geometry options (`--zd`, `--cf`, the interpolation and triangulation variants).
#[derive(Debug, Clone, clap::Args)]
pub struct GeometryArgs {
    /// Interpolation: the largest distance (mm) between rows before rows are inserted (paper: z_d = 20).
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub zd: f64,
    /// Interpolation: interpolated points closer than this (mm) are merged (paper: c_f = 10).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub cf: f64,
    /// Interpolation method: `paper` (eqs. 3–8) or `resampled` (uniform stations, better triangles).
    #[arg(long, value_parser = ["paper", "resampled"], default_value = "resampled")]
    pub interpolation: String,
    /// Triangulation: `delaunay` (all rows of a strip, as the paper) or `zipper` (row pair by row pair).
    #[arg(long, value_parser = ["delaunay", "zipper"], default_value = "zipper")]
    pub triangulation: String,
    /// Leave a hole in the surface where consecutive meshed rows are more than this many mm apart (lost
    /// frames, a gap in the stream) instead of interpolating across it; 0 joins every row, as the paper.
    #[arg(long, default_value_t = 250.0, allow_negative_numbers = true)]
    pub max_span: f64,
    /// Keep only the latest N metres of surface in memory (default: all).
    #[arg(long, allow_negative_numbers = true)]
    pub keep_m: Option<f64>,
    /// Height colour range, mm above the calibration's datum, as LOW,HIGH.
    #[arg(long, default_value = "0,150", value_parser = parse_range)]
    pub height_range: (f64, f64),
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{p}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [a, b] if a.is_finite() && b.is_finite() && a < b => Ok((a, b)),
        _ => Err(format!("expected LOW,HIGH with LOW < HIGH, got `{s}`")),
    }
}

impl GeometryArgs {
    pub fn params(&self) -> anyhow::Result<GeometryParams> {
        anyhow::ensure!(
            self.zd.is_finite() && self.zd > 0.0,
            "--zd {}: must be a positive number of mm",
            self.zd
        );
        anyhow::ensure!(
            self.cf.is_finite() && self.cf >= 0.0,
            "--cf {}: must be a number of mm ≥ 0",
            self.cf
        );
        anyhow::ensure!(
            !self.max_span.is_nan() && self.max_span >= 0.0,
            "--max-span {}: must be a number of mm ≥ 0 (0: join every row)",
            self.max_span
        );
        if let Some(k) = self.keep_m {
            anyhow::ensure!(
                k.is_finite() && k > 0.0,
                "--keep-m {k}: must be a positive number of metres"
            );
        }
        let mut p = GeometryParams::default();
        p.interpolation.z_d = self.zd;
        p.interpolation.c_f = self.cf;
        p.interpolation.method = if self.interpolation == "paper" {
            InterpolationMethod::Paper
        } else {
            InterpolationMethod::Resampled
        };
        p.surface.triangulator = if self.triangulation == "delaunay" {
            Triangulator::Delaunay
        } else {
            Triangulator::Zipper
        };
        p.surface.keep_mm = self.keep_m.map(|m| m * 1000.0);
        p.surface.height_range_mm = self.height_range;
        p.max_span_mm = if self.max_span == 0.0 {
            f64::INFINITY
        } else {
            self.max_span
        };
        Ok(p)
    }
}
