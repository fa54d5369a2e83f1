//! `flowtwin eval`: the paper's §V on simulated scenes with fresh seeds, ten per condition as the
//! paper used ten videos, with the project's own methods beside the paper's.
//!
//! Per condition (`low-speed`, 1.2 m/s, Table II and Fig. 9; `high-speed`, 6 m/s, Table III and Fig. 11) and
//! scene (seed `seed_base + i`), the frames are rendered into memory once, then
//! - Table I: every feature method over every frame, [`super::features::feature_table`] (what
//!   `flowtwin features` runs);
//! - every [`Reconstruction`] (a feature method and a geometry: the paper's or the project's) through
//!   [`super::bench::bench_frames`] (what `flowtwin bench` runs: one thread, each stage of each frame timed),
//!   whose per-frame outputs feed [`super::accuracy::Accumulator`] (the comparison with the simulator's
//!   truth, as `evaluate` makes it), above a belt tared from the simulated empty belt as a user would
//!   ([`super::accuracy::tare_simulated`]).
//!
//! So the counts of the report are those of `flowtwin features` and `flowtwin bench` on the same frames,
//! and its accuracy figures those of the accuracy tests' `evaluate` (`crates/eval/tests/accuracy.rs`).

use std::collections::HashMap;
use std::sync::Arc;

use serde::Serialize;

pub use super::plan::{
    Condition, DEFAULT_SEED_BASE, GeometryKind, Plan, Reconstruction, ReportError,
};

use super::accuracy::{
    Accumulator, AccuracyReport, EvalError, Paired, SquaredError, VolumeError, tare_simulated,
};
use super::bench::{BenchError, BenchReport, bench_frames};
use super::features::{MethodRow, feature_table};
use super::frameset::load_source;
use super::machine::Machine;
use super::paper::{self, ReconstructionRow};
use super::stats::{Stat, median};
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::quality::HISTOGRAM_EDGES;
use flowtwin_core::image::preprocess::{RoiView, grayscale};
use flowtwin_core::image::stage::{CentreLine, ImageParams, LineSource, Method};
use flowtwin_pipeline::PipelineConfig;
use flowtwin_sim::{SceneConfig, SimError, Simulator};

/// The report's format tag.
pub const FORMAT: &str = "flowtwin-eval/1";

/// One reconstruction on one scene.
#[derive(Debug, Clone, Serialize)]
pub struct SceneResult {
    pub seed: u64,
    /// `flowtwin bench`'s object for this scene and reconstruction.
    pub bench: BenchReport,
    /// Interpolated rows (planes) over the scene.
    pub interpolated_rows: usize,
    /// Aspect-ratio counts per bin of [`HISTOGRAM_EDGES`].
    pub histogram: Vec<usize>,
    pub accuracy: AccuracyReport,
    /// The per-frame image-stage and geometry times (ms) and their sums, for the pooled medians.
    #[serde(skip)]
    pub frame_ms: Vec<f64>,
    #[serde(skip)]
    pub image_ms: Vec<f64>,
    #[serde(skip)]
    pub geometry_ms: Vec<f64>,
}

/// One reconstruction over all scenes of a condition.
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructionSummary {
    pub scenes: usize,
    /// Frames per scene.
    pub frames: Stat,
    /// Processing time per frame (image stage + geometry), ms: mean ± std over the scenes' means.
    pub time_ms: Stat,
    /// Medians over all frames of all scenes, ms.
    pub time_median_ms: f64,
    pub image_median_ms: f64,
    pub geometry_median_ms: f64,
    /// Per scene (totals over its frames), mean ± std over the scenes: the paper's Table II/III items.
    pub features: Stat,
    pub interpolated: Stat,
    pub triangles: Stat,
    /// The same per frame, over all frames.
    pub features_per_frame: f64,
    pub interpolated_per_frame: f64,
    /// Points per interpolated row.
    pub interpolated_per_row: f64,
    pub triangles_per_frame: f64,
    /// Aspect-ratio counts over all scenes, and the shares below 2 and above 5.
    pub histogram: Vec<usize>,
    pub triangles_total: usize,
    pub below_2: f64,
    pub above_5: f64,
    /// The paper's published time for this method (or for Algorithm 1) over ours.
    pub paper_time_ms: f64,
    pub speedup: f64,
    /// The same over our median (steadier on a shared machine).
    pub speedup_median: f64,
    /// Accuracy, squared errors pooled over the scenes (mm).
    pub rows_rmse_mm: f64,
    pub rows_whole_belt_rmse_mm: f64,
    /// The feature points themselves (not the polyline between them).
    pub at_points_rmse_mm: f64,
    pub dense_rows_rmse_mm: f64,
    /// The reference centroid of the same frames where it and the dense line read the line
    /// ([`crate::Paired`]), and the rows' and dense line's RMSE over it at the same samples.
    pub reference_rmse_mm: f64,
    pub rows_ratio: f64,
    pub dense_ratio: f64,
    pub between_rmse_mm: f64,
    pub floor_rmse_mm: f64,
    pub between_ratio: f64,
    /// Volume error over each scene's pass, %: mean ± std over the scenes, and the largest |error|.
    pub volume_error_pct: Stat,
    pub volume_error_max_abs_pct: f64,
    pub mesh_volume_error_pct: Stat,
}

