//! Frames held in memory, so that decoding (or rendering) is never timed: what `flowtwin features`,
//! `flowtwin bench` and `flowtwin eval` all measure on.

use flowtwin_core::frame::{Frame, Roi};
use flowtwin_io::FrameSource;
use flowtwin_pipeline::Flow;

/// One frame in memory, with what the pipeline needs besides its pixels.
#[derive(Debug, Clone)]
pub struct LoadedFrame {
    /// Frame number in the source (capture order).
    pub index: usize,
    pub frame: Frame,
    /// The region to read in `frame` (the whole buffer for the simulator, which renders the ROI alone).
    pub roi: Roi,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
}

/// Frames of one source, in capture order; unreadable frames are left out with a warning each.
#[derive(Debug, Clone, Default)]
pub struct FrameSet {
    pub frames: Vec<LoadedFrame>,
    /// Where the frames' ROI sits in the full camera frame (`PixelOrigin::Roi` of the projection, and the
    /// offset of the error areas in mm²).
    pub origin: Roi,
    /// One line per frame left out, naming the frame and the reason.
    pub warnings: Vec<String>,
}

impl FrameSet {
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// Loads (decodes, or renders) the first `limit` frames of `source` on `workers` threads. `roi`: the
/// region of interest in full-frame pixels (the calibration's); `None` for a sequence reads whole frames.
pub fn load_source(
    source: &dyn FrameSource,
    roi: Option<Roi>,
    limit: Option<usize>,
    workers: usize,
) -> FrameSet {
    let Some(len) = source.frame_count() else {
        return load_stream(source, roi, limit);
    };
    let n = limit.map_or(len, |l| l.min(len));
    let mut set = FrameSet::default();
    for (_, r) in load_in_parallel(source, roi, n, workers.clamp(1, n.max(1))) {
        match r {
            Ok((f, notes)) => {
                set.warnings.extend(notes);
                set.frames.push(f);
            }
            Err(e) => set.warnings.push(format!("{e}; left out")),
        }
    }
    set.origin = roi
        .or_else(|| source.crop())
        .or_else(|| set.frames.first().map(|f| f.roi))
        .unwrap_or_default();
    set
}

/// The ROI a loaded frame is viewed through: the calibration's, or (without one) the whole frame.
fn view_of(roi: Option<Roi>, frame: &Frame, loaded: Roi) -> Roi {
    roi.map_or(Roi::full(frame.width(), frame.height()), |_| loaded)
}

/// A stream (a video, a camera), read in order on this thread.
fn load_stream(source: &dyn FrameSource, roi: Option<Roi>, limit: Option<usize>) -> FrameSet {
    let mut set = FrameSet::default();
    let read =
        flowtwin_pipeline::read_frames(source, roi.unwrap_or_default(), limit, |k, t, v, f| {
            match f {
                Ok((frame, r)) => set.frames.push(LoadedFrame {
                    index: k,
                    roi: view_of(roi, &frame, r),
                    frame,
                    timestamp_s: t,
                    belt_speed_m_s: v,
                }),
                Err(e) => set.warnings.push(format!("frame {k}: {e}; left out")),
            }
            Flow::Continue
        });
    match read {
        Ok(notes) => set.warnings.extend(notes),
        Err(e) => set.warnings.push(e.to_string()),
    }
    set.origin = roi
        .or_else(|| set.frames.first().map(|f| f.roi))
        .unwrap_or_default();
    set
}

/// A frame with its input's remarks, or why it could not be loaded.
type Loaded = Result<(LoadedFrame, Vec<String>), String>;

/// Frames `0..n` of a source of known length, strided over `workers` threads, back in capture order.
fn load_in_parallel(
    source: &dyn FrameSource,
    roi: Option<Roi>,
    n: usize,
    workers: usize,
) -> Vec<(usize, Loaded)> {
    let load = |k: usize| -> Loaded {
        let (t, v) = source
            .meta(k)
            .ok_or_else(|| format!("frame {k}: not in the input"))?;
        let loaded = source
            .load(k, roi.unwrap_or_default())
            .map_err(|f| f.message)?;
        Ok((
            LoadedFrame {
                index: k,
                roi: view_of(roi, &loaded.frame, loaded.roi),
                frame: loaded.frame,
                timestamp_s: t,
                belt_speed_m_s: v,
            },
            loaded.remarks.into_iter().map(|r| r.message).collect(),
        ))
    };
    let mut results: Vec<(usize, Loaded)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let load = &load;
                scope.spawn(move || {
                    (w..n)
                        .step_by(workers)
                        .map(|k| (k, load(k)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| {
                h.join()
                    .unwrap_or_else(|_| vec![(usize::MAX, Err("a loader thread panicked".into()))])
            })
            .collect()
    });
    results.sort_by_key(|(k, _)| *k);
    results
}
