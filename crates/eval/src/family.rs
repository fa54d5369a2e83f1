//! Accuracy over scenes drawn from the simulator's family ([`flowtwin_sim::family`]): each scene
//! tared on its own empty belt and measured as [`super::evaluate_scene`] does, beside the reference
//! centroid of the same frames; per setting and method the median and the worst decile over the
//! scenes (`flowtwin eval --family N`).

use serde::Serialize;

use super::accuracy::{AccuracyReport, EvalError, EvalOptions, evaluate_scene};
use super::stats::percentile;
use flowtwin_core::choice::Choice;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_sim::SceneConfig;
use flowtwin_sim::family::{self, Setting};

/// What one drawn scene measured with one method.
#[derive(Debug, Clone, Serialize)]
pub struct DrawnScene {
    pub setting: String,
    pub seed: u64,
    pub method: String,
    /// The scene as drawn (its TOML reproduces it with `flowtwin simulate --scene`).
    pub description: String,
    pub features_per_frame: f64,
    /// Rows: the polylines through the feature points, over the loaded belt (mm).
    pub rows_mm: f64,
    /// The full-resolution line (mm).
    pub dense_mm: f64,
    /// The feature points themselves (mm).
    pub points_mm: f64,
    /// The reference centroid of the same frames, where it and the dense line read the line (mm).
    pub reference_mm: f64,
    /// The share of the samples where the reference lost the line (left out of the ratios).
    pub reference_lost: f64,
    /// The share of the samples where the dense line lost the line (left out of the ratios).
    pub dense_lost: f64,
    /// Rows' RMSE over the reference's, at the same samples.
    pub rows_ratio: f64,
    /// The full-resolution line's RMSE over the reference's, at the same samples.
    pub dense_ratio: f64,
    /// Volume over the pass against the truth (%, signed).
    pub volume_pct: f64,
    /// Share of the surface's triangles with aspect ratio below 2.
    pub below_2: f64,
    /// Why the scene could not be measured at all (its figures are then NaN and count as the worst).
    pub error: Option<String>,
}

impl DrawnScene {
    fn failed(setting: &str, seed: u64, method: &str, scene: &SceneConfig, e: &EvalError) -> Self {
        DrawnScene {
            setting: setting.to_string(),
            seed,
            method: method.to_string(),
            description: scene.description.clone(),
            features_per_frame: 0.0,
            rows_mm: f64::NAN,
            dense_mm: f64::NAN,
            points_mm: f64::NAN,
            reference_mm: f64::NAN,
            reference_lost: f64::NAN,
            dense_lost: f64::NAN,
            rows_ratio: f64::NAN,
            dense_ratio: f64::NAN,
            volume_pct: f64::NAN,
            below_2: 0.0,
            error: Some(e.to_string()),
        }
    }

    fn new(setting: &str, seed: u64, scene: &SceneConfig, r: &AccuracyReport) -> DrawnScene {
        DrawnScene {
            setting: setting.to_string(),
            seed,
            method: r.method.clone(),
            description: scene.description.clone(),
            features_per_frame: r.features_per_frame,
            rows_mm: r.row_rmse_mm(),
            dense_mm: r.dense_row_rmse_mm(),
            points_mm: r.at_points.rmse().unwrap_or(f64::NAN),
            reference_mm: r.reference_rmse_mm(),
            reference_lost: r.dense_vs_reference.reference_lost_share(),
            dense_lost: r.dense_vs_reference.method_lost_share(),
            rows_ratio: r.rows_ratio(),
            dense_ratio: r.dense_ratio(),
            volume_pct: r.volume_error_pct(),
            below_2: r.quality.below_2,
            error: None,
        }
    }
}

/// The figures [`FamilySummary`] gives at one quantile of the scenes.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Figures {
    pub rows_mm: f64,
    pub dense_mm: f64,
    pub points_mm: f64,
    pub reference_mm: f64,
    pub reference_lost: f64,
    pub dense_lost: f64,
    pub rows_ratio: f64,
    pub dense_ratio: f64,
    /// |volume error| (%).
    pub volume_abs_pct: f64,
    pub below_2: f64,
}

/// One setting and method over its scenes. A scene the pipeline could not measure is the worst
/// scene of every figure (NaN sorts above every number), so more than a tenth of them failing
/// makes the worst decile NaN, more than half the median.
#[derive(Debug, Clone, Serialize)]
pub struct FamilySummary {
    pub setting: String,
    pub method: String,
    pub scenes: usize,
    /// Scenes that could not be measured at all.
    pub failed: usize,
    pub seeds: (u64, u64),
    pub median: Figures,
    /// The worst tenth: the 90th percentile of each error and ratio, the 10th of the triangle share.
    pub worst_decile: Figures,
    /// The median of the signed volume errors (%): a bias the absolute figures hide.
    pub volume_median_pct: f64,
}

