//! A worker's part: load the frame (or take the one the stream's thread read), check it and run the
//! image stage on it. Workers run in parallel; the geometry puts their results back in order.

use std::panic::AssertUnwindSafe;
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender};

use flowtwin_core::frame::Roi;
use flowtwin_core::image::preprocess::{RoiView, grayscale};
use flowtwin_core::image::stage::{self, FrameFeatures};
use flowtwin_io::{FrameSource, SourceFrame};

use super::PipelineConfig;
use super::faults::{self, Kind};
use super::feed::Job;

/// One frame out of an image-stage worker.
pub(super) struct Detected {
    pub index: usize,
    pub t: f64,
    pub v: f64,
    /// When the feeder released the frame (see [`super::FrameOutput::captured`]).
    pub captured: Instant,
    /// Faults and remarks (kind, message) found on the way.
    pub notes: Vec<(Kind, String)>,
    /// Warnings the input attached to the frame, told as they are.
    pub input_warnings: Vec<String>,
    /// `None`: the frame was skipped (the reason is in `notes`).
    pub result: Option<(FrameFeatures, Option<::image::GrayImage>)>,
}

/// Detects every job of `jobs` until the queue closes or the geometry stops listening.
pub(super) fn worker(
    source: &dyn FrameSource,
    config: &PipelineConfig,
    jobs: Receiver<Job>,
    out: Sender<Detected>,
) {
    for job in jobs.iter() {
        if out.send(detect_job(source, config, job)).is_err() {
            break;
        }
    }
}

fn detect_job(source: &dyn FrameSource, config: &PipelineConfig, job: Job) -> Detected {
    let k = job.index;
    let mut det = Detected {
        index: k,
        t: job.t,
        v: job.v,
        captured: job.captured,
        notes: Vec::new(),
        // A stream's remarks are told as they are (not grouped into episodes).
        input_warnings: job.warnings,
        result: None,
    };
    let roi = config.calibration.roi;
    let loaded = match job.frame {
        Some(Ok(frame)) => Ok(SourceFrame {
            frame,
            roi,
            remarks: Vec::new(),
        }),
        Some(Err(e)) => Err((Kind::Unreadable, e)),
        None => source
            .load(k, roi)
            .map_err(|f| (Kind::from(f.kind), f.message)),
    };
    match loaded {
        Ok(loaded) => {
            det.notes.extend(
                loaded
                    .remarks
                    .into_iter()
                    .map(|r| (Kind::from(r.kind), r.message)),
            );
            det.result = detect_frame(config, k, &loaded.frame, loaded.roi, &mut det.notes);
        }
        Err((kind, e)) => det.notes.push((kind, format!("{e}; frame skipped"))),
    }
    det
}

/// The checks of a loaded frame and its image stage; `None` when the frame is skipped.
fn detect_frame(
    config: &PipelineConfig,
    k: usize,
    frame: &flowtwin_core::frame::Frame,
    roi: Roi,
    notes: &mut Vec<(Kind, String)>,
) -> Option<(FrameFeatures, Option<::image::GrayImage>)> {
    let view = match RoiView::new(frame, roi) {
        Ok(v) => v,
        Err(e) => {
            notes.push((Kind::Roi, format!("frame {k}: {e}; frame skipped")));
            return None;
        }
    };
    // The frame's own threshold (raised above a bright background), so that a frame is called
    // saturated only when its light leaves no line to read, not when the ambient is bright.
    let t0 = std::time::Instant::now();
    let base = config.image.preprocess.threshold;
    let frame_threshold = config.image.preprocess.frame_threshold(&view);
    let threshold = frame_threshold.threshold;
    let threshold_us = t0.elapsed().as_secs_f64() * 1e6;
    let gray =
        (config.image_every > 0 && k.is_multiple_of(config.image_every)).then(|| grayscale(&view));
    if frame_threshold.background >= faults::SATURATED_BACKGROUND {
        notes.push((
            Kind::Saturated,
            format!(
                "frame {k}: saturated: the background is at gray {} (a laser line needs room above it): no row",
                frame_threshold.background
            ),
        ));
        return Some((FrameFeatures::empty(), gray));
    }
    let share = faults::bright_share(&view, threshold);
    if share > faults::SATURATED_SHARE {
        notes.push((
            Kind::Saturated,
            format!(
                "frame {k}: saturated: {:.0} % of the ROI is above the threshold {threshold}{} (a laser line covers ~2 %): no row",
                100.0 * share,
                raised_from(threshold, base)
            ),
        ));
        return Some((FrameFeatures::empty(), gray));
    }
    // A bug in the image stage on one odd frame must not end the stream.
    match std::panic::catch_unwind(AssertUnwindSafe(|| {
        stage::detect_at(&view, &config.image, threshold)
    })) {
        Ok(mut features) => {
            features.timings.binarize_us += threshold_us;
            notes.extend(line_remarks(k, &features, threshold));
            Some((features, gray))
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            notes.push((
                Kind::StageFailed,
                format!("frame {k}: the image stage failed ({what}); frame skipped"),
            ));
            None
        }
    }
}

/// How a warning names a threshold the frame's background raised (nothing when it was not).
fn raised_from(threshold: u8, base: u8) -> String {
    if threshold > base {
        format!(" (--threshold {base}, raised above the frame's bright background)")
    } else {
        String::new()
    }
}

/// What is worth telling about a frame's line: none found, or dust taken for it.
fn line_remarks(k: usize, features: &FrameFeatures, threshold: u8) -> Option<(Kind, String)> {
    if features.skeleton.is_empty() {
        return Some((
            Kind::NoLine,
            format!(
                "frame {k}: no laser line found (nothing above the threshold {threshold} in the ROI): no row"
            ),
        ));
    }
    let kept = faults::dust_specks(&features.skeleton);
    let specks = kept + features.specks_left_out;
    (specks >= faults::DUSTY_SPECKS).then(|| {
        (
            Kind::Dust,
            format!(
                "frame {k}: dusty: {specks} bright specks above the laser line ({} left out of the line, {kept} taken for it)",
                features.specks_left_out
            ),
        )
    })
}
