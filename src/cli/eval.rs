//! `flowtwin eval --out DIR`: the paper's §V (Tables I–III, Figs. 9 and 11) on simulated scenes with fresh
//! seeds, the project's methods and their accuracy against the ground truth beside it; writes
//! `DIR/report.md`, `DIR/report.json`, the histogram PNGs and `DIR/report.rrd` (`flowtwin_eval::report`).

use flowtwin_core::choice::Choice;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;

use flowtwin_core::image::stage::Method;
use flowtwin_eval::output;
use flowtwin_eval::report::{self, Condition, Plan, Reconstruction};

use super::options::GEOMETRY;
use super::options::ImageArgs;
use super::values;

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Directory for report.md, report.json, the PNG histograms and report.rrd (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Simulated scenes per condition (the paper used ten videos; default 10, with --quick 2).
    #[arg(long, value_parser = values::at_least_one)]
    pub scenes: Option<usize>,
    /// Frames per scene (default: the preset's 300; with --quick 60).
    #[arg(long, value_parser = values::at_least_one)]
    pub frames: Option<usize>,
    /// A small run: 2 scenes of 60 frames per condition (unless --scenes / --frames say otherwise).
    #[arg(long)]
    pub quick: bool,
    /// Seed of the first scene; scene i of every condition uses BASE + i.
    #[arg(long, value_name = "BASE", default_value_t = report::DEFAULT_SEED_BASE)]
    pub seeds: u64,
    /// Conditions to run: low-speed (1.2 m/s, Table II, Fig. 9) and/or high-speed (6 m/s, Table III, Fig. 11).
    #[arg(long, value_delimiter = ',', default_value = "low-speed,high-speed")]
    pub conditions: Vec<String>,
    /// Feature detector(s) for Table I and the reconstructions; repeat or separate by commas (default: all).
    #[arg(long, value_parser = super::values::choice::<Method>(), value_delimiter = ',')]
    pub method: Vec<Method>,
    /// Interpolation: the largest distance (mm) between rows before rows are inserted (paper: z_d = 20).
    #[arg(long, default_value_t = GEOMETRY.interpolation.z_d, allow_negative_numbers = true, value_parser = values::positive_mm)]
    pub zd: f64,
    /// Interpolation: interpolated points closer than this (mm) are merged (paper: c_f = 10).
    #[arg(long, default_value_t = GEOMETRY.interpolation.c_f, allow_negative_numbers = true, value_parser = values::mm)]
    pub cf: f64,
    /// Threads that render the scenes and tare the belt (default: the number of cores; timing uses one).
    #[arg(long, value_parser = values::at_least_one)]
    pub workers: Option<usize>,
    /// Also rewrite the results block of this Markdown file (between the `flowtwin eval` markers;
    /// appended if absent), e.g. docs/accuracy.md.
    #[arg(long, value_name = "FILE.md", visible_alias = "readme")]
    pub markdown: Option<PathBuf>,
    /// No progress lines.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub image: ImageArgs,
}

/// The command line as typed, with the program called `flowtwin`.
fn command_line() -> String {
    std::iter::once("flowtwin".to_string())
        .chain(std::env::args().skip(1))
        .map(|a| {
            if a.is_empty() || a.contains(char::is_whitespace) {
                format!("'{a}'")
            } else {
                a
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let mut plan = if args.quick {
        Plan::quick()
    } else {
        Plan::full()
    };
    if let Some(n) = args.scenes {
        plan.scenes = n;
    }
    if args.frames.is_some() {
        plan.frames = args.frames;
    }
    plan.seed_base = args.seeds;
    plan.conditions = args
        .conditions
        .iter()
        .map(|c| {
            Condition::named(c.trim()).with_context(|| {
                format!("--conditions {c}: unknown condition (low-speed, high-speed)")
            })
        })
        .collect::<anyhow::Result<_>>()?;
    if !args.method.is_empty() {
        plan.methods = Method::ALL
            .iter()
            .copied()
            .filter(|m| args.method.contains(m))
            .collect();
        plan.reconstructions = Reconstruction::standard(&plan.methods);
    }
    // The method is set per use; the other image options apply to every method.
    plan.image = args.image.params(Method::Paper);
    plan.z_d_mm = args.zd;
    plan.c_f_mm = args.cf;
    if let Some(w) = args.workers {
        plan.workers = w;
    }
    let command = command_line();
    let started = Instant::now();
    let quiet = args.quiet;
    let report = report::run(&plan, &command, |line| {
        if !quiet {
            eprintln!("flowtwin eval: {line}");
        }
    })?;
    let written = output::write_all(&report, &args.out, args.markdown.as_deref())?;
    if !quiet {
        for w in report.conditions.iter().flat_map(|c| &c.warnings).take(10) {
            eprintln!("flowtwin eval: warning: {w}");
        }
    }
    out!(
        "flowtwin eval: {} conditions × {} scenes in {:.1} s (evaluation {:.1} s); wrote {}",
        report.conditions.len(),
        plan.scenes,
        started.elapsed().as_secs_f64(),
        report.wall_s,
        written
            .files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
