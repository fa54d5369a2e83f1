//! `flowtwin run`: the main job — input → reconstruction → outputs. With no input it runs the
//! simulator's default preset.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;

use flowtwin::geometry::calibration::Calibration;
use flowtwin::geometry::measure::BeltProfile;
use flowtwin::io::export::{self, MetricsWriter};
use flowtwin::pipeline::{self, Flow, FrameOutput, PipelineConfig, RunSummary};
use flowtwin::sim::Simulator;
use flowtwin::viz::{Interrupt, Layer, Layers, Recorder, RecorderOptions, SceneInfo};

use super::input::{Input, InputArgs};
use super::options::{self, DetectorArgs, GeometryArgs};
use super::values;

const EXAMPLES: &str = "\
Examples:
  flowtwin run                                    the simulated low-speed conveyor, saved to recordings/low-speed.rrd
  flowtwin run --preset high-speed --spawn        6 m/s, streamed live to a Rerun viewer
  flowtwin run --frames DIR --belt belt.toml --metrics m.csv
  flowtwin run --video rtsp://cam/stream --calib calibration.toml --speed 2.0 --serve";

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
    /// Stream live to a Rerun viewer at this URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", help_heading = "Viewer")]
    pub connect: Option<String>,
    /// Serve the recording over gRPC; viewers connect with `rerun --connect`.
    #[arg(long, help_heading = "Viewer")]
    pub serve: bool,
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
    #[arg(long, default_value_t = 10, value_parser = values::at_least_one, help_heading = "Viewer", hide_short_help = true)]
    pub image_every: usize,
    /// Length of the conveyor from the scanner to the discharge (m): mesh chunks past it are cleared.
    #[arg(long, default_value_t = 10.0, value_parser = values::metres, help_heading = "Viewer", hide_short_help = true)]
    pub conveyor_m: f64,
}

impl RunArgs {
    fn recorder_options(&self, name: &str) -> RecorderOptions {
        let mut o = RecorderOptions::new(name);
        o.save = match (&self.save, self.no_save) {
            (Some(p), _) => Some(p.clone()),
            (None, false) => Some(RecorderOptions::default_save_path(name)),
            (None, true) => None,
        };
        o.spawn = self.spawn;
        o.connect = self.connect.clone();
        o.serve = self.serve;
        o.layers = self.layers;
        o.image_every = self.image_every;
        o.conveyor_length_mm = self.conveyor_m * 1000.0;
        o
    }