/// One reconstruction of a condition: the summary and the scenes.
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructionResult {
    pub reconstruction: Reconstruction,
    pub summary: ReconstructionSummary,
    pub scenes: Vec<SceneResult>,
}

/// Everything measured under one condition.
#[derive(Debug, Clone, Serialize)]
pub struct ConditionResult {
    pub condition: Condition,
    /// The scenes evaluated (a scene that failed is left out with a warning).
    pub seeds: Vec<u64>,
    pub frames_per_scene: usize,
    /// Table I over all frames of all scenes.
    pub table1: Vec<MethodRow>,
    /// Table I per scene (`table1_per_scene[i][m]`), for the recording.
    pub table1_per_scene: Vec<Vec<MethodRow>>,
    pub reconstructions: Vec<ReconstructionResult>,
    pub warnings: Vec<String>,
}

/// The whole report (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub format: &'static str,
    /// The command line that made it.
    pub command: String,
    pub machine: Machine,
    pub plan: Plan,
    /// Wall time of the evaluation (rendering, every method, accuracy; not the outputs), s.
    pub wall_s: f64,
    /// Bin edges of the histograms (the last is +∞, written as `null`).
    pub histogram_edges: Vec<f64>,
    pub conditions: Vec<ConditionResult>,
    pub paper: PaperFigures,
}

/// The paper's published numbers, as used.
#[derive(Debug, Clone, Serialize)]
pub struct PaperFigures {
    pub machine: &'static str,
    pub table1_frames: usize,
    pub table1: [paper::Table1Row; 3],
    pub table2: [ReconstructionRow; 2],
    pub table3: [ReconstructionRow; 2],
}

impl Report {
    pub fn condition(&self, preset: &str) -> Option<&ConditionResult> {
        self.conditions
            .iter()
            .find(|c| c.condition.preset == preset)
    }
}

impl ConditionResult {
    pub fn reconstruction(&self, name: &str) -> Option<&ReconstructionResult> {
        self.reconstructions
            .iter()
            .find(|r| r.reconstruction.name == name)
    }
}

