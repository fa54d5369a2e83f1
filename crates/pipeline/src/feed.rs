//! The feeder: the input's frames, in capture order, into the workers' queue.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;

use flowtwin_core::frame::{Frame, Roi};
use flowtwin_io::{FrameSource, FrameStream};

use super::{Flow, PipelineError};

/// One frame for the workers: its index, time, speed, remarks, and the frame or how to get it.
pub(super) struct Job {
    pub index: usize,
    pub t: f64,
    pub v: f64,
    /// When the frame was released to the pipeline (see [`super::FrameOutput::captured`]).
    pub captured: Instant,
    /// Warnings the input attached to the frame.
    pub warnings: Vec<String>,
    /// `None`: the worker loads frame `index` from the source; `Some`: read by the stream's thread.
    pub frame: Option<Result<Frame, String>>,
}

/// What ends the input early: the user (Ctrl-C) or the sink.
#[derive(Clone, Copy)]
pub(super) struct Stops<'a> {
    pub user: &'a AtomicBool,
    pub sink: &'a AtomicBool,
}

impl Stops<'_> {
    fn any(&self) -> bool {
        self.user.load(Ordering::Relaxed) || self.sink.load(Ordering::Relaxed)
    }
}

/// How the feeder holds frames back to their capture times.
#[derive(Debug, Clone, Copy)]
pub(super) enum Pace {
    /// As fast as it goes.
    None,
    /// Frame k at `start + (t_k − t0)`.
    From(Instant, f64),
    /// Like `From`, from the first frame read.
    FirstFrame,
}

/// Feeds frame indices with their time and speed (sources of known length), or a stream's frames, to
/// `job_tx`. Returns the frames fed and the stream's closing remarks.
pub(super) fn feed(
    source: &dyn FrameSource,
    mut stream: Option<Box<dyn FrameStream>>,
    n: Option<usize>,
    mut pace: Pace,
    stops: Stops<'_>,
    job_tx: Sender<Job>,
) -> (usize, Vec<String>) {
    let mut k = 0usize;
    while !stops.any() && n.is_none_or(|n| k < n) {
        let job = match stream.as_mut() {
            Some(s) => match s.next_frame() {
                Some(f) => Job {
                    index: k,
                    t: f.timestamp_s,
                    v: f.belt_speed_m_s,
                    captured: {
                        if matches!(pace, Pace::FirstFrame) && f.timestamp_s.is_finite() {
                            pace = Pace::From(Instant::now(), f.timestamp_s);
                        }
                        release_at(&mut pace, f.timestamp_s)
                    },
                    warnings: f.warnings,
                    frame: Some(f.frame),
                },
                None => break,
            },
            None => match source.meta(k) {
                Some((t, v)) => Job {
                    index: k,
                    t,
                    v,
                    captured: release_at(&mut pace, t),
                    warnings: Vec::new(),
                    frame: None,
                },
                None => break,
            },
        };
        if job_tx.send(job).is_err() {
            break;
        }
        k += 1;
    }
    let notes = stream.as_mut().map(|s| s.close()).unwrap_or_default();
    (k, notes)
}

/// Waits until a frame captured at `t` is due (with `pace` = (start, first timestamp)) and returns the
/// instant it is released: now, without pacing. A frame due more than [`MAX_WAIT`] ahead (the
/// source's clock jumped) is released at once and the pace starts again from it.
fn release_at(pace: &mut Pace, t: f64) -> Instant {
    if let Pace::From(started, t0) = *pace
        && let Ok(due) = Duration::try_from_secs_f64((t - t0).max(0.0))
        && let Some(wait) = (started + due).checked_duration_since(Instant::now())
    {
        if wait > MAX_WAIT {
            *pace = Pace::From(Instant::now(), t);
        } else {
            std::thread::sleep(wait);
        }
    }
    Instant::now()
}

/// The longest a paced frame is held back.
const MAX_WAIT: Duration = Duration::from_secs(1);

/// Reads the frames of `source` one after the other on the calling thread (no image stage), for
/// callers that want them in memory (`flowtwin bench`): `each(k, t, v, frame and ROI or why not)`.
/// Returns the input's closing remarks.
pub fn read_frames(
    source: &dyn FrameSource,
    roi: Roi,
    limit: Option<usize>,
    mut each: impl FnMut(usize, f64, f64, Result<(Frame, Roi), String>) -> Flow,
) -> Result<Vec<String>, PipelineError> {
    let mut stream = source.open_stream()?;
    let mut k = 0usize;
    while limit.is_none_or(|l| k < l) {
        let (t, v, frame) = match stream.as_mut() {
            Some(s) => match s.next_frame() {
                Some(f) => (f.timestamp_s, f.belt_speed_m_s, f.frame.map(|fr| (fr, roi))),
                None => break,
            },
            None => match source.meta(k) {
                Some((t, v)) => (
                    t,
                    v,
                    source
                        .load(k, roi)
                        .map(|f| (f.frame, f.roi))
                        .map_err(|f| f.message),
                ),
                None => break,
            },
        };
        if each(k, t, v, frame) == Flow::Stop {
            break;
        }
        k += 1;
    }
    Ok(stream.as_mut().map(|s| s.close()).unwrap_or_default())
}
