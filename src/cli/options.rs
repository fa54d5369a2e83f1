//! The options shared by the commands that run the image stage and the geometry: the detector
//! (`--method` and the paper's coefficients) and the geometry (`--zd`, `--cf`, the variants).
//! The tuning knobs are in `--help` only; `-h` shows what a user sets.

use std::sync::LazyLock;

use flowtwin_core::geometry::interpolate::InterpolationMethod;
use flowtwin_core::geometry::mesh::Triangulator;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::{CentreLine, ImageParams, LineChoice, LineSource, Method};
use flowtwin_core::image::subpixel::CentreEstimator;
use flowtwin_core::image::threshold::ThresholdMode;

use flowtwin_viz::DEFAULT_GRPC_HISTORY;

use super::values;

/// The library's defaults, which are the command line's: one source for both.
pub static IMAGE: LazyLock<ImageParams> = LazyLock::new(ImageParams::default);
pub static GEOMETRY: LazyLock<GeometryParams> = LazyLock::new(GeometryParams::default);

/// The image-stage options (`--threshold`, the paper's `--c2`, `--c31`, `--c32`, the project's knobs).
#[derive(Debug, Clone, clap::Args)]
#[command(next_help_heading = "Detector")]
pub struct ImageArgs {
    /// Binarisation threshold (0–255): a pixel is laser when its gray value is above it (paper §III-A).
    #[arg(long, default_value_t = IMAGE.preprocess.threshold, allow_negative_numbers = true, value_parser = values::gray_level)]
    pub threshold: u8,
    /// How each frame's threshold is chosen: background (--threshold, raised just above a frame's
    /// background where bright ambient light reaches it) or fixed (--threshold on every frame, the
    /// paper's global threshold).
    #[arg(long, value_parser = values::choice::<ThresholdMode>(), default_value_t = IMAGE.preprocess.mode)]
    pub threshold_mode: ThresholdMode,
    /// Algorithm 1, step 2: minimum Manhattan distance (px) between retained points (paper: 2).
    #[arg(long, default_value_t = IMAGE.paper.c2, allow_negative_numbers = true, value_parser = values::pixels, hide_short_help = true)]
    pub c2: u32,
    /// Algorithm 1, step 3: collinearity tolerance (px) to the neighbours' line (paper: 0.5).
    #[arg(long, default_value_t = IMAGE.paper.c31, allow_negative_numbers = true, value_parser = values::non_negative, hide_short_help = true)]
    pub c31: f64,
    /// Algorithm 1, step 3: Manhattan distance (px) after which a point is always kept (paper: 30).
    #[arg(long, default_value_t = IMAGE.paper.c32, allow_negative_numbers = true, value_parser = values::pixels, hide_short_help = true)]
    pub c32: u32,
    /// `simplify` method: the largest vertical distance (px) of the polyline from the skeleton.
    #[arg(long, default_value_t = IMAGE.simplify.epsilon, allow_negative_numbers = true, value_parser = values::non_negative, hide_short_help = true)]
    pub epsilon: f64,
    /// `subpixel` method: the largest vertical distance (px) of the polyline from the sub-pixel line.
    #[arg(long, default_value_t = IMAGE.subpixel.epsilon, allow_negative_numbers = true, value_parser = values::non_negative, hide_short_help = true)]
    pub subpixel_epsilon: f64,
    /// `subpixel` method: raise its bound to this many times the frame's measured centre noise, so a
    /// noisy stripe keeps the points its shape needs (0: the fixed --subpixel-epsilon).
    #[arg(long, default_value_t = IMAGE.subpixel.noise_factor, allow_negative_numbers = true, value_parser = values::non_negative, hide_short_help = true)]
    pub subpixel_noise_factor: f64,
    /// `subpixel` method: a feature point's row is fitted to this many centres of the dense line on
    /// each side of it, the two sides apart (0: the point keeps its own column's centre).
    #[arg(long, value_name = "N", default_value_t = IMAGE.subpixel.fit_half_window, hide_short_help = true)]
    pub point_fit: usize,
    /// The stripe centre across the stripe (subpixel and --centre-line gray): centroid (of every pixel
    /// of the stripe above --threshold) or half-max (of the stripe's core above half its height over
    /// the local background).
    #[arg(long, value_parser = values::choice::<CentreEstimator>(), default_value_t = IMAGE.subpixel.estimator, hide_short_help = true)]
    pub centre_estimator: CentreEstimator,
    /// Stripe centres further than this many times the frame's centre noise (and 1 px) from their
    /// four neighbouring columns' median take that median (speckle grains, glints); 0 keeps them.
    #[arg(long, default_value_t = IMAGE.subpixel.outlier_factor, allow_negative_numbers = true, value_parser = values::non_negative, hide_short_help = true)]
    pub outlier_factor: f64,
    /// The full-resolution line cross-sections and volume are measured on: skeleton (the paper's
    /// pixels), run (binary stripe midpoints) or gray (stripe centroids); `subpixel` uses its own.
    #[arg(long, value_parser = values::choice::<CentreLine>(), default_value_t = IMAGE.centre_line, hide_short_help = true)]
    pub centre_line: CentreLine,
    /// Skeleton pieces smaller than this (px) lying above the line (dust, specks): removed before
    /// --line-choice topmost, counted for the dusty-frame warning with path (which passes over them);
    /// 0 keeps everything, as the paper. Not used by subpixel on the stripe (--line-source), which
    /// counts what its path passed over.
    #[arg(long, default_value_t = IMAGE.min_component_px, hide_short_help = true)]
    pub min_component: usize,
    /// After pruning, judge pieces of the line this many columns long or shorter against the line
    /// around them, and replace or drop those further than --continuity-offset (dust, glints,
    /// reflections in a gap of the line); 0 keeps them, as the paper. After subpixel's path over the
    /// stripe, a piece runs on across the gaps the path steps over for free (a line in dashes).
    #[arg(long, default_value_t = IMAGE.continuity.max_piece_px, hide_short_help = true)]
    pub continuity_piece: usize,
    /// Rows (px) a judged piece may lie from the line around it; also the jump that splits the line
    /// into pieces (see --continuity-piece).
    #[arg(long, default_value_t = IMAGE.continuity.max_offset_px, hide_short_help = true)]
    pub continuity_offset: u16,
    /// Pieces up to this many columns are judged too, but only when they lie below the line (a
    /// reflection filling a gap of a faint line; see --continuity-piece).
    #[arg(long, default_value_t = IMAGE.continuity.max_sunk_piece_px, hide_short_help = true)]
    pub continuity_sunk_piece: usize,
    /// How the line is chosen among the thinned skeleton's pixels of each column: path (the best path
    /// through all of them: dust above the line and reflections in its gaps are excursions it does not
    /// take) or topmost (the paper: the topmost pixel of each column).
    #[arg(long, value_parser = values::choice::<LineChoice>(), default_value_t = IMAGE.line_choice, hide_short_help = true)]
    pub line_choice: LineChoice,
    /// What subpixel chooses its line among before it reads the centres: stripe (the binary stripe's
    /// runs per column, no thinning, the faster; with --line-choice path) or
    /// skeleton (the thinned skeleton, as the paper's detectors; always with --line-choice topmost).
    #[arg(long, value_parser = values::choice::<LineSource>(), default_value_t = IMAGE.line_source, hide_short_help = true)]
    pub line_source: LineSource,
}

