//! The program's files and inputs (docs/formats.md): frame sequences, videos and cameras through
//! `ffmpeg`, belt-speed logs, and the files `run` writes ([`export`]: the metrics and features CSVs,
//! [`mesh_file`]: the surface), every one through [`output`] (written beside the path, renamed into
//! place when whole).
//!
//! Where to start: [`RecordedInput`] opens what a user names (a frame-sequence directory with its
//! `frames.csv`, images with a rate, a video or camera) as a [`FrameSource`], the face every input
//! shows the pipeline; [`read_frame_list`] reads a sequence directory alone, and [`MetricsWriter`]
//! writes the per-frame `--metrics` CSV.

pub mod export;
pub mod frames;
pub mod mesh_file;
pub mod output;
pub mod recorded;
pub mod source;
pub mod speed;
pub mod video;

pub use export::{FrameMetrics, FrameStatus, MetricsWriter};
pub use frames::{FrameList, FrameRecord, read_frame_list};
pub use recorded::{RecordedInput, Recording};
pub use source::{FrameFault, FrameSource, InputFault, SourceError, SourceFrame, StreamSource};

use flowtwin_core::frame::Frame;

/// One frame of a stream: the decoded image (or why there is none), its capture time and belt speed.
#[derive(Debug)]
pub struct StreamFrame {
    /// The frame, or the reason it could not be read (names the input and the frame).
    pub frame: Result<Frame, String>,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
    /// Remarks about this frame from the input (decoder messages, the speed log's range).
    pub warnings: Vec<String>,
}

/// A source of frames read one after the other, whose length is not known in advance (a video file,
/// a camera, a network stream). The pipeline reads it from one thread and hands the frames to its
/// workers through a bounded queue.
pub trait FrameStream: Send {
    /// The input's name for messages (a path or URL).
    fn name(&self) -> &str;
    /// The next frame; `None` at the end of the stream.
    fn next_frame(&mut self) -> Option<StreamFrame>;
    /// Ends the stream (early or at its end) and says what went wrong on the way, if anything
    /// (e.g. the decoder's exit status).
    fn close(&mut self) -> Vec<String>;
}
