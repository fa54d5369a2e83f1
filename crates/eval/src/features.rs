//! The paper's Table I (§V-A): per feature detector, skeleton pixels, feature points, refining rate, error
//! area and time per frame, mean ± standard deviation over the frames. `flowtwin features` prints it for a
//! frame-sequence directory and `flowtwin eval` computes it on simulated scenes, both through
//! [`feature_table`] (one frame at a time: [`FeatureSample::of`]).

use serde::Serialize;

use super::frameset::FrameSet;
use super::stats::{Stat, median};
use crate::measure;
use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::image::preprocess::RoiView;
use flowtwin_core::image::stage::{self, FrameFeatures, ImageParams, Method};

/// What one frame gives one detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FeatureSample {
    pub frame: usize,
    pub skeleton_px: usize,
    pub features: usize,
    /// Between the polyline through the features and the line they stand for (the pruned skeleton, or the
    /// sub-pixel centres for `subpixel`), ROI px².
    pub error_area_px2: f64,
    /// The same on the laser plane, mm² (needs a calibration).
    pub error_area_mm2: Option<f64>,
    /// The whole image stage (binarise, thin, prune, detect), ms.
    pub time_ms: f64,
    /// The detector step alone (after pruning), ms.
    pub detector_ms: f64,
}

impl FeatureSample {
    /// The figures of one frame's image-stage result. `origin`: where the ROI sits in the full frame.
    pub fn of(
        frame: usize,
        detected: &FrameFeatures,
        origin: Roi,
        calibration: Option<&Calibration>,
    ) -> FeatureSample {
        FeatureSample {
            frame,
            skeleton_px: detected.skeleton.len(),
            features: detected.features.len(),
            error_area_px2: measure::error_area_px(&detected.dense, &detected.features),
            error_area_mm2: calibration.map(|cal| {
                measure::error_area_mm2(&detected.dense, &detected.features, origin, cal)
            }),
            time_ms: detected.timings.total_us() / 1000.0,
            detector_ms: detected.timings.features_us / 1000.0,
        }
    }
}

/// One row of Table I.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodRow {
    pub method: Method,
    pub frames: usize,
    pub skeleton_px: Stat,
    pub features: Stat,
    /// Features over skeleton pixels, summed over all frames.
    pub refining_rate: f64,
    pub error_area_px2: Stat,
    /// `None` without a calibration (or without frames that had one).
    pub error_area_mm2: Option<Stat>,
    pub time_ms: Stat,
    pub time_median_ms: f64,
    pub detector_ms: Stat,
    /// Total skeleton pixels and features over the frames (for exact comparisons).
    pub skeleton_px_total: usize,
    pub features_total: usize,
}

impl MethodRow {
    /// Table I's row from per-frame samples.
    pub fn from_samples(method: Method, samples: &[FeatureSample]) -> MethodRow {
        let col = |f: &dyn Fn(&FeatureSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
        let skel = col(&|s| s.skeleton_px as f64);
        let feats = col(&|s| s.features as f64);
        let times = col(&|s| s.time_ms);
        let mm: Vec<f64> = samples.iter().filter_map(|s| s.error_area_mm2).collect();
        let skeleton_px_total: usize = samples.iter().map(|s| s.skeleton_px).sum();
        let features_total: usize = samples.iter().map(|s| s.features).sum();
        MethodRow {
            method,
            frames: samples.len(),
            skeleton_px: Stat::of(&skel),
            features: Stat::of(&feats),
            refining_rate: measure::refining_rate(features_total, skeleton_px_total),
            error_area_px2: Stat::of(&col(&|s| s.error_area_px2)),
            error_area_mm2: (!mm.is_empty()).then(|| Stat::of(&mm)),
            time_ms: Stat::of(&times),
            time_median_ms: median(&times),
            detector_ms: Stat::of(&col(&|s| s.detector_ms)),
            skeleton_px_total,
            features_total,
        }
    }
}

/// Table I on frames in memory: for each detector in `params` (in order), every frame of `set` through the
/// image stage. A frame whose ROI does not fit is left out with a warning (the others go on).
/// Returns the rows and the per-frame samples of each detector.
pub fn feature_table(
    set: &FrameSet,
    calibration: Option<&Calibration>,
    params: &[ImageParams],
) -> FeatureTable {
    let mut table = FeatureTable::default();
    for p in params {
        let mut samples = Vec::with_capacity(set.len());
        for f in &set.frames {
            match RoiView::new(&f.frame, f.roi) {
                Ok(view) => {
                    let detected = stage::detect(&view, p);
                    samples.push(FeatureSample::of(
                        f.index,
                        &detected,
                        set.origin,
                        calibration,
                    ));
                }
                Err(e) => table
                    .warnings
                    .push(format!("{}: frame {}: {e}; left out", p.method, f.index)),
            }
        }
        table.rows.push(MethodRow::from_samples(p.method, &samples));
        table.samples.push(samples);
    }
    table
}

/// What [`feature_table`] computed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FeatureTable {
    pub rows: Vec<MethodRow>,
    /// `samples[i]`: the frames of `rows[i]`.
    #[serde(skip)]
    pub samples: Vec<Vec<FeatureSample>>,
    pub warnings: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(skel: usize, feats: usize, area: f64, t: f64) -> FeatureSample {
        FeatureSample {
            frame: 0,
            skeleton_px: skel,
            features: feats,
            error_area_px2: area,
            error_area_mm2: Some(2.0 * area),
            time_ms: t,
            detector_ms: t / 10.0,
        }
    }

    #[test]
    fn rows_aggregate_by_hand() {
        let s = [
            sample(100, 10, 4.0, 1.0),
            sample(300, 20, 8.0, 3.0),
            sample(200, 0, 0.0, 2.0),
        ];
        let r = MethodRow::from_samples(Method::Simplify, &s);
        assert_eq!(r.frames, 3);
        assert_eq!((r.skeleton_px_total, r.features_total), (600, 30));
        // Refining rate over the totals: 30 / 600, not the mean of the per-frame rates.
        assert_eq!(r.refining_rate, 0.05);
        assert_eq!(
            r.skeleton_px,
            Stat {
                mean: 200.0,
                std: 100.0
            }
        );
        assert_eq!(
            r.features,
            Stat {
                mean: 10.0,
                std: 10.0
            }
        );
        assert_eq!(r.error_area_mm2.map(|a| a.mean), Some(8.0));
        assert_eq!(r.time_median_ms, 2.0);
        assert!((r.detector_ms.mean - 0.2).abs() < 1e-12);
        let none = MethodRow::from_samples(Method::Paper, &[]);
        assert_eq!((none.frames, none.refining_rate), (0, 0.0));
        assert_eq!(none.error_area_mm2, None);
    }
}
