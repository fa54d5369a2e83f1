//! The streaming pipeline: frame source → image stage → geometry → outputs.
//!
//! A feeder thread reads the input ([`feed`]: frame indices of a source of known length, or a
//! stream's decoded frames) into a bounded queue; workers load and detect ([`detect`], in parallel);
//! the geometry thread puts their results back in frame order, checks the timing and reconstructs
//! ([`geometry`], sequential: it needs the previous row); the caller's `sink` gets one
//! [`FrameOutput`] per frame. Bounded queues keep memory flat. A frame that fails becomes a warning
//! in its output ([`faults`]: long faults are told at their start and summed up at their end) and
//! the stream goes on.

mod detect;
pub mod faults;
mod feed;
mod geometry;
mod output;
pub mod runtime;
pub mod tare;
#[cfg(test)]
mod tests;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crossbeam_channel::bounded;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::{GeometryParams, Reconstructor};
use flowtwin_core::image::stage::ImageParams;
use flowtwin_io::{FrameSource, SourceError};

pub use feed::read_frames;
pub use geometry::{Detection, GeometryStage};
pub use output::FrameOutput;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("the input has no frames")]
    NoFrames,
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("a pipeline thread failed: {0}")]
    Thread(String),
}

/// Everything the pipeline needs besides its input.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    pub image: ImageParams,
    pub geometry: GeometryParams,
    pub calibration: Calibration,
    /// The empty belt, for cross-sections and volume.
    pub belt: Option<BeltProfile>,
    /// Bulk density (kg/m³) for mass flow.
    pub bulk_density_kg_m3: Option<f64>,
    /// Put the grayscale ROI in every N-th frame's output (0: never).
    pub image_every: usize,
    /// Put the skeleton in the outputs (a debug layer).
    pub keep_skeleton: bool,
    /// Image-stage worker threads (≥ 1).
    pub workers: usize,
    /// Process at most this many frames.
    pub limit: Option<usize>,
    /// Play the input at its capture rate, as a live camera delivers it: frame k is released no earlier
    /// than `t_k − t_0` after the start (for live demos and latency measurements).
    pub realtime: bool,
}

impl PipelineConfig {
    /// The stages' parameters and the calibration; no belt profile, no debug images, one worker,
    /// every frame, as fast as it goes.
    pub fn new(image: ImageParams, geometry: GeometryParams, calibration: Calibration) -> Self {
        PipelineConfig {
            image,
            geometry,
            calibration,
            belt: None,
            bulk_density_kg_m3: None,
            image_every: 0,
            keep_skeleton: false,
            workers: 1,
            limit: None,
            realtime: false,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RunSummary {
    pub frames: usize,
    /// Warnings raised on the way (unreadable frames, bad timestamps, …).
    pub warnings: usize,
    pub features: usize,
    pub triangles: usize,
    pub cumulative_volume_m3: f64,
    pub belt_travel_mm: f64,
    pub wall_s: f64,
    pub stopped_early: bool,
    /// Frames that could not be used (status `skipped`), and the first one's warning.
    pub skipped: usize,
    pub first_skip: Option<String>,
    /// Warnings that belong to no single frame, raised at the end: the summaries of faults still
    /// going on at the last frame, the input's own end (a decoder's exit status). Not in `warnings`.
    pub closing_warnings: Vec<String>,
}

impl RunSummary {
    fn count(&mut self, out: &FrameOutput) {
        self.frames += 1;
        self.features += out.features_px.len();
        self.triangles += out.metrics.triangles;
        self.cumulative_volume_m3 = out.metrics.cumulative_volume_m3;
        self.belt_travel_mm = out.z_mm;
        self.warnings += out.warnings.len();
        if out.metrics.status.is_skipped() {
            self.skipped += 1;
            if self.first_skip.is_none() {
                self.first_skip = out.warnings.first().cloned();
            }
        }
    }
}

/// What the sink says after each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Runs `source` through the image stage (parallel, results put back in frame order) and the geometry
/// (sequential) into `sink` (on the calling thread). `stop` (e.g. Ctrl-C) ends the input early, and
/// everything already read still reaches the sink. Returns the run's summary and the reconstruction.
pub fn run(
    source: &dyn FrameSource,
    config: &PipelineConfig,
    stop: &AtomicBool,
    mut sink: impl FnMut(FrameOutput) -> Flow,
) -> Result<(RunSummary, Reconstructor), PipelineError> {
    let n = match (source.frame_count(), config.limit) {
        (Some(len), Some(l)) => Some(len.min(l)),
        (Some(len), None) => Some(len),
        (None, l) => l,
    };
    if n == Some(0) {
        return Err(PipelineError::NoFrames);
    }
    let stream = source.open_stream()?;
    let started = Instant::now();
    // Paced by the frames' own times when asked: a source of known length from its first frame's
    // time, a stream (a video file replayed, a camera: already late, never held) from its first frame.
    let pace = match (config.realtime, stream.is_none()) {
        (false, _) => feed::Pace::None,
        (true, true) => source
            .meta(0)
            .map_or(feed::Pace::None, |(t0, _)| feed::Pace::From(started, t0)),
        (true, false) => feed::Pace::FirstFrame,
    };
    let workers = config.workers.max(1);
    let sink_stop = AtomicBool::new(false);
    let (job_tx, job_rx) = bounded(2 * workers);
    let (det_tx, det_rx) = bounded(4 * workers);
    let (out_tx, out_rx) = bounded::<FrameOutput>(16);

    let result = std::thread::scope(|scope| {
        let stops = feed::Stops {
            user: stop,
            sink: &sink_stop,
        };
        let feeder = scope.spawn(move || feed::feed(source, stream, n, pace, stops, job_tx));
        for _ in 0..workers {
            let (job_rx, det_tx) = (job_rx.clone(), det_tx.clone());
            scope.spawn(move || detect::worker(source, config, job_rx, det_tx));
        }
        drop((job_rx, det_tx));
        let geometry = scope.spawn(move || geometry::run(source, config, det_rx, out_tx));

        let mut summary = RunSummary::default();
        let mut read_all = true;
        for out in out_rx.iter() {
            summary.count(&out);
            if sink(out) == Flow::Stop {
                sink_stop.store(true, Ordering::Relaxed);
                read_all = false;
                break;
            }
        }
        drop(out_rx);
        let (recon, closing) = geometry
            .join()
            .map_err(|_| PipelineError::Thread("the geometry thread panicked".into()))?;
        let (fed, input_notes) = feeder
            .join()
            .map_err(|_| PipelineError::Thread("the input thread panicked".into()))?;
        summary.closing_warnings.extend(closing);
        summary.closing_warnings.extend(input_notes);
        let early = !read_all || stop.load(Ordering::Relaxed) || n.is_some_and(|n| fed < n);
        Ok::<_, PipelineError>((summary, recon, early))
    });
    let (mut summary, recon, early) = result?;
    summary.wall_s = started.elapsed().as_secs_f64();
    summary.stopped_early = early;
    if summary.frames == 0 && !early {
        return Err(PipelineError::NoFrames);
    }
    Ok((summary, recon))
}
