//! The per-frame benchmark of `flowtwin bench` (its JSON object, docs/formats.md) and of `flowtwin eval`'s
//! Tables II and III: frames held in memory run through the image stage and the geometry stage on the
//! calling thread, each frame timed, the counts summed, the mesh's aspect ratios measured at the end.
//! One function, [`bench_frames`], serves both commands.

use std::time::Instant;

use serde::Serialize;

use super::frameset::FrameSet;
use super::stats::{Stat, median, percentile};
use flowtwin_core::geometry::quality::{MeshQuality, QualitySpace, mesh_quality};
use flowtwin_core::geometry::reconstruct::Reconstructor;
use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::{self, Method};
use flowtwin_pipeline::{Detection, FrameOutput, GeometryStage, PipelineConfig};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BenchError {
    #[error("no frame could be loaded: nothing to time")]
    NoFrames,
    #[error("--repeat 0: at least one run is needed")]
    NoRuns,
}

/// Everything one benchmark measured.
#[derive(Debug, Clone)]
pub struct BenchRun {
    /// Frames processed per run.
    pub frames: usize,
    pub runs: usize,
    /// Per frame and run: the image stage (ROI view → feature points) and the geometry stage, ms.
    pub image_ms: Vec<f64>,
    pub geometry_ms: Vec<f64>,
    /// Sums over the frames of one run.
    pub features: usize,
    pub skeleton_px: usize,
    pub interpolated: usize,
    /// Interpolated rows (planes between measured rows) over one run.
    pub interpolated_rows: usize,
    pub triangles: usize,
    /// Aspect ratios of the finished surface's 3-D triangles.
    pub quality: MeshQuality,
    /// The last run's reconstruction (its surface).
    pub reconstructor: Reconstructor,
    /// Frames left out (their ROI did not fit), and the geometry stage's warnings, one line each.
    pub warnings: Vec<String>,
}

impl BenchRun {
    /// Per-frame totals (image + geometry), ms.
    pub fn frame_ms(&self) -> Vec<f64> {
        self.image_ms
            .iter()
            .zip(&self.geometry_ms)
            .map(|(a, b)| a + b)
            .collect()
    }

    /// The `bench --json` object.
    pub fn report(&self, method: Method) -> BenchReport {
        let n = self.frames.max(1) as f64;
        let frame_ms = self.frame_ms();
        let frame_median = median(&frame_ms);
        BenchReport {
            frames: self.frames,
            method,
            image_stage_ms: median(&self.image_ms),
            geometry_stage_ms: median(&self.geometry_ms),
            frame_ms: frame_median,
            features_per_frame: self.features as f64 / n,
            skeleton_px_per_frame: self.skeleton_px as f64 / n,
            triangles: self.triangles,
            interpolated_per_frame: self.interpolated as f64 / n,
            image_stage_p90_ms: percentile(&self.image_ms, 0.9),
            geometry_stage_p90_ms: percentile(&self.geometry_ms, 0.9),
            frame_mean_ms: Stat::of(&frame_ms),
            frames_per_s_one_core: if frame_median > 0.0 {
                1000.0 / frame_median
            } else {
                0.0
            },
            features: self.features,
            skeleton_px: self.skeleton_px,
            interpolated: self.interpolated,
            mesh_share_below_2: self.quality.share_below_2,
            mesh_share_above_5: self.quality.share_above_5,
        }
    }
}

/// The `bench --json` object (docs/formats.md), with a few more figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    pub frames: usize,
    pub method: Method,
    pub image_stage_ms: f64,
    pub geometry_stage_ms: f64,
    pub frame_ms: f64,
    pub features_per_frame: f64,
    pub skeleton_px_per_frame: f64,
    pub triangles: usize,
    pub interpolated_per_frame: f64,
    pub image_stage_p90_ms: f64,
    pub geometry_stage_p90_ms: f64,
    /// Mean ± std of the per-frame totals.
    pub frame_mean_ms: Stat,
    pub frames_per_s_one_core: f64,
    /// Totals over one run's frames.
    pub features: usize,
    pub skeleton_px: usize,
    pub interpolated: usize,
    pub mesh_share_below_2: f64,
    pub mesh_share_above_5: f64,
}

/// Runs every frame of `set` through the image stage (`config.image`) and the geometry stage
/// ([`GeometryStage`], as the pipeline does) on this thread, `repeat` times, timing each stage of each frame.
/// `observe` sees every frame's output of the last run, outside the timed sections. A frame whose ROI does
/// not fit is left out with a warning.
pub fn bench_frames(
    set: &FrameSet,
    config: &PipelineConfig,
    repeat: usize,
    mut observe: impl FnMut(&FrameOutput),
) -> Result<BenchRun, BenchError> {
    let first = set.frames.first().ok_or(BenchError::NoFrames)?;
    if repeat == 0 {
        return Err(BenchError::NoRuns);
    }
    let mut image_ms = Vec::with_capacity(set.len() * repeat);
    let mut geometry_ms = Vec::with_capacity(set.len() * repeat);
    let mut warnings = Vec::new();
    let mut last = None;
    for run in 0..repeat {
        let last_run = run + 1 == repeat;
        let mut geometry = GeometryStage::new(config, first.timestamp_s);
        let mut totals = RunTotals::default();
        for f in &set.frames {
            let t0 = Instant::now();
            let detected = match RoiView::new(&f.frame, f.roi) {
                Ok(view) => stage::detect(&view, &config.image),
                Err(e) => {
                    if last_run {
                        warnings.push(format!("frame {}: {e}; left out", f.index));
                    }
                    continue;
                }
            };
            let t1 = Instant::now();
            let detection = Detection::new(f.index, f.timestamp_s, f.belt_speed_m_s, detected);
            let out = geometry.process(config, detection);
            let t2 = Instant::now();
            image_ms.push((t1 - t0).as_secs_f64() * 1e3);
            geometry_ms.push((t2 - t1).as_secs_f64() * 1e3);
            totals.add(&out);
            if last_run {
                warnings.extend(out.warnings.iter().cloned());
                observe(&out);
            }
        }
        if last_run {
            let recon = geometry.into_reconstructor();
            let surface = recon.surface();
            let positions: Vec<[f64; 3]> = surface.positions().collect();
            let quality = mesh_quality(&positions, surface.triangles(), QualitySpace::Surface);
            last = Some((totals, quality, recon));
        }
    }
    let (totals, quality, reconstructor) = last.ok_or(BenchError::NoRuns)?;
    if totals.frames == 0 {
        return Err(BenchError::NoFrames);
    }
    Ok(BenchRun {
        frames: totals.frames,
        runs: repeat,
        image_ms,
        geometry_ms,
        features: totals.features,
        skeleton_px: totals.skeleton_px,
        interpolated: totals.interpolated,
        interpolated_rows: totals.interpolated_rows,
        triangles: totals.triangles,
        quality,
        reconstructor,
        warnings,
    })
}

/// The sums over one run's frames that [`BenchRun`] reports.
#[derive(Debug, Default)]
struct RunTotals {
    frames: usize,
    features: usize,
    skeleton_px: usize,
    interpolated: usize,
    interpolated_rows: usize,
    triangles: usize,
}

impl RunTotals {
    fn add(&mut self, out: &FrameOutput) {
        self.frames += 1;
        self.features += out.metrics.features;
        self.skeleton_px += out.metrics.skeleton_px;
        self.interpolated += out.metrics.interpolated;
        self.interpolated_rows += out.interpolated.len();
        self.triangles += out.metrics.triangles;
    }
}
