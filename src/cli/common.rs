//! Options shared by the commands that run the image stage (`features`, later `run`, `bench`, `eval`).

use flowtwin::image::stage::{CentreLine, ImageParams, Method};

/// The image-stage options of `../shared/CONTRACT.md` (`--method`, `--threshold`, `--c2`, …).
#[derive(Debug, Clone, clap::Args)]
pub struct ImageArgs {
    /// Binarisation threshold (0–255): a pixel is laser when its gray value is above it.
    #[arg(long, default_value_t = 60)]
    pub threshold: u8,
    /// Algorithm 1, step 2: minimum Manhattan distance (px) between retained points (paper: 2).
    #[arg(long, default_value_t = 2)]
    pub c2: u32,
    /// Algorithm 1, step 3: collinearity tolerance (px) to the neighbours' line (paper: 0.5).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub c31: f64,
    /// Algorithm 1, step 3: Manhattan distance (px) after which a point is always kept (paper: 30).
    #[arg(long, default_value_t = 30)]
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
}

/// The feature detector and its options, shared by `run`, `bench` and `tare`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// Feature detector: paper (Algorithm 1), harris, fast, simplify or subpixel (tare with the one `run` uses).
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

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;

use flowtwin::geometry::calibration::Calibration;
use flowtwin::geometry::cloud::PlanePoint;
use flowtwin::geometry::interpolate::InterpolationMethod;
use flowtwin::geometry::measure::BeltProfile;
use flowtwin::geometry::mesh::Triangulator;
use flowtwin::geometry::reconstruct::GeometryParams;
use flowtwin::io::frames;
use flowtwin::pipeline::Source;
use flowtwin::sim::{self, Simulator};

/// Where the frames come from: a simulated preset (the default) or a frame-sequence directory.
#[derive(Debug, Clone, clap::Args)]
pub struct InputArgs {
    /// Simulated scene to run on when no directory is given: low-speed, high-speed, empty-belt, harsh.
    #[arg(long)]
    pub preset: Option<String>,
    /// A frame-sequence directory (images + frames.csv), or with a preset the number of frames to render.
    #[arg(long, value_name = "DIR|N")]
    pub frames: Option<String>,
    /// Random seed of the simulated scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Calibration file (default: DIR/calibration.toml; the simulator's own for presets).
    #[arg(long)]
    pub calib: Option<PathBuf>,
}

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
}

impl InputArgs {
    pub fn resolve(&self) -> anyhow::Result<Input> {
        let dir = self
            .frames
            .as_deref()
            .filter(|f| self.preset.is_none() || f.parse::<usize>().is_err());
        if let Some(dir) =
            dir.filter(|d| d.parse::<usize>().is_err() || std::path::Path::new(d).is_dir())
        {
            let dir = PathBuf::from(dir);
            let list = frames::read_frame_list(&dir)?;
            let calib = self
                .calib
                .clone()
                .unwrap_or_else(|| dir.join("calibration.toml"));
            let calibration = Calibration::load(&calib).with_context(|| {
                format!(
                    "{}: a calibration is needed (give --calib FILE or put calibration.toml there)",
                    dir.display()
                )
            })?;
            anyhow::ensure!(
                !list.records.is_empty(),
                "{}: frames.csv lists no frame",
                dir.display()
            );
            let name = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "frames".into());
            let warnings = list.warnings.clone();
            return Ok(Input {
                source: Source::Sequence(Arc::new(list)),
                calibration,
                name,
                simulator: None,
                warnings,
            });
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
        Ok(p)
    }
}
