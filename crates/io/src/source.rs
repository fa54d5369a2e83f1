//! Where frames come from: [`FrameSource`], the one face of every input the pipeline knows.
//!
//! Two kinds of input exist. A source of known length (a frame-sequence directory, the simulator) is
//! read by index: the pipeline asks each frame's time and speed in order and lets its workers load
//! the frames in parallel. A stream (a video, a camera) is read once, in order, from one thread: it
//! hands out a [`FrameStream`] whose frames arrive decoded.

use std::sync::Mutex;

use crate::FrameStream;
use flowtwin_core::frame::{Frame, Roi};

/// What kind of trouble an input reports about one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InputFault {
    /// The image could not be read or decoded (missing, zero-byte, truncated, garbage): skipped.
    Unreadable,
    /// The image has another size than the sequence's frames: skipped.
    OtherSize,
    /// Another pixel layout (gray among RGB) or file format than the sequence's frames: processed.
    OtherLayout,
}

/// A fault or remark about one frame, phrased for a person (it names the frame and the file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameFault {
    pub kind: InputFault,
    pub message: String,
}

impl FrameFault {
    pub fn new(kind: InputFault, message: impl Into<String>) -> FrameFault {
        FrameFault {
            kind,
            message: message.into(),
        }
    }

    pub fn unreadable(message: impl Into<String>) -> FrameFault {
        FrameFault::new(InputFault::Unreadable, message)
    }
}

/// A frame as a source delivers it.
#[derive(Debug, Clone)]
pub struct SourceFrame {
    pub frame: Frame,
    /// The region to read in `frame`: the calibration's ROI, or the whole buffer for a source that
    /// delivers the ROI alone (the simulator).
    pub roi: Roi,
    /// Remarks on a frame that is still used (another pixel layout than the sequence's).
    pub remarks: Vec<FrameFault>,
}

/// What can go wrong opening a source.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("{0}: the stream was already read (a stream source can be run once)")]
    StreamUsed(String),
}

/// An input of the pipeline. Implemented by [`crate::frames::FrameList`] (a frame-sequence
/// directory), [`StreamSource`] (a video or camera) and the simulator.
pub trait FrameSource: Send + Sync {
    /// The input's name for messages (a directory, a path or URL, a preset).
    fn name(&self) -> &str;

    /// The number of frames when known in advance; `None` for a stream.
    fn frame_count(&self) -> Option<usize>;

    /// The frame rate the input states (for the gap check), if it states one.
    fn stated_fps(&self) -> Option<f64> {
        None
    }

    /// Capture time (s) and belt speed (m/s) of frame `k` (sources of known length).
    fn meta(&self, k: usize) -> Option<(f64, f64)>;

    /// Frame `k`, to be read at `roi` (the calibration's region of interest). Sources of known length;
    /// called from several worker threads at once.
    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault>;

    /// A stream's frames, in order. `Ok(None)` for a source of known length (read by index).
    fn open_stream(&self) -> Result<Option<Box<dyn FrameStream>>, SourceError> {
        Ok(None)
    }

    /// Where the delivered frames sit in the full camera frame, for a source that delivers a crop
    /// (the simulator renders the ROI alone); `None` for whole frames.
    fn crop(&self) -> Option<Roi> {
        None
    }
}

/// A stream (a video, a camera) as a source: read once, from one thread.
pub struct StreamSource {
    name: String,
    /// Frames per second, when the stream states it (for the gap check).
    fps: Option<f64>,
    stream: Mutex<Option<Box<dyn FrameStream>>>,
}

impl StreamSource {
    pub fn new(stream: Box<dyn FrameStream>, fps: Option<f64>) -> StreamSource {
        StreamSource {
            name: stream.name().to_owned(),
            fps,
            stream: Mutex::new(Some(stream)),
        }
    }
}

impl std::fmt::Debug for StreamSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamSource")
            .field("name", &self.name)
            .field("fps", &self.fps)
            .finish_non_exhaustive()
    }
}

impl FrameSource for StreamSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn frame_count(&self) -> Option<usize> {
        None
    }

    fn stated_fps(&self) -> Option<f64> {
        self.fps
    }

    fn meta(&self, _k: usize) -> Option<(f64, f64)> {
        None
    }

    fn load(&self, k: usize, _roi: Roi) -> Result<SourceFrame, FrameFault> {
        Err(FrameFault::unreadable(format!(
            "frame {k}: {} is a stream, not read by index",
            self.name
        )))
    }

    fn open_stream(&self) -> Result<Option<Box<dyn FrameStream>>, SourceError> {
        self.stream
            .lock()
            .ok()
            .and_then(|mut s| s.take())
            .map(Some)
            .ok_or_else(|| SourceError::StreamUsed(self.name.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StreamFrame;

    /// Two gray frames, then the end.
    struct TwoFrames(usize);

    impl FrameStream for TwoFrames {
        fn name(&self) -> &str {
            "two"
        }
        fn next_frame(&mut self) -> Option<StreamFrame> {
            (self.0 < 2).then(|| {
                self.0 += 1;
                StreamFrame {
                    frame: Ok(Frame::Gray(::image::GrayImage::new(4, 3))),
                    timestamp_s: self.0 as f64,
                    belt_speed_m_s: 1.0,
                    warnings: Vec::new(),
                }
            })
        }
        fn close(&mut self) -> Vec<String> {
            Vec::new()
        }
    }

    #[test]
    fn a_stream_is_handed_out_once() {
        let source = StreamSource::new(Box::new(TwoFrames(0)), Some(30.0));
        assert_eq!(source.frame_count(), None);
        assert_eq!(source.stated_fps(), Some(30.0));
        let mut stream = source.open_stream().unwrap().expect("a stream");
        assert!(stream.next_frame().is_some());
        assert!(stream.next_frame().is_some());
        assert!(stream.next_frame().is_none());
        let again = source.open_stream().err().expect("read twice");
        assert!(
            again
                .to_string()
                .contains("two: the stream was already read")
        );
        let by_index = source.load(0, Roi::full(4, 3)).unwrap_err();
        assert_eq!(by_index.kind, InputFault::Unreadable);
    }
}