/// Runs the plan. `progress` gets one line per scene (for a progress display); `command` is recorded.
pub fn run(
    plan: &Plan,
    command: &str,
    mut progress: impl FnMut(&str),
) -> Result<Report, ReportError> {
    plan.check()?;
    let machine = Machine::detect();
    let started = std::time::Instant::now();
    let mut conditions = Vec::new();
    for condition in &plan.conditions {
        conditions.push(run_condition(plan, condition, &mut progress)?);
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut machine = machine;
    machine.load_after = super::machine::load_average();
    Ok(Report {
        format: FORMAT,
        command: command.to_string(),
        machine,
        plan: plan.clone(),
        wall_s,
        histogram_edges: HISTOGRAM_EDGES.to_vec(),
        conditions,
        paper: PaperFigures {
            machine: paper::MACHINE,
            table1_frames: paper::TABLE1_FRAMES,
            table1: paper::TABLE1,
            table2: paper::TABLE2,
            table3: paper::TABLE3,
        },
    })
}

/// What one scene gave.
struct SceneOutcome {
    table1: Vec<MethodRow>,
    table1_samples: Vec<Vec<super::features::FeatureSample>>,
    reconstructions: Vec<SceneResult>,
    frames: usize,
    warnings: Vec<String>,
}

fn run_condition(
    plan: &Plan,
    condition: &Condition,
    progress: &mut impl FnMut(&str),
) -> Result<ConditionResult, ReportError> {
    let mut seeds = Vec::new();
    let mut warnings = Vec::new();
    let mut samples: Vec<Vec<super::features::FeatureSample>> =
        vec![Vec::new(); plan.methods.len()];
    let mut table1_per_scene = Vec::new();
    let mut per_recon: Vec<Vec<SceneResult>> = vec![Vec::new(); plan.reconstructions.len()];
    let mut frames_per_scene = 0;
    for i in 0..plan.scenes {
        let seed = plan.seed(i);
        let t = std::time::Instant::now();
        match run_scene(plan, condition, seed) {
            Ok(out) => {
                seeds.push(seed);
                frames_per_scene = out.frames;
                for (all, s) in samples.iter_mut().zip(out.table1_samples) {
                    all.extend(s);
                }
                table1_per_scene.push(out.table1);
                for (all, r) in per_recon.iter_mut().zip(out.reconstructions) {
                    all.push(r);
                }
                warnings.extend(
                    out.warnings
                        .into_iter()
                        .map(|w| format!("{} seed {seed}: {w}", condition.preset)),
                );
                progress(&format!(
                    "{} seed {seed}: {} frames, {:.1} s",
                    condition.preset,
                    out.frames,
                    t.elapsed().as_secs_f64()
                ));
            }
            Err(e) => {
                let w = format!("{} seed {seed}: {e}; scene left out", condition.preset);
                progress(&format!("warning: {w}"));
                warnings.push(w);
            }
        }
    }
    if seeds.is_empty() {
        return Err(ReportError::NoScenes {
            condition: condition.preset.to_string(),
            first: warnings.first().cloned().unwrap_or_default(),
        });
    }
    let table1 = plan
        .methods
        .iter()
        .zip(&samples)
        .map(|(&m, s)| MethodRow::from_samples(m, s))
        .collect();
    let reconstructions = plan
        .reconstructions
        .iter()
        .zip(per_recon)
        .map(|(r, scenes)| ReconstructionResult {
            summary: summarise(r, condition, &scenes),
            reconstruction: r.clone(),
            scenes,
        })
        .collect();
    Ok(ConditionResult {
        condition: *condition,
        seeds,
        frames_per_scene,
        table1,
        table1_per_scene,
        reconstructions,
        warnings,
    })
}

/// Why a scene could not be evaluated.
#[derive(Debug, thiserror::Error)]
enum SceneError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("{0}: {1}")]
    Bench(String, BenchError),
}

