//! `flowtwin run`: the main job — input → reconstruction → outputs. With no input it runs the
//! simulator's default preset.

use flowtwin_core::choice::Choice;
use std::path::PathBuf;
use std::time::Instant;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_io::export::{FeatureRow, FeaturesWriter, MetricsWriter};
use flowtwin_io::mesh_file::MeshWriter;
use flowtwin_io::output::{OutputFile, OutputKind, PlannedOutput, check_outputs};
use flowtwin_pipeline::{Flow, FrameOutput, PipelineConfig, RunSummary};
use flowtwin_sim::Simulator;
use flowtwin_viz::{
    DEFAULT_PART_MINUTES, ImageCodec, Layer, Layers, MeshDetail, Recorder, RecorderOptions,
    SceneInfo, free_default_path,
};

use super::input::{Input, InputArgs};
use super::interrupt::Interrupt;
use super::options::{self, DetectorArgs, GeometryArgs, ServerArgs};
use super::values;

/// The recording's defaults, which are the command line's.
static RECORDER: std::sync::LazyLock<RecorderOptions> =
    std::sync::LazyLock::new(|| RecorderOptions::new("run"));

const EXAMPLES: &str = "\
Examples:
  flowtwin run                                    the simulated low-speed conveyor, saved to recordings/low-speed.rrd
  flowtwin run --preset high-speed --spawn        6 m/s, streamed live to a Rerun viewer
  flowtwin run --frames DIR --belt belt.toml --metrics m.csv
  flowtwin run --video rtsp://cam/stream --calib calibration.toml --speed 2.0 --serve-web";