impl FamilySummary {
    fn of(scenes: &[DrawnScene]) -> Option<FamilySummary> {
        let first = scenes.first()?;
        let at = |q: f64| {
            let p = |f: fn(&DrawnScene) -> f64| {
                let v: Vec<f64> = scenes.iter().map(f).collect();
                percentile(&v, q)
            };
            Figures {
                rows_mm: p(|s| s.rows_mm),
                dense_mm: p(|s| s.dense_mm),
                points_mm: p(|s| s.points_mm),
                reference_mm: p(|s| s.reference_mm),
                reference_lost: p(|s| s.reference_lost),
                dense_lost: p(|s| s.dense_lost),
                rows_ratio: p(|s| s.rows_ratio),
                dense_ratio: p(|s| s.dense_ratio),
                volume_abs_pct: p(|s| s.volume_pct.abs()),
                below_2: p(|s| s.below_2),
            }
        };
        let mut worst = at(0.9);
        worst.below_2 = at(0.1).below_2;
        let signed: Vec<f64> = scenes.iter().map(|s| s.volume_pct).collect();
        Some(FamilySummary {
            setting: first.setting.clone(),
            method: first.method.clone(),
            scenes: scenes.len(),
            failed: scenes.iter().filter(|s| s.error.is_some()).count(),
            seeds: (
                scenes.iter().map(|s| s.seed).min().unwrap_or(0),
                scenes.iter().map(|s| s.seed).max().unwrap_or(0),
            ),
            median: at(0.5),
            worst_decile: worst,
            volume_median_pct: percentile(&signed, 0.5),
        })
    }
}

/// What [`evaluate_family`] measures: every setting × method over `scenes` draws from `seed`.
#[derive(Debug, Clone)]
pub struct FamilyPlan {
    pub settings: Vec<Setting>,
    /// The image parameters of each method to run (the method is in them).
    pub methods: Vec<ImageParams>,
    pub geometry: GeometryParams,
    pub scenes: usize,
    /// Scene i of every setting draws with seed `seed + i`.
    pub seed: u64,
    /// Frames per scene (default [`family::FRAMES`]).
    pub frames: Option<usize>,
    pub options: EvalOptions,
}

/// Every scene and the summaries.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyReport {
    pub summaries: Vec<FamilySummary>,
    pub scenes: Vec<DrawnScene>,
}

/// Draws and evaluates the plan's scenes; `each(scene, config)` is told of every scene measured
/// (for progress lines and for writing the drawn scene). A scene that cannot be measured is
/// recorded with its error and the others go on.
pub fn evaluate_family(
    plan: &FamilyPlan,
    mut each: impl FnMut(&DrawnScene, &SceneConfig),
) -> FamilyReport {
    let mut scenes = Vec::new();
    let mut summaries = Vec::new();
    for setting in &plan.settings {
        for image in &plan.methods {
            let mut these = Vec::with_capacity(plan.scenes);
            for i in 0..plan.scenes as u64 {
                let seed = plan.seed + i;
                let scene = family::draw(*setting, seed, plan.frames.unwrap_or(family::FRAMES));
                let name = setting.name();
                let drawn = match evaluate_scene(&scene, seed, *image, plan.geometry, &plan.options)
                {
                    Ok(report) => DrawnScene::new(name, seed, &scene, &report),
                    Err(e) => DrawnScene::failed(name, seed, image.method.name(), &scene, &e),
                };
                each(&drawn, &scene);
                these.push(drawn);
            }
            summaries.extend(FamilySummary::of(&these));
            scenes.extend(these);
        }
    }
    FamilyReport { summaries, scenes }
}

