//! `flowtwin run`: the main job — input → reconstruction → outputs. With no input it runs the
//! simulator's default preset.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;

use flowtwin::geometry::export::{self, MetricsWriter};
use flowtwin::geometry::measure::BeltProfile;
use flowtwin::pipeline::{self, Flow, PipelineConfig};
use flowtwin::sim::Simulator;
use flowtwin::tare;
use flowtwin::viz::{Interrupt, Layer, Layers, Recorder, RecorderOptions, SceneInfo};

use super::common::{DetectorArgs, GeometryArgs, InputArgs};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub detector: DetectorArgs,
    #[command(flatten)]
    pub geometry: GeometryArgs,
    /// Empty-belt profile (belt.toml from `flowtwin tare`) for cross-sections and volume; simulated
    /// scenes use their own belt when it is not given.
    #[arg(long)]
    pub belt: Option<PathBuf>,
    /// Bulk density (kg/m³) for mass flow, e.g. 1600 for gravel.
    #[arg(long, allow_negative_numbers = true)]
    pub density: Option<f64>,
    /// Write one CSV row of metrics per frame to this file.
    #[arg(long)]
    pub metrics: Option<PathBuf>,
    /// Write every feature point (frame,u,v,x_mm,y_mm) to this CSV file.
    #[arg(long)]
    pub features: Option<PathBuf>,
    /// Write the reconstructed surface at the end: .ply (binary, coloured) or .obj.
    #[arg(long)]
    pub export_mesh: Option<PathBuf>,
    /// Image-stage worker threads (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Play the input at its capture rate (frame k after t_k − t_0 s), as a live camera delivers it.
    #[arg(long)]
    pub realtime: bool,
    /// Save the Rerun recording here (default: recordings/<name>.rrd).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Do not save a recording (live viewing only, or no Rerun output at all).
    #[arg(long, conflicts_with = "save")]
    pub no_save: bool,
    /// Spawn a Rerun viewer (the `rerun` program on PATH) and stream to it live.
    #[arg(long)]
    pub spawn: bool,
    /// Stream live to a Rerun viewer at this URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    pub connect: Option<String>,
    /// Serve the recording over gRPC; viewers connect with `rerun --connect`.
    #[arg(long)]
    pub serve: bool,
    /// Debug layers to record: roi, binary, skeleton, features, polyline, profiles, interpolated, mesh,
    /// metrics, log, or all / default / none; `-name` removes one (default: all but binary).
    #[arg(long, default_value = "default")]
    pub layers: Layers,
    /// Log the ROI image (and the binary one) on every N-th frame.
    #[arg(long, default_value_t = 10)]
    pub image_every: usize,
    /// Length of the conveyor from the scanner to the discharge (m): mesh chunks past it are cleared.
    #[arg(long, default_value_t = 10.0)]
    pub conveyor_m: f64,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The belt of a simulated scene, tared as `flowtwin eval` does ([`tare::tare_simulated`]): on an empty