#[derive(Debug, clap::Args)]
#[command(after_long_help = EXAMPLES)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Play the input at its capture rate (frame k after t_k − t_0 s), as a live camera delivers it.
    #[arg(long, help_heading = "Input")]
    pub realtime: bool,
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Image-stage worker threads (default: the number of cores).
    #[arg(long, value_parser = values::at_least_one, help_heading = "Detector", hide_short_help = true)]
    pub workers: Option<usize>,
    #[command(flatten)]
    pub geometry: GeometryArgs,
    /// Empty-belt profile (belt.toml from `flowtwin tare`) for cross-sections and volume.
    ///
    /// Simulated scenes tare their own empty belt when it is not given.
    #[arg(long, value_name = "FILE", help_heading = "Geometry")]
    pub belt: Option<PathBuf>,
    /// Bulk density (kg/m³) for mass flow, e.g. 1600 for gravel.
    #[arg(long, value_name = "KG_M3", allow_negative_numbers = true, value_parser = values::density, help_heading = "Geometry")]
    pub density: Option<f64>,
    /// Save the Rerun recording here (default: recordings/<name>.rrd).
    #[arg(long, value_name = "FILE.rrd", help_heading = "Outputs")]
    pub save: Option<PathBuf>,
    /// Do not save a recording (live viewing only, or no Rerun output at all).
    #[arg(long, conflicts_with = "save", help_heading = "Outputs")]
    pub no_save: bool,
    /// Cut the recording into parts of this many minutes of capture time (0: one file).
    ///
    /// NAME.rrd, then NAME-part2.rrd, …: each part is a whole recording of the same recording id, so a
    /// crash loses at most the part being written and memory stays flat over a long run.
    #[arg(long, value_name = "MIN", default_value_t = DEFAULT_PART_MINUTES, value_parser = values::minutes, help_heading = "Outputs", hide_short_help = true)]
    pub save_every: f64,
    /// Write one CSV row of metrics per frame to this file (columns in docs/formats.md).
    #[arg(long, value_name = "FILE.csv", help_heading = "Outputs")]
    pub metrics: Option<PathBuf>,
    /// Write every feature point (frame,u,v,x_mm,y_mm) to this CSV file.
    #[arg(long, value_name = "FILE.csv", help_heading = "Outputs")]
    pub features: Option<PathBuf>,
    /// Write the reconstructed surface at the end: .ply (binary, coloured) or .obj.
    #[arg(long, value_name = "FILE", help_heading = "Outputs")]
    pub export_mesh: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long, help_heading = "Outputs")]
    pub json: bool,
    /// No progress line.
    #[arg(long, short, help_heading = "Outputs")]
    pub quiet: bool,
    /// Spawn a Rerun viewer (the `rerun` program on PATH) and stream to it live.
    #[arg(long, help_heading = "Viewer")]
    pub spawn: bool,
    /// Stream live to a Rerun viewer at this URL [default: rerun+http://127.0.0.1:9876/proxy, the
    /// local viewer].
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy", help_heading = "Viewer")]
    pub connect: Option<String>,
    #[command(flatten)]
    pub server: ServerArgs,
    /// Write the recording to standard output, to pipe into a viewer: `flowtwin run --stdout | rerun -`
    /// (the summary goes to stderr).
    #[arg(long, conflicts_with = "json", help_heading = "Viewer")]
    pub stdout: bool,
    /// The recording id [default: the name, the start time and the process id]. Runs given one id
    /// are one recording in a viewer (e.g. several machines' conveyors under --entity-prefix).
    #[arg(
        long,
        value_name = "ID",
        help_heading = "Viewer",
        hide_short_help = true
    )]
    pub recording_id: Option<String>,
    /// Put every entity under this path (e.g. site/c1), so that recordings opened together stay apart.
    #[arg(
        long,
        value_name = "PATH",
        help_heading = "Viewer",
        hide_short_help = true
    )]
    pub entity_prefix: Option<String>,
    /// Layers to record (default: all but binary; e.g. all,-roi).
    ///
    /// roi, binary, skeleton, features, polyline, profiles, interpolated, mesh, metrics, log, or all /
    /// default / none; `-name` removes one.
    #[arg(
        long,
        value_name = "LIST",
        default_value = "default",
        help_heading = "Viewer"
    )]
    pub layers: Layers,
    /// Log the ROI image (and the binary one) on every N-th frame.
    #[arg(long, default_value_t = RECORDER.image_every, value_parser = values::at_least_one, help_heading = "Viewer", hide_short_help = true)]
    pub image_every: usize,
    /// Log the skeleton, feature points, polyline, profile, interpolated rows and pipeline timings
    /// of every N-th frame [default: --image-every; 1 with --layers all].
    ///
    /// The sample keeps a recording small and the live stream light (docs/benchmarks.md,
    /// "Recording size"); at the image cadence the camera overlays match their image.
    #[arg(long, value_name = "N", value_parser = values::at_least_one, help_heading = "Viewer", hide_short_help = true)]
    pub debug_every: Option<usize>,
    /// How the ROI image is stored: jpeg, png (lossless) or raw.
    #[arg(long, value_parser = values::choice::<ImageCodec>(), value_name = "CODEC", default_value_t = RECORDER.image_codec, help_heading = "Viewer", hide_short_help = true)]
    pub image_codec: ImageCodec,
    /// JPEG quality of the ROI image, 1–100.
    #[arg(long, value_name = "Q", default_value_t = RECORDER.image_quality, value_parser = clap::value_parser!(u8).range(1..=100), help_heading = "Viewer", hide_short_help = true)]
    pub image_quality: u8,
    /// The mesh recorded: `rows` joins the measured rows (the interpolated ones blend them: the same
    /// surface with far fewer triangles), `full` every meshed row.
    #[arg(long, value_parser = values::choice::<MeshDetail>(), value_name = "DETAIL", default_value_t = RECORDER.mesh_detail, help_heading = "Viewer", hide_short_help = true)]
    pub mesh_detail: MeshDetail,
    /// Length of the conveyor from the scanner to the discharge (m): mesh chunks past it are cleared.
    #[arg(long, default_value_t = RECORDER.conveyor_length_mm / 1000.0, value_parser = values::metres, help_heading = "Viewer", hide_short_help = true)]
    pub conveyor_m: f64,
}

/// A value's name as its flag takes it (`subpixel`, `resampled`, …).
fn value_name<T: Choice>(v: &T) -> String {
    v.name().to_owned()
}

