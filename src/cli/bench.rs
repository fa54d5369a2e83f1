//! `flowtwin bench`: loads every frame into memory first (decoding and rendering are not timed), then
//! runs the image stage and the geometry over them on one thread and prints the per-frame medians. The
//! figures come from `flowtwin_eval::bench_frames`, as `flowtwin eval`'s Tables II and III.

use flowtwin_eval::{bench_frames, load_source};
use flowtwin_pipeline::PipelineConfig;

use super::input::InputArgs;
use super::options::{self, DetectorArgs, GeometryArgs};
use super::values;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub detector: DetectorArgs,
    #[command(flatten)]
    pub geometry: GeometryArgs,
    /// Empty-belt profile (belt.toml) for the cross-sections (simulated scenes: their own belt).
    #[arg(long, help_heading = "Geometry")]
    pub belt: Option<std::path::PathBuf>,
    /// Run the whole sequence this many times (medians over all runs).
    #[arg(long, default_value_t = 1, value_parser = values::at_least_one, help_heading = "Outputs")]
    pub repeat: usize,
    /// Print one JSON object (the fields in docs/formats.md).
    #[arg(long, help_heading = "Outputs")]
    pub json: bool,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let input = args.input.resolve()?;
    for w in &input.warnings {
        eprintln!("flowtwin bench: warning: {w}");
    }
    let mut config = PipelineConfig::new(
        args.detector.params(),
        args.geometry.params(),
        input.calibration.clone(),
    );
    config.belt = match &args.belt {
        Some(p) => Some(flowtwin_core::geometry::measure::BeltProfile::load(p)?),
        None => input.simulated_belt(),
    };
    // Everything into memory first (on every core: loading is not timed).
    let set = load_source(
        input.source.as_ref(),
        Some(config.calibration.roi),
        input.limit,
        options::workers(None),
    );
    for w in &set.warnings {
        eprintln!("flowtwin bench: warning: {}: {w}", input.name);
    }
    let run = bench_frames(&set, &config, args.repeat, |_| {})
        .map_err(|e| anyhow::anyhow!("{}: {e}", input.name))?;
    for w in &run.warnings {
        eprintln!("flowtwin bench: warning: {}: {w}", input.name);
    }
    let report = run.report(args.detector.method);
    if args.json {
        out!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        out!(
            "{} ({} frames, method {}): image stage {:.3} ms, geometry {:.3} ms, frame {:.3} ms median \
             ({:.0} frames/s on one core); {:.1} features and {:.1} skeleton px per frame, {} triangles \
             ({:.0}% below aspect 2, {:.1}% above 5)",
            input.name,
            report.frames,
            report.method,
            report.image_stage_ms,
            report.geometry_stage_ms,
            report.frame_ms,
            report.frames_per_s_one_core,
            report.features_per_frame,
            report.skeleton_px_per_frame,
            report.triangles,
            100.0 * report.mesh_share_below_2,
            100.0 * report.mesh_share_above_5,
        );
    }
    Ok(())
}
