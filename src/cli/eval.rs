//! `flowtwin eval --out DIR`: the paper's §V (Tables I–III, Figs. 9 and 11) on simulated scenes with fresh
//! seeds, the project's methods and their accuracy against the ground truth beside it; writes
//! `DIR/report.md`, `DIR/report.json`, the histogram PNGs and `DIR/report.rrd` (`flowtwin_eval::report`).
//! With `--family N`: N scenes drawn per setting of the simulator's family instead, each beside the
//! reference centroid (`flowtwin_eval::family`); writes `DIR/family.md`, `DIR/family.json` and the
//! drawn scenes as `DIR/scenes/SETTING-SEED.toml`.

use flowtwin_core::choice::Choice;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;

use flowtwin_core::image::stage::Method;
use flowtwin_eval::family::{FamilyPlan, evaluate_family};
use flowtwin_eval::report::{self, Condition, Plan, Reconstruction};
use flowtwin_eval::{EvalOptions, output};
use flowtwin_sim::family::Setting;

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
    /// Seed of the first scene; scene i of every condition uses BASE + i (default 7001; with
    /// --family 9001, seeds no parameter was tuned on).
    #[arg(long, value_name = "BASE", visible_alias = "seed")]
    pub seeds: Option<u64>,
    /// Instead of the paper's tables: draw N scenes per setting from the simulator's family
    /// (randomised stripe, light, sensor, material, belt and speed) and report each method beside a
    /// plain centroid of the same frames, the median and the worst decile over the scenes.
    #[arg(long, value_name = "N", value_parser = values::at_least_one)]
    pub family: Option<usize>,
    /// With --family: the settings to draw from (clean-low, clean-high, harsh-low, harsh-high).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "clean-low,clean-high,harsh-low,harsh-high"
    )]
    pub settings: Vec<String>,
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
    if let Some(n) = args.family {
        return run_family(&args, n);
    }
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
    plan.seed_base = args.seeds.unwrap_or(report::DEFAULT_SEED_BASE);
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

/// The first seed of `--family` unless `--seeds` says otherwise: above every seed the presets, the
/// tests and the paper's tables use, so no parameter was chosen on these scenes.
const FAMILY_SEED_BASE: u64 = 9001;

fn run_family(args: &EvalArgs, scenes: usize) -> anyhow::Result<()> {
    let settings = args
        .settings
        .iter()
        .map(|s| {
            Setting::named(s.trim()).with_context(|| {
                format!(
                    "--settings {s}: unknown setting (clean-low, clean-high, harsh-low, harsh-high)"
                )
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let methods = if args.method.is_empty() {
        vec![Method::default()]
    } else {
        args.method.clone()
    };
    let mut geometry = *GEOMETRY;
    geometry.interpolation.z_d = args.zd;
    geometry.interpolation.c_f = args.cf;
    let plan = FamilyPlan {
        settings,
        methods: methods.iter().map(|m| args.image.params(*m)).collect(),
        geometry,
        scenes,
        seed: args.seeds.unwrap_or(FAMILY_SEED_BASE),
        frames: args.frames,
        options: EvalOptions::default(),
    };
    let scene_dir = args.out.join("scenes");
    std::fs::create_dir_all(&scene_dir)
        .with_context(|| format!("{}: cannot create the directory", scene_dir.display()))?;
    let started = Instant::now();
    let mut written = Ok(());
    let report = evaluate_family(&plan, |drawn, scene| {
        let file = scene_dir.join(format!("{}.toml", scene.name));
        if written.is_ok() {
            written = std::fs::write(&file, scene.to_toml())
                .with_context(|| format!("{}: cannot write the drawn scene", file.display()));
        }
        if let Some(e) = &drawn.error {
            eprintln!(
                "flowtwin eval: {} {}: not measured: {e}",
                scene.name, drawn.method
            );
        } else if !args.quiet {
            eprintln!(
                "flowtwin eval: {} {}: rows {:.3} mm ({:.2}x the reference centroid's {:.3}), dense line {:.3} mm ({:.2}x), volume {:+.2} %, triangles <2 {:.1} %",
                scene.name,
                drawn.method,
                drawn.rows_mm,
                drawn.rows_ratio,
                drawn.reference_mm,
                drawn.dense_mm,
                drawn.dense_ratio,
                drawn.volume_pct,
                100.0 * drawn.below_2
            );
        }
    });
    written?;
    let md = args.out.join("family.md");
    let json = args.out.join("family.json");
    let text = format!(
        "### `flowtwin eval --family {scenes}`: scenes drawn from the simulator's family\n\nMade by `{}` in {:.0} s.\n\n{}",
        command_line(),
        started.elapsed().as_secs_f64(),
        report.markdown()
    );
    std::fs::write(&md, text).with_context(|| format!("{}: cannot write", md.display()))?;
    let body = serde_json::to_string_pretty(&report)
        .with_context(|| format!("{}: cannot serialise the report", json.display()))?;
    std::fs::write(&json, body).with_context(|| format!("{}: cannot write", json.display()))?;
    out!(
        "flowtwin eval: {} settings × {} methods × {} scenes in {:.1} s; wrote {}, {} and {}",
        plan.settings.len(),
        plan.methods.len(),
        scenes,
        started.elapsed().as_secs_f64(),
        md.display(),
        json.display(),
        scene_dir.display()
    );
    Ok(())
}