impl RunArgs {
    fn recorder_options(&self, name: &str) -> RecorderOptions {
        let mut o = RecorderOptions::new(name);
        o.save = match (&self.save, self.no_save) {
            (Some(p), _) => Some(p.clone()),
            // The default name, or a free one beside it when another run is writing it.
            (None, false) => Some(free_default_path(&RecorderOptions::default_save_path(name))),
            (None, true) => None,
        };
        o.part_minutes = (self.save_every > 0.0).then_some(self.save_every);
        o.spawn = self.spawn;
        o.connect = self.connect.clone();
        o.serve = self.server.any();
        o.bind = self.server.bind;
        o.serve_port = self.server.grpc_port;
        o.web_port = self.server.web();
        o.stdout = self.stdout;
        o.grpc_history = self.server.grpc_history.clone();
        o.recording_id = self.recording_id.clone();
        o.entity_prefix = self.entity_prefix.clone().unwrap_or_default();
        o.properties.extend([
            ("input".into(), self.input.describe()),
            (
                "calibration".into(),
                self.input
                    .calib
                    .as_ref()
                    .map_or_else(|| "the input's own".into(), |p| p.display().to_string()),
            ),
            ("method".into(), value_name(&self.detector.method)),
            (
                "interpolation".into(),
                value_name(&self.geometry.interpolation),
            ),
            (
                "triangulation".into(),
                value_name(&self.geometry.triangulation),
            ),
        ]);
        o.layers = self.layers;
        o.image_every = self.image_every;
        o.debug_every = self.debug_every.unwrap_or(if self.layers == Layers::all() {
            1
        } else {
            self.image_every
        });
        o.image_codec = self.image_codec;
        o.image_quality = self.image_quality;
        o.mesh_detail = self.mesh_detail;
        o.conveyor_length_mm = self.conveyor_m * 1000.0;
        o
    }

    /// The pipeline's settings; `recording`: whether the debug layers are wanted at all.
    fn pipeline_config(&self, input: &Input, recording: bool) -> anyhow::Result<PipelineConfig> {
        let wants = |layer| recording && self.layers.contains(layer);
        let mut image = self.detector.params();
        image.keep_binary = wants(Layer::Binary);
        let mut geometry = self.geometry.params();
        // The surface kept in memory is what is on the conveyor; an export gets the rest as it leaves.
        geometry
            .surface
            .keep_mm
            .get_or_insert(self.conveyor_m * 1000.0);
        geometry.surface.keep_evicted = self.export_mesh.is_some();
        let mut config = PipelineConfig::new(image, geometry, input.calibration.clone());
        config.belt = self.belt.as_deref().map(BeltProfile::load).transpose()?;
        config.bulk_density_kg_m3 = self.density;
        config.image_every = if wants(Layer::Roi) {
            self.image_every
        } else {
            0
        };
        config.keep_skeleton = wants(Layer::Skeleton);
        config.workers = options::workers(self.workers);
        config.limit = input.limit;
        config.realtime = self.realtime;
        Ok(config)
    }
}

/// Every file the run will write, checked before the first frame.
fn planned_outputs(args: &RunArgs, rec: &RecorderOptions) -> Vec<PlannedOutput> {
    let mut out = Vec::new();
    if let Some(p) = &rec.save {
        let mut o = PlannedOutput::new("--save", p, OutputKind::Recording);
        o.create_dir = args.save.is_none();
        out.push(o);
    }
    for (flag, path, kind) in [
        ("--metrics", &args.metrics, OutputKind::Csv),
        ("--features", &args.features, OutputKind::Csv),
        ("--export-mesh", &args.export_mesh, OutputKind::Mesh),
    ] {
        if let Some(p) = path {
            out.push(PlannedOutput::new(flag, p, kind));
        }
    }
    out
}

/// The belt of a simulated scene, tared as `flowtwin eval` does: on an empty recording of the same
/// conveyor (the scene's own belt, flat or troughed; another seed).
fn tare_simulated_belt(
    sim: &Simulator,
    config: &PipelineConfig,
    stop: &std::sync::atomic::AtomicBool,
    quiet: bool,
) -> Option<BeltProfile> {
    let step = flowtwin_pipeline::tare::DEFAULT_STEP_MM;
    let tared = flowtwin_sim::tare::tare_simulated(sim, config, step, stop);
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        // Interrupted during the tare: the caller says so.
        return None;
    }
    match tared {
        Ok(t) => {
            if !quiet {
                eprintln!(
                    "flowtwin run: belt tared on the simulated empty belt ({} frames)",
                    t.frames_used
                );
            }
            for w in &t.belt_warnings {
                eprintln!("flowtwin run: warning: {w}");
            }
            Some(t.belt)
        }
        Err(e) => {
            eprintln!(
                "flowtwin run: warning: cannot tare the simulated empty belt: {e}; no cross-sections"
            );
            None
        }
    }
}

