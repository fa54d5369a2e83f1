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
    let mut set = FrameSet::default();
    // Without a calibration a frame is read whole.
    let view_of =
        |frame: &Frame, r: Roi| roi.map_or(Roi::full(frame.width(), frame.height()), |_| r);
    let Some(len) = source.frame_count() else {
        // A stream (a video, a camera): read in order on this thread.
        let read =
            flowtwin_pipeline::read_frames(source, roi.unwrap_or_default(), limit, |k, t, v, f| {
                match f {
                    Ok((frame, r)) => set.frames.push(LoadedFrame {
                        index: k,
                        roi: view_of(&frame, r),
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
        return set;
    };
    let n = limit.map_or(len, |l| l.min(len));
    let workers = workers.clamp(1, n.max(1));
    let load = |k: usize| -> Result<(LoadedFrame, Vec<String>), String> {
        let (t, v) = source
            .meta(k)
            .ok_or_else(|| format!("frame {k}: not in the input"))?;
        let loaded = source
            .load(k, roi.unwrap_or_default())
            .map_err(|f| f.message)?;
        Ok((
            LoadedFrame {
                index: k,
                roi: view_of(&loaded.frame, loaded.roi),
                frame: loaded.frame,
                timestamp_s: t,
                belt_speed_m_s: v,
            },
            loaded.remarks.into_iter().map(|r| r.message).collect(),
        ))
    };
    // Strided over the workers, then merged back into capture order.
    type Loaded = Result<(LoadedFrame, Vec<String>), String>;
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
    for (_, r) in results {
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