impl ImageArgs {
    /// The image-stage parameters for one detector.
    pub fn params(&self, method: Method) -> ImageParams {
        let mut p = ImageParams {
            method,
            centre_line: self.centre_line,
            min_component_px: self.min_component,
            line_choice: self.line_choice,
            line_source: self.line_source,
            ..Default::default()
        };
        p.preprocess.threshold = self.threshold;
        p.preprocess.mode = self.threshold_mode;
        p.continuity.max_piece_px = self.continuity_piece;
        p.continuity.max_offset_px = self.continuity_offset;
        p.continuity.max_sunk_piece_px = self.continuity_sunk_piece;
        p.paper.c2 = self.c2;
        p.paper.c31 = self.c31;
        p.paper.c32 = self.c32;
        p.simplify.epsilon = self.epsilon;
        p.subpixel.epsilon = self.subpixel_epsilon;
        p.subpixel.noise_factor = self.subpixel_noise_factor;
        p.subpixel.fit_half_window = self.point_fit;
        p.subpixel.estimator = self.centre_estimator;
        p.subpixel.outlier_factor = self.outlier_factor;
        p
    }
}

/// The feature detector and its options, shared by `run`, `bench` and `tare`.
#[derive(Debug, Clone, clap::Args)]
#[command(next_help_heading = "Detector")]
pub struct DetectorArgs {
    /// Feature detector: subpixel (the default: the most accurate, see docs/accuracy.md), paper
    /// (Algorithm 1 as published), paper-adjacent, harris, fast (the paper's baselines), simplify.
    ///
    /// Tare the empty belt with the same detector as the run.
    #[arg(long, value_parser = values::choice::<Method>(), default_value_t = IMAGE.method)]
    pub method: Method,
    #[command(flatten)]
    pub image: ImageArgs,
}

impl DetectorArgs {
    pub fn params(&self) -> ImageParams {
        self.image.params(self.method)
    }
}