/// The files written frame by frame (`--metrics`, `--features`, `--export-mesh`), each beside its
/// path until it is whole.
struct FrameFiles {
    metrics: Option<MetricsWriter<std::io::BufWriter<OutputFile>>>,
    features: Option<FeaturesWriter>,
    mesh: Option<MeshWriter>,
}

impl FrameFiles {
    fn create(args: &RunArgs) -> anyhow::Result<FrameFiles> {
        let metrics = args
            .metrics
            .as_deref()
            .map(MetricsWriter::create)
            .transpose()?;
        let features = args
            .features
            .as_deref()
            .map(FeaturesWriter::create)
            .transpose()?;
        let mesh = args
            .export_mesh
            .as_deref()
            .map(MeshWriter::create)
            .transpose()?;
        Ok(FrameFiles {
            metrics,
            features,
            mesh,
        })
    }

    fn write(&mut self, out: &FrameOutput, cal: &Calibration) -> anyhow::Result<()> {
        if let Some(m) = self.metrics.as_mut() {
            m.write(&out.metrics).map_err(|e| {
                anyhow::anyhow!(
                    "--metrics: cannot write: {}",
                    flowtwin_io::output::describe(&e)
                )
            })?;
        }
        if let Some(w) = self.features.as_mut() {
            for p in &out.features_px {
                let (u, v) = (p.u as f64 + cal.roi.x as f64, p.v as f64 + cal.roi.y as f64);
                let (x_mm, y_mm) = cal.pixel_to_plane(u, v).unwrap_or((f64::NAN, f64::NAN));
                w.write(&FeatureRow {
                    frame: out.index,
                    u,
                    v,
                    x_mm,
                    y_mm,
                })?;
            }
        }
        if let (Some(m), Some(piece)) = (self.mesh.as_mut(), &out.surface_piece) {
            m.add(piece)?;
        }
        Ok(())
    }

    /// Finishes every file (the mesh with the surface still kept), renaming each into place. A file
    /// that fails is reported; the others are still finished.
    fn finish(
        self,
        recon: &flowtwin_core::geometry::reconstruct::Reconstructor,
    ) -> anyhow::Result<()> {
        let mut first: Option<anyhow::Error> = None;
        if let Some(m) = self.metrics
            && let Err(e) = m.finish()
        {
            first.get_or_insert(e.into());
        }
        if let Some(w) = self.features
            && let Err(e) = w.finish()
        {
            first.get_or_insert(e.into());
        }
        if let Some(mut m) = self.mesh {
            let done = m
                .add(&recon.surface().kept())
                .and_then(|()| m.finish().map(|_| ()));
            if let Err(e) = done {
                first.get_or_insert(e.into());
            }
        }
        first.map_or(Ok(()), Err)
    }
}

/// A warning that belongs to no frame's output (the input's index, the end): on the console and in
/// the recording's log.
fn warn_outside(recorder: &mut Option<Recorder>, frame: u64, w: &str) {
    eprintln!("flowtwin run: warning: {w}");
    if let Some(rec) = recorder.as_mut()
        && let Err(e) = rec.log_warning(frame, w)
    {
        eprintln!("flowtwin run: warning: recording: {e}");
    }
}

/// Whether the belt profile fits the belt the run sees, judged on frames in a row so that a passing
/// reflection or a heap against a wing is not taken for a misfit: a line well below the profile over a
/// tenth of the belt (a profile from another conveyor, calibration or ROI), or reaching past its ends
/// (beyond them the belt is taken at the end heights, which overstates a troughed belt's wings).
struct BeltFit {
    name: String,
    below: usize,
    beyond: usize,
    told: (bool, bool),
}

/// Frames in a row that make a misfit worth telling (half a second at 60 fps).
const MISFIT_FRAMES: usize = 30;
/// How far (mm) the line may lie below the profile, and reach past its ends, before a frame counts.
const BELOW_BELT_MM: f64 = 5.0;
const BEYOND_BELT_MM: f64 = 20.0;

