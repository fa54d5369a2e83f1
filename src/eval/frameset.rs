//! Frames held in memory, so that decoding (or rendering) is never timed: what `flowtwin features`,
//! `flowtwin bench` and `flowtwin eval` all measure on.

use crate::image::{Frame, Roi};
use crate::io::frames;
use crate::pipeline::Source;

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
    source: &Source,
    roi: Option<Roi>,
    limit: Option<usize>,
    workers: usize,
) -> FrameSet {
    let n = limit.map_or(source.len(), |l| l.min(source.len()));
    let workers = workers.clamp(1, n.max(1));
    let load = |k: usize| -> Result<LoadedFrame, String> {
        let (t, v) = source.meta(k);
        let (frame, view) = match source {
            Source::Simulator(sim) => {
                let f = sim.try_frame(k).map_err(|e| format!("frame {k}: {e}"))?;
                let (w, h) = (f.roi_image.width(), f.roi_image.height());
                (f.roi_image, Roi::full(w, h))
            }
            Source::Sequence(list) => {
                let f = frames::load_frame(&list.path_of(&list.records[k]))
                    .map_err(|e| format!("frame {k}: {e}"))?;
                let view = roi.unwrap_or(Roi::full(f.width(), f.height()));
                (f, view)
            }
        };
        Ok(LoadedFrame {
            index: k,
            frame,
            roi: view,
            timestamp_s: t,
            belt_speed_m_s: v,
        })
    };
    // Strided over the workers, then merged back into capture order.
    let mut results: Vec<(usize, Result<LoadedFrame, String>)> = std::thread::scope(|scope| {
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
    let mut set = FrameSet::default();
    for (_, r) in results {
        match r {
            Ok(f) => set.frames.push(f),
            Err(e) => set.warnings.push(format!("{e}; left out")),
        }
    }
    set.origin = match (roi, source, set.frames.first()) {
        (Some(r), _, _) => r,
        (None, Source::Simulator(sim), _) => sim.calibration().roi,
        (None, Source::Sequence(_), Some(f)) => f.roi,
        (None, Source::Sequence(_), None) => Roi::default(),
    };
    set
}
