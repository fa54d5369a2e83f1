//! Learning the empty belt (`flowtwin tare`): a recording of the empty belt runs through the same pipeline
//! as `flowtwin run` (same image stage, same calibration), and the full-resolution line of every frame
//! (`FrameOutput::dense_profile`) is averaged into a [`BeltProfile`] with [`Tare`].

use std::sync::atomic::AtomicBool;

use crate::{Flow, PipelineConfig, PipelineError};
use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::{BeltProfile, MeasureError, Tare, cross_section};
use flowtwin_io::FrameSource;

/// Spacing (mm) of the points of a learned belt profile.
pub const DEFAULT_STEP_MM: f64 = 5.0;

#[derive(Debug, thiserror::Error)]
pub enum TareError {
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(
        "none of the {frames} frames shows the laser line{first}: no belt profile (check the threshold and the calibration's ROI)"
    )]
    NoLine { frames: usize, first: String },
    #[error("the empty-belt profile: {0}")]
    Belt(#[from] MeasureError),
}

/// What a tare produced.
#[derive(Debug, Clone)]
pub struct TareOutcome {
    pub belt: BeltProfile,
    /// Frames read.
    pub frames: usize,
    /// Frames whose line went into the average.
    pub frames_used: usize,
    /// Frames that could not be read or showed no line, phrased for a person (they name the frame).
    pub warnings: Vec<String>,
    /// What is doubtful about the profile itself (a belt that was not empty).
    pub belt_warnings: Vec<String>,
}

/// Profiles of the empty belt its cross-sections' noise is measured on.
const NOISE_PROFILES: usize = 256;

/// The standard deviation of the empty belt's own cross-sections above its mean profile (mm²).
fn noise_area_mm2(belt: &BeltProfile, profiles: &[Vec<PlanePoint>]) -> f64 {
    let areas: Vec<f64> = profiles
        .iter()
        .map(|p| cross_section(p, belt).signed_area_mm2)
        .collect();
    if areas.len() < 2 {
        return 0.0;
    }
    let mean = areas.iter().sum::<f64>() / areas.len() as f64;
    (areas.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (areas.len() - 1) as f64).sqrt()
}

/// Profiles that differ by more than this (mm, the 95th percentile of the points' standard
/// deviations) were not of an empty belt: material passed, or the belt moved.
const LOADED_SPREAD_MM: f64 = 3.0;

/// Runs `source` (an empty belt) through the pipeline with `config` (its belt is ignored) and averages the
/// frames' full-resolution lines on the grid `x = k · step_mm`.
pub fn tare_source(
    source: &dyn FrameSource,
    config: &PipelineConfig,
    step_mm: f64,
    stop: &AtomicBool,
) -> Result<TareOutcome, TareError> {
    let mut tare = Tare::new(step_mm)?;
    let config = PipelineConfig {
        belt: None,
        image_every: 0,
        keep_skeleton: false,
        ..config.clone()
    };
    let mut warnings = Vec::new();
    let mut used = 0usize;
    // Profiles kept for the noise of the cross-sections (every other one once the store is full).
    let mut kept: Vec<Vec<PlanePoint>> = Vec::new();
    let mut keep_every = 1usize;
    let (summary, _) = crate::run(source, &config, stop, |out| {
        let had_warnings = !out.warnings.is_empty();
        warnings.extend(out.warnings);
        if out.dense_profile.len() >= 2 {
            tare.add(&out.dense_profile);
            if used.is_multiple_of(keep_every) {
                if kept.len() == NOISE_PROFILES {
                    let mut i = 0;
                    kept.retain(|_| {
                        i += 1;
                        i % 2 == 1
                    });
                    keep_every *= 2;
                }
                kept.push(out.dense_profile);
            }
            used += 1;
        } else if !had_warnings {
            warnings.push(format!(
                "frame {}: no laser line found; frame not used",
                out.index
            ));
        }
        Flow::Continue
    })?;
    if used == 0 {
        let first = warnings
            .first()
            .map(|w| format!(" (first problem: {w})"))
            .unwrap_or_default();
        return Err(TareError::NoLine {
            frames: summary.frames,
            first,
        });
    }
    let belt_warnings = match tare.spread_mm() {
        Some(spread) if spread > LOADED_SPREAD_MM => vec![format!(
            "the belt does not look empty: its line differs by {spread:.1} mm from frame to frame \
             (an empty belt's by a few tenths): material on it would be taken for the belt and \
             subtracted from every load; tare on a recording of the empty belt"
        )],
        _ => Vec::new(),
    };
    let belt = tare.finish()?;
    let noise = noise_area_mm2(&belt, &kept);
    Ok(TareOutcome {
        belt: belt.with_noise(noise),
        frames: summary.frames,
        frames_used: used,
        warnings,
        belt_warnings,
    })
}