fn run_scene(plan: &Plan, condition: &Condition, seed: u64) -> Result<SceneOutcome, SceneError> {
    let mut scene = SceneConfig::preset(condition.preset)?;
    if let Some(n) = plan.frames {
        scene.frames = n;
    }
    let sim = Arc::new(Simulator::new(&scene, seed)?);
    let calibration = sim.calibration().clone();
    let set = load_source(sim.as_ref(), Some(calibration.roi), None, plan.workers);
    let mut warnings = set.warnings.clone();

    let params: Vec<ImageParams> = plan.methods.iter().map(|&m| plan.image_params(m)).collect();
    let table = feature_table(&set, Some(&calibration), &params);
    warnings.extend(table.warnings.iter().cloned());

    // The belt is tared once per kind of full-resolution line (`--centre-line`; subpixel: its centres,
    // the gray centroid line, read from the stripe's runs or from the skeleton).
    let mut belts: HashMap<(CentreLine, bool), (BeltProfile, usize)> = HashMap::new();
    let mut results = Vec::with_capacity(plan.reconstructions.len());
    for r in &plan.reconstructions {
        let mut config = PipelineConfig {
            image: plan.image_params(r.method),
            geometry: plan.geometry_params(r, condition),
            calibration: calibration.clone(),
            belt: None,
            bulk_density_kg_m3: None,
            image_every: 0,
            keep_skeleton: false,
            workers: plan.workers.max(1),
            limit: None,
            realtime: false,
        };
        // The line areas are measured on: subpixel's own centres are the gray centroid line, on the
        // skeleton's columns or on the stripe's.
        let on_stripe =
            r.method == Method::Subpixel && config.image.line_source == LineSource::Stripe;
        let key = if r.method == Method::Subpixel {
            (CentreLine::Gray, on_stripe)
        } else {
            (config.image.centre_line, false)
        };
        let tare_frames = if let Some((b, n)) = belts.get(&key) {
            config.belt = Some(b.clone());
            *n
        } else {
            let tared = tare_simulated(&sim, &config, &plan.options)?;
            belts.insert(key, (tared.belt.clone(), tared.frames_used));
            config.belt = Some(tared.belt);
            tared.frames_used
        };
        config.workers = 1;
        let mut acc = Accumulator::new(&sim, &plan.options);
        // The reference centroid reads each frame's gray ROI, made here outside the timed stages.
        let run = bench_frames(&set, &config, 1, |out| {
            let gray = set
                .frames
                .iter()
                .find(|f| f.index == out.index as usize)
                .and_then(|f| RoiView::new(&f.frame, f.roi).ok())
                .map(|view| grayscale(&view));
            acc.push_with_gray(out, gray.as_ref())
        })
        .map_err(|e| SceneError::Bench(r.name.clone(), e))?;
        let mut accuracy = acc.finish(&run.reconstructor, config.belt.as_ref(), &r.name);
        accuracy.tare_frames = tare_frames;
        warnings.extend(run.warnings.iter().map(|w| format!("{}: {w}", r.name)));
        results.push(SceneResult {
            seed,
            bench: run.report(r.method),
            interpolated_rows: run.interpolated_rows,
            histogram: run.quality.histogram.clone(),
            accuracy,
            frame_ms: run.frame_ms(),
            image_ms: run.image_ms.clone(),
            geometry_ms: run.geometry_ms.clone(),
        });
    }
    Ok(SceneOutcome {
        table1: table.rows,
        table1_samples: table.samples,
        reconstructions: results,
        frames: set.len(),
        warnings,
    })
}

/// The mesh-quality figures pooled over the scenes: the aspect-ratio histogram, the triangle count
/// and the shares below 2 and above 5 (weighted by each scene's triangles).
struct PooledQuality {
    histogram: Vec<usize>,
    triangles: usize,
    below_2: f64,
    above_5: f64,
}

fn pool_quality(scenes: &[SceneResult]) -> PooledQuality {
    let mut histogram = vec![0usize; HISTOGRAM_EDGES.len() - 1];
    for s in scenes {
        for (h, c) in histogram.iter_mut().zip(&s.histogram) {
            *h += c;
        }
    }
    let triangles: usize = scenes.iter().map(|s| s.accuracy.quality.triangles).sum();
    let count = |share: &dyn Fn(&SceneResult) -> f64| -> f64 {
        scenes
            .iter()
            .map(|s| (share(s) * s.accuracy.quality.triangles as f64).round())
            .sum::<f64>()
    };
    let share = |c: f64| {
        if triangles > 0 {
            c / triangles as f64
        } else {
            0.0
        }
    };
    PooledQuality {
        histogram,
        triangles,
        below_2: share(count(&|s| s.accuracy.quality.below_2)),
        above_5: share(count(&|s| s.accuracy.quality.above_5)),
    }
}

/// The accuracy errors pooled over the scenes (squared errors summed, then one RMSE).
#[derive(Default)]
struct PooledErrors {
    rows: SquaredError,
    whole: SquaredError,
    dense: SquaredError,
    at_points: SquaredError,
    between: SquaredError,
    floor: SquaredError,
    rows_vs_reference: Paired,
    dense_vs_reference: Paired,
}

fn pool_errors(scenes: &[SceneResult]) -> PooledErrors {
    let mut e = PooledErrors::default();
    for s in scenes {
        e.rows.merge(s.accuracy.rows);
        e.whole.merge(s.accuracy.rows_whole_belt);
        e.dense.merge(s.accuracy.dense_rows);
        e.at_points.merge(s.accuracy.at_points);
        e.between.merge(s.accuracy.between.mesh);
        e.floor.merge(s.accuracy.between.floor);
        e.rows_vs_reference.merge(s.accuracy.rows_vs_reference);
        e.dense_vs_reference.merge(s.accuracy.dense_vs_reference);
    }
    e
}