impl BeltFit {
    fn new(path: Option<&std::path::Path>) -> BeltFit {
        BeltFit {
            name: path.map_or_else(
                || "the tared belt profile".into(),
                |p| p.display().to_string(),
            ),
            below: 0,
            beyond: 0,
            told: (false, false),
        }
    }

    /// The warnings a frame adds (each at most once in a run).
    fn check(&mut self, out: &FrameOutput, belt: &BeltProfile) -> Vec<String> {
        let mut warnings = Vec::new();
        let below = out.cross_section.filter(|cs| {
            cs.below_mm > BELOW_BELT_MM && cs.below_width_mm > 0.1 * cs.measured_width_mm
        });
        self.below = if below.is_some() { self.below + 1 } else { 0 };
        if let Some(cs) = below
            && self.below >= MISFIT_FRAMES
            && !self.told.0
        {
            self.told.0 = true;
            warnings.push(format!(
                "frames {}–{}: the laser line lies up to {:.0} mm below {} over {:.0} mm of the belt: the profile \
                 does not fit this belt (another conveyor, calibration or ROI?)",
                out.index + 1 - MISFIT_FRAMES as u64,
                out.index,
                cs.below_mm,
                self.name,
                cs.below_width_mm
            ));
        }
        let (Some(first), Some(last)) = (belt.points().first(), belt.points().last()) else {
            return warnings;
        };
        let reach = out.dense_profile.first().zip(out.dense_profile.last());
        let beyond = reach
            .filter(|(lo, hi)| lo.x < first.x - BEYOND_BELT_MM || hi.x > last.x + BEYOND_BELT_MM);
        self.beyond = if beyond.is_some() { self.beyond + 1 } else { 0 };
        if let Some((lo, hi)) = beyond
            && self.beyond >= MISFIT_FRAMES
            && !self.told.1
        {
            self.told.1 = true;
            warnings.push(format!(
                "frames {}–{}: {} covers x {:.0} … {:.0} mm, but the line reaches {:.0} … {:.0} mm: beyond the \
                 profile the empty belt is taken at its end heights, which overstates the load on a troughed \
                 belt (tare with this camera's ROI)",
                out.index + 1 - MISFIT_FRAMES as u64,
                out.index,
                self.name,
                first.x,
                last.x,
                lo.x,
                hi.x
            ));
        }
        warnings
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<std::process::ExitCode> {
    // Ctrl-C, SIGTERM or SIGHUP stops the input; the frames already read are still written and every
    // output is finished. The exit status says which signal it was (130 for Ctrl-C), whenever it came.
    let interrupt = Interrupt::install().unwrap_or_else(|e| {
        eprintln!("flowtwin run: warning: Ctrl-C will not finish the outputs cleanly: {e}");
        Interrupt::never()
    });
    let input = args.input.resolve()?;
    let rec_opts = args.recorder_options(&input.name);
    if rec_opts.stdout {
        super::stdout_is_the_recording();
    }
    let mut read: Vec<&std::path::Path> = input.files.iter().map(PathBuf::as_path).collect();
    read.extend(args.belt.as_deref());
    check_outputs(
        &planned_outputs(&args, &rec_opts),
        &read,
        input.dir.as_deref(),
    )?;
    let recording = rec_opts.save.is_some()
        || rec_opts.spawn
        || rec_opts.connect.is_some()
        || rec_opts.serve
        || rec_opts.stdout;
    let mut config = args.pipeline_config(&input, recording)?;
    if config.belt.is_none()
        && let Some(sim) = &input.simulator
    {
        // A simulated scene is measured as a user would: above a tare of the simulated empty belt,
        // same camera and method (the image stage's bias cancels as it does on a real belt).
        config.belt = tare_simulated_belt(sim, &config, interrupt.flag(), args.quiet);
    }
    if let Some((name, _)) = interrupt.signal() {
        eprintln!(
            "flowtwin run: {name} during start-up: stopped before the first frame, nothing written"
        );
        return Ok(exit_status(&interrupt));
    }
    let mut recorder = if recording {
        let rec = Recorder::new(
            &rec_opts,
            &SceneInfo::from_calibration(&config.calibration).with_colors(&config.geometry.surface),
        )?;
        for url in rec.live_urls() {
            eprintln!("flowtwin run: live at {url}");
        }
        Some(rec)
    } else {
        None
    };
    for w in &input.warnings {
        warn_outside(&mut recorder, 0, w);
    }
    let mut sink = Sink {
        config: &config,
        recorder,
        files: FrameFiles::create(&args)?,
        fit: BeltFit::new(args.belt.as_deref()),
        progress: (!args.quiet).then(|| Progress::new(&input)),
        io_error: None,
    };
    let (summary, recon) =
        flowtwin_pipeline::run(input.source.as_ref(), &config, interrupt.flag(), |out| {
            sink.frame(out)
        })?;
    if !args.quiet {
        eprintln!();
    }
    let ended = Ended {
        summary,
        recorder: sink.recorder,
        files: sink.files,
        io_error: sink.io_error,
    };
    finish_run(&args, &input, &config, &rec_opts, &interrupt, ended, &recon)
}

/// What the pipeline's sink does with each frame: its warnings to the console, the frame to the
/// recording and the files, a progress line every second. The first failed write stops the run.
struct Sink<'a> {
    config: &'a PipelineConfig,
    recorder: Option<Recorder>,
    files: FrameFiles,
    fit: BeltFit,
    /// None with `--quiet`.
    progress: Option<Progress>,
    io_error: Option<anyhow::Error>,
}

impl Sink<'_> {
    fn frame(&mut self, mut out: FrameOutput) -> Flow {
        if let Some(belt) = &self.config.belt {
            out.warnings.extend(self.fit.check(&out, belt));
        }
        for w in &out.warnings {
            eprintln!("flowtwin run: warning: {w}");
        }
        if let Some(rec) = self.recorder.as_mut()
            && let Err(e) = rec.log_frame(&out)
        {
            self.io_error = Some(anyhow::anyhow!("{e}"));
            return Flow::Stop;
        }
        if let Err(e) = self.files.write(&out, &self.config.calibration) {
            self.io_error = Some(e);
            return Flow::Stop;
        }
        if let Some(p) = self.progress.as_mut() {
            p.tell(&out);
        }
        Flow::Continue
    }
}