impl FamilyReport {
    /// The summaries as a Markdown table (median / worst decile in each cell).
    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "| setting | method | scenes (seeds; failed) | rows (mm) | dense line (mm; lost) | feature points (mm) | reference centroid (mm; lost) | rows ÷ reference | dense ÷ reference | \\|volume\\| (%) | volume, signed median (%) | triangles < 2 |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for m in &self.summaries {
            let (a, w) = (&m.median, &m.worst_decile);
            s.push_str(&format!(
                "| {} | `{}` | {} ({}–{}; {}) | {:.3} / {:.3} | {:.3} / {:.3} ({:.1} %) | {:.3} / {:.3} | {:.3} / {:.3} ({:.1} %) | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {:+.2} | {:.1} / {:.1} % |\n",
                m.setting,
                m.method,
                m.scenes,
                m.seeds.0,
                m.seeds.1,
                m.failed,
                a.rows_mm,
                w.rows_mm,
                a.dense_mm,
                w.dense_mm,
                100.0 * a.dense_lost,
                a.points_mm,
                w.points_mm,
                a.reference_mm,
                w.reference_mm,
                100.0 * a.reference_lost,
                a.rows_ratio,
                w.rows_ratio,
                a.dense_ratio,
                w.dense_ratio,
                a.volume_abs_pct,
                w.volume_abs_pct,
                m.volume_median_pct,
                100.0 * a.below_2,
                100.0 * w.below_2,
            ));
        }
        s.push_str(
            "\nEach cell: the median over the scenes / the worst decile (the 90th percentile of an error or \
             ratio, the 10th of the triangle share). The ratios compare the two where both read the line (within 10 mm of the \
             truth); the median share of the samples where each did not is \"lost\", left out of both sides of a ratio. Ratios below 1: the method reads rows better than the \
             plain centroid of the same frames at the same samples.\n",
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(seed: u64, rows: f64, volume: f64, below_2: f64) -> DrawnScene {
        DrawnScene {
            setting: "clean-low".into(),
            seed,
            method: "subpixel".into(),
            description: String::new(),
            features_per_frame: 30.0,
            rows_mm: rows,
            dense_mm: rows,
            points_mm: rows,
            reference_mm: 1.0,
            reference_lost: 0.0,
            dense_lost: 0.0,
            rows_ratio: rows,
            dense_ratio: rows,
            volume_pct: volume,
            below_2,
            error: None,
        }
    }

    #[test]
    fn the_summary_takes_the_median_and_the_worst_tenth() {
        // Ten scenes with rows 0.1..=1.0: the median by nearest rank (round(9 · 0.5) = 5th of the
        // sorted, 0-based) is 0.6, the 90th percentile (round(8.1) = 8) 0.9; volumes alternate in
        // sign, so |volume| has median 0.6 and the signed median is the 5th of the sorted signed.
        let scenes: Vec<DrawnScene> = (1..=10)
            .map(|i| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                scene(i, i as f64 / 10.0, sign * i as f64 / 10.0, i as f64 / 20.0)
            })
            .collect();
        let s = FamilySummary::of(&scenes).expect("scenes");
        assert_eq!(s.scenes, 10);
        assert_eq!(s.seeds, (1, 10));
        assert!((s.median.rows_mm - 0.6).abs() < 1e-12);
        assert!((s.worst_decile.rows_mm - 0.9).abs() < 1e-12);
        assert!((s.median.volume_abs_pct - 0.6).abs() < 1e-12);
        // Signed: −0.9 −0.7 −0.5 −0.3 −0.1 0.2 0.4 0.6 0.8 1.0 → index 5 is 0.2.
        assert!((s.volume_median_pct - 0.2).abs() < 1e-12);
        // The triangle share's worst decile is its 10th percentile: round(0.9) = 1 → 0.1.
        assert!((s.worst_decile.below_2 - 0.1).abs() < 1e-12);
        assert!(FamilySummary::of(&[]).is_none());
    }

    #[test]
    fn a_failed_scene_counts_as_the_worst() {
        // Nine measured scenes and one that could not be measured: the median stays a number, the
        // worst decile (index round(9 · 0.9) = 8 of the sorted, NaN last) is the worst measured one;
        // with two failures it is NaN.
        let scene_cfg = SceneConfig::default();
        let err = EvalError::Invalid("no laser line".into());
        let mut scenes: Vec<DrawnScene> = (1..=9)
            .map(|i| scene(i, i as f64 / 10.0, 0.0, 0.5))
            .collect();
        scenes.push(DrawnScene::failed(
            "clean-low",
            10,
            "subpixel",
            &scene_cfg,
            &err,
        ));
        let s = FamilySummary::of(&scenes).expect("scenes");
        assert_eq!(s.failed, 1);
        assert!((s.median.rows_mm - 0.6).abs() < 1e-12);
        assert!((s.worst_decile.rows_mm - 0.9).abs() < 1e-12);
        scenes[0] = DrawnScene::failed("clean-low", 1, "subpixel", &scene_cfg, &err);
        let s = FamilySummary::of(&scenes).expect("scenes");
        assert_eq!(s.failed, 2);
        assert!(s.worst_decile.rows_mm.is_nan());
        assert_eq!(s.worst_decile.below_2, 0.0);
    }
}