/// Each scene's volume error (%) by `error`, the scenes without one left out.
fn volume_errors(scenes: &[SceneResult], error: impl Fn(&VolumeError) -> f64) -> Vec<f64> {
    scenes
        .iter()
        .filter_map(|s| s.accuracy.volume.as_ref().map(&error))
        .filter(|v| v.is_finite())
        .collect()
}

fn summarise(
    r: &Reconstruction,
    condition: &Condition,
    scenes: &[SceneResult],
) -> ReconstructionSummary {
    let per_scene = |f: &dyn Fn(&SceneResult) -> f64| scenes.iter().map(f).collect::<Vec<f64>>();
    let pooled = |f: &dyn Fn(&SceneResult) -> &Vec<f64>| {
        scenes
            .iter()
            .flat_map(|s| f(s).iter().copied())
            .collect::<Vec<f64>>()
    };
    let frames: usize = scenes.iter().map(|s| s.bench.frames).sum();
    let total = |f: &dyn Fn(&SceneResult) -> usize| scenes.iter().map(f).sum::<usize>() as f64;
    let frames_f = (frames.max(1)) as f64;
    let quality = pool_quality(scenes);
    let errors = pool_errors(scenes);
    let rmse = |e: SquaredError| e.rmse().unwrap_or(f64::NAN);
    let vol = volume_errors(scenes, VolumeError::error_pct);
    let paper_time_ms = r.paper_time_ms(condition);
    let time_ms = Stat::of(&per_scene(&|s| s.bench.frame_mean_ms.mean));
    let time_median_ms = median(&pooled(&|s| &s.frame_ms));
    let ratio = |ours: f64| {
        if ours > 0.0 {
            paper_time_ms / ours
        } else {
            f64::NAN
        }
    };
    let rows_interp: usize = scenes.iter().map(|s| s.interpolated_rows).sum();
    ReconstructionSummary {
        scenes: scenes.len(),
        frames: Stat::of(&per_scene(&|s| s.bench.frames as f64)),
        time_ms,
        time_median_ms,
        image_median_ms: median(&pooled(&|s| &s.image_ms)),
        geometry_median_ms: median(&pooled(&|s| &s.geometry_ms)),
        features: Stat::of(&per_scene(&|s| s.bench.features as f64)),
        interpolated: Stat::of(&per_scene(&|s| s.bench.interpolated as f64)),
        triangles: Stat::of(&per_scene(&|s| s.bench.triangles as f64)),
        features_per_frame: total(&|s| s.bench.features) / frames_f,
        interpolated_per_frame: total(&|s| s.bench.interpolated) / frames_f,
        interpolated_per_row: if rows_interp > 0 {
            total(&|s| s.bench.interpolated) / rows_interp as f64
        } else {
            0.0
        },
        triangles_per_frame: total(&|s| s.bench.triangles) / frames_f,
        histogram: quality.histogram,
        triangles_total: quality.triangles,
        below_2: quality.below_2,
        above_5: quality.above_5,
        paper_time_ms,
        speedup: ratio(time_ms.mean),
        speedup_median: ratio(time_median_ms),
        rows_rmse_mm: rmse(errors.rows),
        rows_whole_belt_rmse_mm: rmse(errors.whole),
        at_points_rmse_mm: rmse(errors.at_points),
        dense_rows_rmse_mm: rmse(errors.dense),
        reference_rmse_mm: rmse(errors.dense_vs_reference.reference),
        rows_ratio: errors.rows_vs_reference.ratio().unwrap_or(f64::NAN),
        dense_ratio: errors.dense_vs_reference.ratio().unwrap_or(f64::NAN),
        between_rmse_mm: rmse(errors.between),
        floor_rmse_mm: rmse(errors.floor),
        between_ratio: match (errors.between.rmse(), errors.floor.rmse()) {
            (Some(b), Some(f)) if f > 0.0 => b / f,
            _ => f64::NAN,
        },
        volume_error_pct: Stat::of(&vol),
        volume_error_max_abs_pct: vol.iter().fold(0.0f64, |m, v| m.max(v.abs())),
        mesh_volume_error_pct: Stat::of(&volume_errors(scenes, VolumeError::mesh_error_pct)),
    }
}