    /// The pipeline's settings; `recording`: whether the debug layers are wanted at all.
    fn pipeline_config(&self, input: &Input, recording: bool) -> anyhow::Result<PipelineConfig> {
        let wants = |layer| recording && self.layers.contains(layer);
        let mut image = self.detector.params();
        image.keep_binary = wants(Layer::Binary);
        let mut config =
            PipelineConfig::new(image, self.geometry.params(), input.calibration.clone());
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

/// The belt of a simulated scene, tared as `flowtwin eval` does: on an empty recording of the same
/// conveyor (the scene's own belt, flat or troughed; another seed).
fn tare_simulated_belt(
    sim: &Simulator,
    config: &PipelineConfig,
    quiet: bool,
) -> Option<BeltProfile> {
    let step = flowtwin::tare::DEFAULT_STEP_MM;
    match flowtwin::sim::tare::tare_simulated(sim, config, step) {
        Ok(t) => {
            if !quiet {
                eprintln!(
                    "flowtwin run: belt tared on the simulated empty belt ({} frames)",
                    t.frames_used
                );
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

/// The CSV files written frame by frame (`--metrics`, `--features`).
struct CsvOutputs {
    metrics: Option<MetricsWriter<std::io::BufWriter<std::fs::File>>>,
    features: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
}

impl CsvOutputs {
    fn create(args: &RunArgs) -> anyhow::Result<CsvOutputs> {
        let metrics = args
            .metrics
            .as_deref()
            .map(MetricsWriter::create)
            .transpose()?;
        let features = match &args.features {
            Some(p) => {
                let f = std::fs::File::create(p)
                    .with_context(|| format!("{}: cannot create", p.display()))?;
                let mut w = std::io::BufWriter::new(f);
                writeln!(w, "frame,u,v,x_mm,y_mm")
                    .with_context(|| format!("{}: cannot write", p.display()))?;
                Some((p.clone(), w))
            }
            None => None,
        };
        Ok(CsvOutputs { metrics, features })
    }

    fn write(&mut self, out: &FrameOutput, cal: &Calibration) -> anyhow::Result<()> {
        if let Some(m) = self.metrics.as_mut() {
            m.write(&out.metrics).context("--metrics: cannot write")?;
        }
        if let Some((path, w)) = self.features.as_mut() {
            for p in &out.features_px {
                let (u, v) = (p.u as f64 + cal.roi.x as f64, p.v as f64 + cal.roi.y as f64);
                let (x, y) = cal.pixel_to_plane(u, v).unwrap_or((f64::NAN, f64::NAN));
                writeln!(w, "{},{u:.3},{v:.3},{x:.3},{y:.3}", out.index)
                    .with_context(|| format!("{}: cannot write", path.display()))?;
            }
        }
        Ok(())
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        if let Some(m) = self.metrics.as_mut() {
            m.flush().context("--metrics: cannot flush")?;
        }
        if let Some((path, w)) = self.features.as_mut() {
            w.flush()
                .with_context(|| format!("{}: cannot flush", path.display()))?;
        }
        Ok(())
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

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let input = args.input.resolve()?;
    let rec_opts = args.recorder_options(&input.name);
    let recording =
        rec_opts.save.is_some() || rec_opts.spawn || rec_opts.connect.is_some() || rec_opts.serve;
    let mut config = args.pipeline_config(&input, recording)?;
    if config.belt.is_none()
        && let Some(sim) = &input.simulator
    {
        // A simulated scene is measured as a user would: above a tare of the simulated empty belt,
        // same camera and method (the image stage's bias cancels as it does on a real belt).
        config.belt = tare_simulated_belt(sim, &config, args.quiet);
    }
    let mut recorder = if recording {
        let rec = Recorder::new(&rec_opts, &SceneInfo::from_calibration(&config.calibration))?;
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
    let mut csv = CsvOutputs::create(&args)?;

    // Ctrl-C (or SIGTERM) stops the input; the frames already read are still written and the
    // recording is finished. A second one exits at once.
    let interrupt = Interrupt::install().unwrap_or_else(|e| {
        eprintln!("flowtwin run: warning: Ctrl-C will not finish the recording cleanly: {e}");
        Interrupt::never()
    });
    let total = input
        .source
        .frame_count()
        .map(|n| input.limit.map_or(n, |l| l.min(n)))
        .or(input.limit)
        .map_or_else(|| "?".to_string(), |n| n.to_string());
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut io_error: Option<anyhow::Error> = None;
    let (summary, recon) = pipeline::run(
        input.source.as_ref(),
        &config,
        interrupt.flag(),
        |out| {
            for w in &out.warnings {
                eprintln!("flowtwin run: warning: {w}");
            }
            if let Some(rec) = recorder.as_mut()
                && let Err(e) = rec.log_frame(&out)
            {
                io_error = Some(anyhow::anyhow!("recording: {e}"));
                return Flow::Stop;
            }
            if let Err(e) = csv.write(&out, &config.calibration) {
                io_error = Some(e);
                return Flow::Stop;
            }
            if !args.quiet && last_progress.elapsed().as_secs_f64() >= 1.0 {
                last_progress = Instant::now();
                let done = out.index + 1;
                let fps = done as f64 / started.elapsed().as_secs_f64();
                eprint!(
                    "\rflowtwin run: frame {done}/{total}  {fps:.0} frames/s  {} features  volume {:.4} m³   ",
                    out.features_px.len(),
                    out.metrics.cumulative_volume_m3
                );
            }
            Flow::Continue
        },
    )?;
    if !args.quiet {
        eprintln!();
    }
    let last_frame = summary.frames.saturating_sub(1) as u64;
    for w in &summary.closing_warnings {
        warn_outside(&mut recorder, last_frame, w);
    }
    if interrupt.is_set() {
        let w = format!(
            "interrupted after {} frames: the recording, metrics and mesh hold the frames processed so far",
            summary.frames
        );
        warn_outside(&mut recorder, last_frame, &w);
    }
    // Whatever happened above, what was recorded is flushed and kept.
    csv.flush()?;
    if let Some(path) = &args.export_mesh {
        export::export_mesh(path, &recon.surface().to_mesh())?;
    }
    let recorded = recorder.map(|r| r.finish()).transpose()?;
    if let Some(e) = io_error {
        return Err(e);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&input, &summary, &config, recorded.as_ref());
    }
    Ok(())
}

fn print_summary(
    input: &Input,
    summary: &RunSummary,
    config: &PipelineConfig,
    recorded: Option<&flowtwin::viz::RecordingSummary>,
) {
    let fps = summary.frames as f64 / summary.wall_s.max(1e-9);
    let mut notes = String::new();
    if config.belt.is_none() {
        notes.push_str(" (no empty-belt profile: give --belt belt.toml)");
    }
    if summary.warnings > 0 {
        notes.push_str(&format!(", {} warnings", summary.warnings));
    }
    if summary.stopped_early {
        notes.push_str(" (stopped early)");
    }
    println!(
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
        println!(
            "  simulator truth: volume {:.4} m³ over the same belt travel",
            sim.true_volume_between(0.0, summary.belt_travel_mm) * 1e-9
        );
    }
    if let Some(r) = recorded
        && let Some(path) = &r.save
    {
        println!(
            "  recording: {} ({:.1} MB, {} mesh chunks); open it with `rerun {}`",
            path.display(),
            r.file_bytes.unwrap_or(0) as f64 / 1e6,
            r.mesh_chunks,
            path.display()
        );
    }
}
