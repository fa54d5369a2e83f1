//! The threads of a run: a feeder reading the input, image-stage workers, the geometry thread
//! putting their results back in frame order, and the caller's sink on its own thread.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crossbeam_channel::bounded;

use flowtwin_core::geometry::reconstruct::Reconstructor;
use flowtwin_io::FrameSource;

use super::{FrameOutput, PipelineConfig, PipelineError, detect, feed, geometry};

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