/// The geometry options (`--zd`, `--cf`, the interpolation and triangulation variants).
#[derive(Debug, Clone, clap::Args)]
#[command(next_help_heading = "Geometry")]
pub struct GeometryArgs {
    /// Interpolation: the largest distance (mm) between rows before rows are inserted (paper: z_d = 20).
    #[arg(long, default_value_t = GEOMETRY.interpolation.z_d, allow_negative_numbers = true, value_parser = values::positive_mm, hide_short_help = true)]
    pub zd: f64,
    /// Interpolation: interpolated points closer than this (mm) are merged (paper: c_f = 10).
    #[arg(long, default_value_t = GEOMETRY.interpolation.c_f, allow_negative_numbers = true, value_parser = values::mm, hide_short_help = true)]
    pub cf: f64,
    /// Interpolation between rows (paper: eqs. 3–8; resampled: uniform stations, better triangles).
    #[arg(long, value_parser = values::choice::<InterpolationMethod>(), default_value_t = GEOMETRY.interpolation.method)]
    pub interpolation: InterpolationMethod,
    /// Triangulation (delaunay: all rows of a strip, as the paper; zipper: row pair by row pair).
    #[arg(long, value_parser = values::choice::<Triangulator>(), default_value_t = GEOMETRY.surface.triangulator)]
    pub triangulation: Triangulator,
    /// Leave a hole in the surface where consecutive meshed rows are more than this many mm apart
    /// (lost frames, a gap in the stream) instead of interpolating across it; 0 joins every row, as
    /// the paper.
    #[arg(long, default_value_t = GEOMETRY.max_span_mm, allow_negative_numbers = true, value_parser = values::mm, hide_short_help = true)]
    pub max_span: f64,
    /// Keep only the latest N metres of surface in memory (default: all).
    #[arg(long, allow_negative_numbers = true, value_parser = values::metres, hide_short_help = true)]
    pub keep_m: Option<f64>,
    /// Height colour range, mm above the calibration's datum, as LOW,HIGH.
    #[arg(long, default_value = "0,150", value_parser = values::range, hide_short_help = true)]
    pub height_range: (f64, f64),
}

impl GeometryArgs {
    pub fn params(&self) -> GeometryParams {
        let mut p = GeometryParams::default();
        p.interpolation.z_d = self.zd;
        p.interpolation.c_f = self.cf;
        p.interpolation.method = self.interpolation;
        p.surface.triangulator = self.triangulation;
        p.surface.keep_mm = self.keep_m.map(|m| m * 1000.0);
        p.surface.height_range_mm = self.height_range;
        p.max_span_mm = if self.max_span == 0.0 {
            f64::INFINITY
        } else {
            self.max_span
        };
        p
    }
}

/// The image-stage worker threads: `--workers`, else one per core.
pub fn workers(given: Option<usize>) -> usize {
    given
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
        .max(1)
}

/// The servers viewers connect to, shared by `run` and `serve`: a gRPC server of flowtwin's own and the
/// Rerun web viewer beside it.
#[derive(Debug, Clone, clap::Args)]
#[command(next_help_heading = "Viewer")]
pub struct ServerArgs {
    /// Host a gRPC server with the twin; viewers connect with `rerun --connect URL` (printed).
    #[arg(long, alias = "serve")]
    pub serve_grpc: bool,
    /// Serve the Rerun web viewer at http://127.0.0.1:WEB_PORT, showing the live twin (starts the
    /// gRPC server too): any browser, nothing to install.
    #[arg(long)]
    pub serve_web: bool,
    /// The address --serve-grpc and --serve-web listen on (default: this machine only; 0.0.0.0 for
    /// every interface).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// The port of the gRPC server (--serve-grpc, --serve-web).
    #[arg(
        long,
        alias = "serve-port",
        value_name = "PORT",
        default_value_t = 9876,
        hide_short_help = true
    )]
    pub grpc_port: u16,
    /// How much history the gRPC server keeps for viewers that connect later (512MiB, 2GB, 10%);
    /// beyond it the oldest goes, so a served run's memory stays bounded.
    #[arg(long, value_name = "SIZE", default_value = DEFAULT_GRPC_HISTORY, hide_short_help = true)]
    pub grpc_history: String,
    /// The port the web viewer is served on (--serve-web).
    #[arg(
        long,
        value_name = "PORT",
        default_value_t = 9090,
        hide_short_help = true
    )]
    pub web_port: u16,
}

impl ServerArgs {
    /// Whether any server is asked for.
    pub fn any(&self) -> bool {
        self.serve_grpc || self.serve_web
    }

    /// The web viewer's port, when it is served.
    pub fn web(&self) -> Option<u16> {
        self.serve_web.then_some(self.web_port)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        detector: DetectorArgs,
        #[command(flatten)]
        geometry: GeometryArgs,
    }

    /// `serve` builds its conveyors' pipelines from the library's defaults, `run` from these flags: a
    /// run without flags and a conveyor of the service measure alike only while the two agree.
    #[test]
    fn the_command_lines_defaults_are_the_librarys() {
        let d = <Defaults as clap::Parser>::try_parse_from(["flowtwin"]).expect("no flags");
        assert_eq!(
            format!("{:?}", d.detector.params()),
            format!("{:?}", ImageParams::default())
        );
        assert_eq!(
            format!("{:?}", d.geometry.params()),
            format!("{:?}", GeometryParams::default())
        );
    }
}
