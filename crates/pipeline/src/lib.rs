//! The streaming pipeline: frame source → image stage → geometry → outputs.
//!
//! Where to start: [`run`] takes a [`FrameSource`](flowtwin_io::FrameSource) (a recorded input, the
//! simulator) and a [`PipelineConfig`] (the stages' parameters and the calibration) and hands each
//! frame's [`FrameOutput`] to a sink, returning the [`RunSummary`]; [`tare`] learns the empty belt the
//! same way, and [`GeometryStage`] is the geometry alone, for frames detected elsewhere.
//!
//! A feeder thread reads the input (`feed`: frame indices of a source of known length, or a
//! stream's decoded frames) into a bounded queue; workers load and detect (`detect`, in parallel);
//! the geometry thread puts their results back in frame order, checks the timing and reconstructs
//! (`geometry`, sequential: it needs the previous row); the caller's `sink` gets one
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
mod threads;

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_io::SourceError;

pub use feed::read_frames;
pub use geometry::{Detection, GeometryStage};
pub use output::FrameOutput;
pub use threads::{Flow, RunSummary, run};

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