/// The console's progress line, rewritten once a second.
struct Progress {
    started: Instant,
    last: Instant,
    /// The frames to come, `?` for a stream of unknown length.
    total: String,
}

impl Progress {
    fn new(input: &Input) -> Progress {
        let total = input
            .source
            .frame_count()
            .map(|n| input.limit.map_or(n, |l| l.min(n)))
            .or(input.limit)
            .map_or_else(|| "?".to_string(), |n| n.to_string());
        Progress {
            started: Instant::now(),
            last: Instant::now(),
            total,
        }
    }

    fn tell(&mut self, out: &FrameOutput) {
        if self.last.elapsed().as_secs_f64() < 1.0 {
            return;
        }
        self.last = Instant::now();
        let done = out.index + 1;
        let fps = done as f64 / self.started.elapsed().as_secs_f64();
        eprint!(
            "\rflowtwin run: frame {done}/{}  {fps:.0} frames/s  {} features  volume {:.4} m³   ",
            self.total,
            out.features_px.len(),
            out.metrics.cumulative_volume_m3
        );
    }
}

/// How the pipeline ended: its summary, the recording and files still open, the first failed write.
struct Ended {
    summary: RunSummary,
    recorder: Option<Recorder>,
    files: FrameFiles,
    io_error: Option<anyhow::Error>,
}

