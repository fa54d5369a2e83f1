//! `flowtwin tare`: learns the empty belt's cross-section from a recording of the empty belt and writes
//! `belt.toml`, which `flowtwin run --belt belt.toml` measures the load above.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use std::io::Write;

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_io::output::{OutputFile, OutputKind, PlannedOutput, check_outputs, describe};
use flowtwin_pipeline::PipelineConfig;
use flowtwin_pipeline::tare::{self, tare_source};

use super::input::InputArgs;
use super::options::{self, DetectorArgs};
use super::values;

#[derive(Debug, clap::Args)]
pub struct TareArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Where to write the empty-belt profile (belt.toml).
    #[arg(long, help_heading = "Outputs")]
    pub out: PathBuf,
    /// Spacing (mm) of the profile's points across the belt.
    #[arg(long, default_value_t = tare::DEFAULT_STEP_MM, value_parser = values::positive_mm, help_heading = "Outputs")]
    pub step: f64,
    /// Image-stage worker threads (default: the number of cores).
    #[arg(long, value_parser = values::at_least_one, help_heading = "Detector")]
    pub workers: Option<usize>,
    /// Print nothing but errors and the result line.
    #[arg(long, short, help_heading = "Outputs")]
    pub quiet: bool,
}

pub fn run(mut args: TareArgs) -> anyhow::Result<()> {
    // Without a recording the simulated empty belt is tared (not the default loaded scene).
    let is_dir = args
        .input
        .frames
        .as_deref()
        .is_some_and(|f| f.parse::<usize>().is_err() || std::path::Path::new(f).is_dir());
    if args.input.preset.is_none() && args.input.video.is_none() && !is_dir {
        args.input.preset = Some("empty-belt".into());
    }
    let input = args.input.resolve()?;
    for w in &input.warnings {
        eprintln!("flowtwin tare: warning: {w}");
    }
    let read: Vec<&std::path::Path> = input.files.iter().map(PathBuf::as_path).collect();
    check_outputs(
        &[PlannedOutput::new("--out", &args.out, OutputKind::Toml)],
        &read,
        input.dir.as_deref(),
    )?;
    // Locked and checked before the first frame; written in place only when the profile is whole.
    let mut out_file = OutputFile::create(&args.out)?;
    let mut config = PipelineConfig::new(
        args.detector.params(),
        GeometryParams::default(),
        input.calibration.clone(),
    );
    config.workers = options::workers(args.workers);
    config.limit = input.limit;
    let stop = AtomicBool::new(false);
    let outcome = tare_source(input.source.as_ref(), &config, args.step, &stop)
        .with_context(|| format!("{}: no empty-belt profile", input.name))?;
    if !args.quiet {
        for w in &outcome.warnings {
            eprintln!("flowtwin tare: warning: {w}");
        }
    }
    for w in &outcome.belt_warnings {
        eprintln!("flowtwin tare: warning: {w}");
    }
    out_file
        .write_all(outcome.belt.to_toml().as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {}", args.out.display(), describe(&e)))?;
    out_file.commit()?;
    let pts = outcome.belt.points();
    let (x0, x1) = (
        pts.first().map_or(f64::NAN, |p| p.x),
        pts.last().map_or(f64::NAN, |p| p.x),
    );
    let (y0, y1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.y), b.max(p.y))
        });
    out!(
        "{}: {} of {} frames of `{}` averaged ({}); belt x {x0:.1} … {x1:.1} mm ({:.1} mm wide, {} points every {} mm), y {y0:.2} … {y1:.2} mm",
        args.out.display(),
        outcome.frames_used,
        outcome.frames,
        input.name,
        args.detector.method,
        x1 - x0,
        pts.len(),
        args.step,
    );
    Ok(())
}
