//! `flowtwin run`: the main job — input → reconstruction → outputs. With no input it runs the
//! simulator's default preset.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;

use flowtwin::geometry::export::{self, MetricsWriter};
use flowtwin::geometry::measure::BeltProfile;
use flowtwin::image::stage::Method;
use flowtwin::pipeline::{self, Flow, PipelineConfig};

use super::common::{GeometryArgs, ImageArgs, InputArgs};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Feature detector: paper (Algorithm 1), harris, fast, simplify or subpixel.
    #[arg(long, value_enum, default_value_t = Method::Paper)]
    pub method: Method,
    #[command(flatten)]
    pub image: ImageArgs,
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
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let input = args.input.resolve()?;
    for w in &input.warnings {
        eprintln!("flowtwin run: warning: {w}");
    }
    let image = args.image.params(args.method)?;
    let geometry = args.geometry.params()?;
    if let Some(d) = args.density {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--density {d}: must be a positive number of kg/m³"
        );
    }
    let belt = match &args.belt {
        Some(p) => Some(BeltProfile::load(p)?),
        None => input.simulated_belt(),
    };
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
        .max(1);
    let config = PipelineConfig {
        image,
        geometry,
        calibration: input.calibration.clone(),
        belt,
        bulk_density_kg_m3: args.density,
        image_every: 0,
        keep_skeleton: false,
        workers,
        limit: None,
    };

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

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second Ctrl-C while finishing kills the process the usual way.
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nflowtwin run: stopping: finishing the frames already read…");
        });
    }

    let total = input.source.len();
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut io_error: Option<anyhow::Error> = None;
    let (summary, recon) = pipeline::run(&input.source, &config, &stop, |out| {
        for w in &out.warnings {
            eprintln!("flowtwin run: warning: {w}");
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
                "  simulator truth: volume {:.4} m³ over the whole scene",
                sim.total_volume_mm3() * 1e-9
            );
        }
    }
    Ok(())
}