/// Finishes every output whatever happened (the frames already processed are kept), serves on a
/// finished served recording until Ctrl-C, and prints the summary.
fn finish_run(
    args: &RunArgs,
    input: &Input,
    config: &PipelineConfig,
    rec_opts: &RecorderOptions,
    interrupt: &Interrupt,
    ended: Ended,
    recon: &flowtwin_core::geometry::reconstruct::Reconstructor,
) -> anyhow::Result<std::process::ExitCode> {
    let Ended {
        summary,
        mut recorder,
        files,
        mut io_error,
    } = ended;
    let last_frame = summary.frames.saturating_sub(1) as u64;
    for w in &summary.closing_warnings {
        warn_outside(&mut recorder, last_frame, w);
    }
    if let Some((name, _)) = interrupt.signal() {
        let w = format!(
            "{name} after {} frames: the recording, metrics and mesh hold the frames processed so far",
            summary.frames
        );
        warn_outside(&mut recorder, last_frame, &w);
    }
    let finished = files.finish(recon);
    let mut served_on = false;
    if let Some(rec) = recorder.as_mut()
        && rec_opts.serve
        && io_error.is_none()
        && interrupt.signal().is_none()
    {
        served_on = true;
        if let Err(e) = serve_on(rec, interrupt) {
            io_error = Some(e);
        }
    }
    let recorded = recorder.map(|r| r.finish()).transpose();
    if let Some(e) = io_error {
        return Err(e);
    }
    finished?;
    let recorded = recorded?;
    if summary.frames > 0 && summary.skipped == summary.frames {
        anyhow::bail!(
            "{}: none of the {} frames could be used ({}): nothing was measured",
            input.name,
            summary.frames,
            summary
                .first_skip
                .as_deref()
                .unwrap_or("every frame was skipped")
        );
    }
    if args.json {
        out!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(input, &summary, config, recorded.as_ref())?;
    }
    if served_on {
        // Ctrl-C is how a served run that has finished its input is stopped.
        return Ok(std::process::ExitCode::SUCCESS);
    }
    Ok(exit_status(interrupt))
}

/// A served recording outlives its input: viewers that open it now still get all of it. Its file is
/// finished first; the servers stay up until a signal.
fn serve_on(rec: &mut Recorder, interrupt: &Interrupt) -> anyhow::Result<()> {
    let file = rec.finish_file();
    eprintln!(
        "flowtwin run: input finished; still serving {} (Ctrl-C to stop)",
        rec.live_urls().join(" and ")
    );
    while interrupt.signal().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    file.map_err(|e| anyhow::anyhow!("{e}"))
}

fn exit_status(interrupt: &Interrupt) -> std::process::ExitCode {
    interrupt.exit_status().map_or(
        std::process::ExitCode::SUCCESS,
        std::process::ExitCode::from,
    )
}

fn print_summary(
    input: &Input,
    summary: &RunSummary,
    config: &PipelineConfig,
    recorded: Option<&flowtwin_viz::RecordingSummary>,
) -> anyhow::Result<()> {
    let fps = summary.frames as f64 / summary.wall_s.max(1e-9);
    let mut notes = String::new();
    if config.belt.is_none() {
        notes.push_str(" (no empty-belt profile: give --belt belt.toml)");
    }
    if summary.warnings > 0 {
        notes.push_str(&format!(", {} warnings", summary.warnings));
    }
    if summary.skipped > 0 {
        notes.push_str(&format!(", {} frames skipped", summary.skipped));
    }
    if summary.stopped_early {
        notes.push_str(" (stopped early)");
    }
    out!(
        "{}: {} frames in {:.2} s ({fps:.0} frames/s), {:.1} features/frame, {} triangles, belt travel {:.1} m, \
         volume {:.4} m³{notes}",
        input.name,
        summary.frames,
        summary.wall_s,
        summary.features as f64 / summary.frames.max(1) as f64,
        summary.triangles,
        summary.belt_travel_mm / 1000.0,
        summary.cumulative_volume_m3,
    );
    if let Some(sim) = &input.simulator {
        out!(
            "  simulator truth: volume {:.4} m³ over the same belt travel",
            sim.true_volume_between(0.0, summary.belt_travel_mm) * 1e-9
        );
    }
    if let Some(r) = recorded
        && let Some(path) = &r.save
    {
        let parts = match r.parts.len() {
            0 | 1 => String::new(),
            n => format!(
                " in {n} parts, {} to {}",
                path.display(),
                r.parts[n - 1].display()
            ),
        };
        out!(
            "  recording: {} ({:.1} MB{parts}, {} mesh chunks); open it with `rerun {}`",
            path.display(),
            r.file_bytes.unwrap_or(0) as f64 / 1e6,
            r.mesh_chunks,
            path.display()
        );
    }
    if let Some(r) = recorded
        && (r.live_frames_decimated > 0 || r.live_frames_lost > 0 || r.live_chunks_dropped > 0)
    {
        out!(
            "  live view: fell behind its viewers: debug layers left out of {} frames, {} frames \
             let go, {} chunks left out at the end for a stalled viewer (a recording has everything)",
            r.live_frames_decimated,
            r.live_frames_lost,
            r.live_chunks_dropped
        );
    }
    Ok(())
}