/// recording of the same conveyor (the scene's own belt, flat or troughed; another seed).
fn tare_simulated_belt(
    sim: &Simulator,
    config: &PipelineConfig,
    quiet: bool,
) -> Option<BeltProfile> {
    match tare::tare_simulated(sim, config, tare::DEFAULT_STEP_MM) {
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

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let input = args.input.resolve()?;
    let image = args.detector.params()?;
    let geometry = args.geometry.params()?;
    if let Some(d) = args.density {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--density {d}: must be a positive number of kg/m³"
        );
    }
    let belt = args.belt.as_deref().map(BeltProfile::load).transpose()?;
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
        .max(1);
    anyhow::ensure!(args.image_every >= 1, "--image-every 0: must be at least 1");
    anyhow::ensure!(
        args.conveyor_m.is_finite() && args.conveyor_m > 0.0,
        "--conveyor-m {}: must be a positive number of metres",
        args.conveyor_m
    );
    let mut rec_opts = RecorderOptions::new(input.name.clone());
    rec_opts.save = match (&args.save, args.no_save) {
        (Some(p), _) => Some(p.clone()),
        (None, false) => Some(RecorderOptions::default_save_path(&input.name)),
        (None, true) => None,
    };
    rec_opts.spawn = args.spawn;
    rec_opts.connect = args.connect.clone();
    rec_opts.serve = args.serve;
    rec_opts.layers = args.layers;
    rec_opts.image_every = args.image_every;
    rec_opts.conveyor_length_mm = args.conveyor_m * 1000.0;
    let recording =
        rec_opts.save.is_some() || rec_opts.spawn || rec_opts.connect.is_some() || rec_opts.serve;
    let mut image = image;
    image.keep_binary = recording && args.layers.contains(Layer::Binary);
    let config = PipelineConfig {
        image,
        geometry,
        calibration: input.calibration.clone(),
        belt,
        bulk_density_kg_m3: args.density,
        image_every: if recording && args.layers.contains(Layer::Roi) {
            args.image_every
        } else {
            0
        },
        keep_skeleton: recording && args.layers.contains(Layer::Skeleton),
        workers,
        limit: input.limit,
        realtime: args.realtime,
    };
    let mut config = config;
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
    // What the input's index said (skipped frames.csv rows, …): on the console and in the log.
    let warn_outside = |recorder: &mut Option<Recorder>, frame: u64, w: &str| {
        eprintln!("flowtwin run: warning: {w}");
        if let Some(rec) = recorder.as_mut()
            && let Err(e) = rec.log_warning(frame, w)
        {
            eprintln!("flowtwin run: warning: recording: {e}");
        }
    };
    for w in &input.warnings {
        warn_outside(&mut recorder, 0, w);
    }

    let mut metrics = args
        .metrics
        .as_deref()
        .map(MetricsWriter::create)
        .transpose()?;
    let mut features = match &args.features {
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

    // Ctrl-C (or SIGTERM) stops the input; the frames already read are still written and the
    // recording is finished. A second one exits at once.
    let interrupt = Interrupt::install().unwrap_or_else(|e| {
        eprintln!("flowtwin run: warning: Ctrl-C will not finish the recording cleanly: {e}");
        Interrupt::never()
    });

    let total = input
        .source
        .len()
        .map(|n| input.limit.map_or(n, |l| l.min(n)))
        .or(input.limit)
        .map_or_else(|| "?".to_string(), |n| n.to_string());
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut io_error: Option<anyhow::Error> = None;
    let (summary, recon) = pipeline::run(&input.source, &config, interrupt.flag(), |out| {
        for w in &out.warnings {
            eprintln!("flowtwin run: warning: {w}");
        }
        if let Some(rec) = recorder.as_mut()
            && let Err(e) = rec.log_frame(&out)
        {
            io_error = Some(anyhow::anyhow!("recording: {e}"));
            return Flow::Stop;
        }
        if let Some(m) = metrics.as_mut()
            && let Err(e) = m.write(&out.metrics)
        {
            io_error = Some(anyhow::anyhow!("--metrics: cannot write: {e}"));
            return Flow::Stop;
        }
        if let Some((path, w)) = features.as_mut() {
            let cal = &config.calibration;
            for p in &out.features_px {
                let (u, v) = (p.u as f64 + cal.roi.x as f64, p.v as f64 + cal.roi.y as f64);
                let (x, y) = cal.pixel_to_plane(u, v).unwrap_or((f64::NAN, f64::NAN));
                if let Err(e) = writeln!(w, "{},{u:.3},{v:.3},{x:.3},{y:.3}", out.index) {
                    io_error = Some(anyhow::anyhow!("{}: cannot write: {e}", path.display()));
                    return Flow::Stop;
                }
            }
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
    })?;
    if !args.quiet {
        eprintln!();
    }
    let last_frame = summary.frames.saturating_sub(1) as u64;
    for w in &summary.closing_warnings {
        warn_outside(&mut recorder, last_frame, w);
    }
    if interrupt.is_set() {
        warn_outside(
            &mut recorder,
            last_frame,
            &format!(
                "interrupted after {} frames: the recording, metrics and mesh hold the frames processed so far",
                summary.frames
            ),
        );
    }
    // Whatever happened above, what was recorded is flushed and kept.
    if let Some(m) = metrics.as_mut() {
        m.flush().context("--metrics: cannot flush")?;
    }
    if let Some((path, w)) = features.as_mut() {
        w.flush()
            .with_context(|| format!("{}: cannot flush", path.display()))?;
    }
    if let Some(path) = &args.export_mesh {
        export::export_mesh(path, &recon.surface().to_mesh())?;
    }
    let recorded = recorder.map(|r| r.finish()).transpose()?;
    if let Some(e) = io_error {
        return Err(e);
    }
    let fps = summary.frames as f64 / summary.wall_s.max(1e-9);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{}: {} frames in {:.2} s ({fps:.0} frames/s), {:.1} features/frame, {} triangles, belt travel {:.1} m, \
             volume {:.4} m³{}{}{}",
            input.name,
            summary.frames,
            summary.wall_s,
            summary.features as f64 / summary.frames.max(1) as f64,
            summary.triangles,
            summary.belt_travel_mm / 1000.0,
            summary.cumulative_volume_m3,
            if config.belt.is_none() {
                " (no empty-belt profile: give --belt belt.toml)"
            } else {
                ""
            },
            if summary.warnings > 0 {
                format!(", {} warnings", summary.warnings)
            } else {
                String::new()
            },
            if summary.stopped_early {
                " (stopped early)"
            } else {
                ""
            },
        );
        if let Some(sim) = &input.simulator {
            println!(
                "  simulator truth: volume {:.4} m³ over the same belt travel",
                sim.true_volume_between(0.0, summary.belt_travel_mm) * 1e-9
            );
        }
        if let Some(r) = &recorded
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
    Ok(())
}
