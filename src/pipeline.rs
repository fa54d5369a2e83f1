//! The streaming pipeline: frame source → image stage → geometry → outputs, and the per-frame record
//! every output (metrics CSV, Rerun recording, exports) is written from.

use crate::geometry::cloud::PlanePoint;
use crate::geometry::export::FrameMetrics;
use crate::geometry::measure::CrossSection;
use crate::geometry::mesh::MeshChunk;
use crate::image::Roi;
use crate::image::bitmap::Bitmap;
use crate::image::features::PixelPoint;
use crate::image::prune::Skeleton;

/// Everything one frame produced, in the order of the stages: what the recorder logs.
#[derive(Debug, Clone, Default)]
pub struct FrameOutput {
    /// Frame number in capture order (the `frame` timeline).
    pub index: u64,
    /// Seconds since the first frame (the `capture_time` timeline).
    pub capture_time_s: f64,
    pub belt_speed_m_s: f64,
    /// Belt travel since frame 0, mm (the contract's z).
    pub z_mm: f64,
    /// The ROI in full-frame pixels; the 2-D data below is in ROI pixels.
    pub roi: Roi,
    /// The grayscale ROI, on the frames chosen by `--image-every`.
    pub roi_gray: Option<::image::GrayImage>,
    /// The binarised ROI (debug layer), when asked for.
    pub binary: Option<Bitmap>,
    /// The skeleton after thinning and pruning.
    pub skeleton: Option<Skeleton>,
    /// Feature points, ROI pixels, left to right.
    pub features_px: Vec<PixelPoint>,
    /// The same feature points on the laser plane (x, y mm), with the frame's z.
    pub profile: Vec<PlanePoint>,
    /// The full-resolution centre line (`FrameFeatures::centre_line`) on the laser plane: what cross-sections, the
    /// volume and `flowtwin tare` are computed from.
    pub dense_profile: Vec<PlanePoint>,
    /// The interpolated rows between the previous frame and this one: (z mm, points).
    pub interpolated: Vec<(f64, Vec<PlanePoint>)>,
    /// The height-coloured mesh strip this frame appended (logged once), if any.
    pub mesh: Option<MeshChunk>,
    /// The load above the empty belt, when an empty-belt profile is known.
    pub cross_section: Option<CrossSection>,
    /// Mass flow (t/h) when a bulk density is known.
    pub mass_flow_t_h: Option<f64>,
    /// The `--metrics` row.
    pub metrics: FrameMetrics,
    /// Warnings about this frame (bad input, skipped stages), already phrased for a person.
    pub warnings: Vec<String>,
    /// When the source delivered the frame (a live camera's capture; see [`PipelineConfig::realtime`]):
    /// the origin of the capture-to-viewer latency.
    pub captured: Option<Instant>,
}

pub mod faults;

/// Holes in a row after which they are reported once more (as a likely setting) and then not again.
const HOLES_REPORTED: usize = 3;

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crossbeam_channel::bounded;

use crate::geometry::calibration::Calibration;
use crate::geometry::cloud::{PixelOrigin, project_pixels};
use crate::geometry::measure::{BeltProfile, FlowMeter, cross_section};
use crate::geometry::reconstruct::{GeometryParams, Reconstructor};
use crate::image::Frame;
use crate::image::preprocess::{RoiView, grayscale};
use crate::image::stage::{self, FrameFeatures, ImageParams};
use crate::io::FrameStream;
use crate::io::frames::{self, FrameList, ImageShape};
use crate::sim::Simulator;
use faults::{Episodes, Kind, TimeCheck};

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("the input has no frames")]
    NoFrames,
    #[error("{0}: the stream was already read (a stream source can be run once)")]
    StreamUsed(String),
    #[error("a pipeline thread failed: {0}")]
    Thread(String),
}

/// A stream source (a video, a camera): read once, from one thread.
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

    pub fn name(&self) -> &str {
        &self.name
    }

    fn take(&self) -> Option<Box<dyn FrameStream>> {
        self.stream.lock().ok().and_then(|mut s| s.take())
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

/// A loaded frame, the ROI to read in it, and remarks on it (kind, message).
type Loaded = (Frame, Roi, Vec<(Kind, String)>);

/// Where frames come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// Rendered in memory by the simulator (its ROI-sized buffers).
    Simulator(Arc<Simulator>),
    /// A frame-sequence directory, decoded by the workers.
    Sequence(Arc<FrameList>),
    /// A stream of unknown length (a video or camera through ffmpeg), read by one thread and
    /// handed to the workers decoded. After decoding, the same path as the other sources.
    Stream(Arc<StreamSource>),
}

impl Source {
    /// A stream source.
    pub fn stream(stream: Box<dyn FrameStream>, fps: Option<f64>) -> Source {
        Source::Stream(Arc::new(StreamSource::new(stream, fps)))
    }

    /// The number of frames, when known in advance (not for streams).
    pub fn len(&self) -> Option<usize> {
        match self {
            Source::Simulator(s) => Some(s.frame_count()),
            Source::Sequence(l) => Some(l.records.len()),
            Source::Stream(_) => None,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }

    /// Capture time and belt speed of frame `k` (sources of known length).
    pub fn meta(&self, k: usize) -> Option<(f64, f64)> {
        match self {
            Source::Simulator(s) => {
                (k < s.frame_count()).then(|| (s.timestamp_s(k), s.belt_speed_m_s(k)))
            }
            Source::Sequence(l) => l.records.get(k).map(|r| (r.timestamp_s, r.belt_speed_m_s)),
            Source::Stream(_) => None,
        }
    }

    /// The frame rate the input states (for the gap check): the simulator's, a stream's.
    fn stated_fps(&self) -> Option<f64> {
        match self {
            Source::Simulator(s) => Some(s.config().motion.fps),
            Source::Sequence(l) => l.fps,
            Source::Stream(s) => s.fps,
        }
    }

    /// Frame `k` of a source of known length and the ROI to read in it (the simulator renders the
    /// ROI alone), with the remarks on it (another layout or file format than the sequence's).
    pub(crate) fn load(&self, k: usize, roi: Roi) -> Result<Loaded, (Kind, String)> {
        match self {
            Source::Simulator(s) => s
                .try_frame(k)
                .map(|f| (f.roi_image, Roi::full(roi.width, roi.height), Vec::new()))
                .map_err(|e| (Kind::Unreadable, format!("frame {k}: {e}"))),
            Source::Sequence(l) => {
                let Some(record) = l.records.get(k) else {
                    return Err((Kind::Unreadable, format!("frame {k}: not in the list")));
                };
                let path = l.path_of(record);
                let (frame, format) = frames::load_frame_and_format(&path)
                    .map_err(|e| (Kind::Unreadable, format!("frame {k}: {e}")))?;
                let mut notes = Vec::new();
                if let Some(reference) = &l.reference {
                    let shape = ImageShape {
                        format,
                        ..ImageShape::of_frame(&frame)
                    };
                    if (shape.width, shape.height) != (reference.width, reference.height) {
                        return Err((
                            Kind::OtherSize,
                            format!(
                                "frame {k}: {}: {}x{}, the sequence's frames are {}x{}",
                                path.display(),
                                shape.width,
                                shape.height,
                                reference.width,
                                reference.height
                            ),
                        ));
                    }
                    let other_format =
                        matches!((format, reference.format), (Some(a), Some(b)) if a != b);
                    if shape.channels != reference.channels || other_format {
                        notes.push((
                            Kind::OtherLayout,
                            format!(
                                "frame {k}: {}: {}, the sequence's frames are {}; processed as it is",
                                path.display(),
                                shape.describe(),
                                reference.describe()
                            ),
                        ));
                    }
                }
                Ok((frame, roi, notes))
            }
            Source::Stream(s) => Err((
                Kind::Unreadable,
                format!("frame {k}: {} is a stream, not read by index", s.name()),
            )),
        }
    }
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
    /// Warnings that belong to no single frame, raised at the end: the summaries of faults still
    /// going on at the last frame, the input's own end (a decoder's exit status). Not in `warnings`.
    pub closing_warnings: Vec<String>,
}

/// One frame for the workers: its index, time, speed, remarks, and the frame or how to get it.
struct Job {
    index: usize,
    t: f64,
    v: f64,
    captured: Instant,
    /// Warnings the input attached to the frame.
    warnings: Vec<String>,
    /// `None`: the worker loads frame `index` from the source; `Some`: read by the stream's thread.
    frame: Option<Result<Frame, String>>,
}

/// One frame out of an image-stage worker.
struct Detected {
    index: usize,
    t: f64,
    v: f64,
    /// When the feeder handed the frame over (see [`FrameOutput::captured`]).
    captured: Instant,
    /// Faults and remarks (kind, message) found on the way.
    notes: Vec<(Kind, String)>,
    /// Warnings the input attached to the frame, told as they are.
    input_warnings: Vec<String>,
    /// `None`: the frame was skipped (the reason is in `notes`).
    result: Option<(FrameFeatures, Option<::image::GrayImage>)>,
}

/// What the sink says after each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Runs source → image stage (parallel, results put back in frame order) → geometry (sequential) →
/// `sink` (on the calling thread). A feeder thread reads the input (frame indices of a sequence, or a
/// stream's decoded frames) into a bounded queue; workers decode and detect; bounded queues keep memory
/// flat. `stop` (e.g. Ctrl-C) ends the input early, and everything already read still reaches the
/// sink. A frame that fails (unreadable image, time going backwards, no laser line) becomes a warning
/// in its output (see [`faults`]: long faults are told at their start and summed up at their end);
/// the stream goes on.
pub fn run(
    source: &Source,
    config: &PipelineConfig,
    stop: &AtomicBool,
    mut sink: impl FnMut(FrameOutput) -> Flow,
) -> Result<(RunSummary, Reconstructor), PipelineError> {
    let n = match (source.len(), config.limit) {
        (Some(len), Some(l)) => Some(len.min(l)),
        (Some(len), None) => Some(len),
        (None, l) => l,
    };
    if n == Some(0) {
        return Err(PipelineError::NoFrames);
    }
    let stream = match source {
        Source::Stream(s) => Some(
            s.take()
                .ok_or_else(|| PipelineError::StreamUsed(s.name().to_owned()))?,
        ),
        _ => None,
    };
    let started = Instant::now();
    // A stream (a video, a camera) comes at its own pace; the others are paced here if asked.
    let pace = (config.realtime && stream.is_none())
        .then(|| source.meta(0).map(|(t0, _)| (started, t0)))
        .flatten();
    let roi = config.calibration.roi;
    let workers = config.workers.max(1);
    let sink_stop = AtomicBool::new(false);
    let (job_tx, job_rx) = bounded::<Job>(2 * workers);
    let (det_tx, det_rx) = bounded::<Detected>(4 * workers);
    let (out_tx, out_rx) = bounded::<FrameOutput>(16);

    let result = std::thread::scope(|scope| {
        let sink_stop = &sink_stop;
        let feeder = scope.spawn(move || feed(source, stream, n, pace, stop, sink_stop, job_tx));
        for _ in 0..workers {
            let (job_rx, det_tx) = (job_rx.clone(), det_tx.clone());
            scope.spawn(move || {
                for job in job_rx.iter() {
                    if det_tx.send(detect_job(source, config, roi, job)).is_err() {
                        break;
                    }
                }
            });
        }
        drop((job_rx, det_tx));

        let geometry = scope.spawn(move || geometry_loop(source, config, det_rx, out_tx));

        let mut summary = RunSummary::default();
        let mut read_all = true;
        for out in out_rx.iter() {
            summary.frames += 1;
            summary.features += out.features_px.len();
            summary.triangles += out.metrics.triangles;
            summary.cumulative_volume_m3 = out.metrics.cumulative_volume_m3;
            summary.belt_travel_mm = out.z_mm;
            summary.warnings += out.warnings.len();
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

/// The feeder: frame indices with their time and speed (sources of known length), or a stream's
/// frames, into the workers' queue. Returns the frames fed and the stream's closing remarks.
fn feed(
    source: &Source,
    mut stream: Option<Box<dyn FrameStream>>,
    n: Option<usize>,
    pace: Option<(Instant, f64)>,
    stop: &AtomicBool,
    sink_stop: &AtomicBool,
    job_tx: crossbeam_channel::Sender<Job>,
) -> (usize, Vec<String>) {
    let mut k = 0usize;
    let stopped = || stop.load(Ordering::Relaxed) || sink_stop.load(Ordering::Relaxed);
    loop {
        if stopped() || n.is_some_and(|n| k >= n) {
            break;
        }
        let job = match stream.as_mut() {
            Some(s) => match s.next_frame() {
                Some(f) => Job {
                    index: k,
                    t: f.timestamp_s,
                    v: f.belt_speed_m_s,
                    captured: Instant::now(),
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
                    captured: release_at(pace, t),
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
/// instant it is released: now, without pacing.
fn release_at(pace: Option<(Instant, f64)>, t: f64) -> Instant {
    if let Some((started, t0)) = pace
        && let Ok(due) = std::time::Duration::try_from_secs_f64((t - t0).max(0.0))
        && let Some(wait) = (started + due).checked_duration_since(Instant::now())
    {
        std::thread::sleep(wait);
    }
    Instant::now()
}

/// A worker's part: the frame (loaded here or handed over), its checks and the image stage.
fn detect_job(source: &Source, config: &PipelineConfig, roi: Roi, job: Job) -> Detected {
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
    let loaded = match job.frame {
        Some(Ok(frame)) => Ok((frame, roi, Vec::new())),
        Some(Err(e)) => Err((Kind::Unreadable, format!("{e}; frame skipped"))),
        None => source
            .load(k, roi)
            .map_err(|(kind, e)| (kind, format!("{e}; frame skipped"))),
    };
    let (frame, roi, notes) = match loaded {
        Ok(l) => l,
        Err(fault) => {
            det.notes.push(fault);
            return det;
        }
    };
    det.notes.extend(notes);
    let view = match RoiView::new(&frame, roi) {
        Ok(v) => v,
        Err(e) => {
            det.notes
                .push((Kind::Roi, format!("frame {k}: {e}; frame skipped")));
            return det;
        }
    };
    let threshold = config.image.preprocess.threshold;
    let share = faults::bright_share(&view, threshold);
    let gray =
        (config.image_every > 0 && k.is_multiple_of(config.image_every)).then(|| grayscale(&view));
    if share > faults::SATURATED_SHARE {
        det.notes.push((
            Kind::Saturated,
            format!(
                "frame {k}: saturated: {:.0} % of the ROI is above the threshold {threshold} (a laser line covers ~2 %): no row",
                100.0 * share
            ),
        ));
        det.result = Some((FrameFeatures::empty(), gray));
        return det;
    }
    // A bug in the image stage on one odd frame must not end the stream.
    match std::panic::catch_unwind(AssertUnwindSafe(|| stage::detect(&view, &config.image))) {
        Ok(features) => {
            if features.skeleton.is_empty() {
                det.notes.push((
                    Kind::NoLine,
                    format!(
                        "frame {k}: no laser line found (nothing above the threshold {threshold} in the ROI): no row"
                    ),
                ));
            } else {
                let kept = faults::dust_specks(&features.skeleton);
                let specks = kept + features.specks_left_out;
                if specks >= faults::DUSTY_SPECKS {
                    det.notes.push((
                        Kind::Dust,
                        format!(
                            "frame {k}: dusty: {specks} bright specks above the laser line ({} left out of the line, {kept} taken for it)",
                            features.specks_left_out
                        ),
                    ));
                }
            }
            det.result = Some((features, gray));
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            det.notes.push((
                Kind::StageFailed,
                format!("frame {k}: the image stage failed ({what}); frame skipped"),
            ));
        }
    }
    det
}

/// The sequential half: reorders the workers' results, checks the timing, reconstructs, measures.
/// Returns the reconstruction and the warnings left at the end (faults still going on).
fn geometry_loop(
    source: &Source,
    config: &PipelineConfig,
    det_rx: crossbeam_channel::Receiver<Detected>,
    out_tx: crossbeam_channel::Sender<FrameOutput>,
) -> (Reconstructor, Vec<String>) {
    let mut geometry: Option<GeometryStage> = None;
    let mut pending: BTreeMap<usize, Detected> = BTreeMap::new();
    let mut expected = 0usize;
    let mut timing = TimeCheck::new(source.stated_fps());
    let mut episodes = Episodes::default();
    'frames: for det in det_rx.iter() {
        pending.insert(det.index, det);
        while let Some(det) = pending.remove(&expected) {
            expected += 1;
            let Detected {
                index: k,
                t,
                v,
                captured,
                mut notes,
                input_warnings,
                result,
            } = det;
            let stage = geometry.get_or_insert_with(|| {
                GeometryStage::new(config, if t.is_finite() { t } else { 0.0 })
            });
            let verdict = timing.check(k, t, v);
            notes.extend(verdict.faults);
            // A frame that could not be read still moves the belt: it is pushed without points.
            let (features, gray) = result.unwrap_or_else(|| (FrameFeatures::empty(), None));
            let mut out = stage.process(config, k, t, v, features, gray);
            if verdict.rejected {
                // The reconstruction's own message says the same as the time check's.
                out.warnings.clear();
            }
            let mut warnings = input_warnings;
            warnings.extend(episodes.frame(k as u64, notes));
            warnings.append(&mut out.warnings);
            out.warnings = warnings;
            out.captured = Some(captured);
            if out_tx.send(out).is_err() {
                break 'frames;
            }
        }
    }
    let recon = geometry
        .map(GeometryStage::into_reconstructor)
        .unwrap_or_else(|| Reconstructor::new(config.geometry));
    (recon, episodes.finish())
}

/// Reads the frames of `source` one after the other on the calling thread (no image stage), for
/// callers that want them in memory (`flowtwin bench`): `each(k, t, v, frame and ROI or why not)`.
/// Returns the input's closing remarks.
pub fn read_frames(
    source: &Source,
    roi: Roi,
    limit: Option<usize>,
    mut each: impl FnMut(usize, f64, f64, Result<(Frame, Roi), String>) -> Flow,
) -> Result<Vec<String>, PipelineError> {
    let mut stream = match source {
        Source::Stream(s) => Some(
            s.take()
                .ok_or_else(|| PipelineError::StreamUsed(s.name().to_owned()))?,
        ),
        _ => None,
    };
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
                        .map(|(f, r, _)| (f, r))
                        .map_err(|(_, e)| e),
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

/// The geometry stage's state: the reconstruction (previous row, belt travel, surface) and the
/// flow meter. Everything else is a plain function of the frame.
pub struct GeometryStage {
    recon: Reconstructor,
    flow: FlowMeter,
    t_first: f64,
}

impl GeometryStage {
    /// `t_first`: the first frame's timestamp (the `capture_time` origin).
    pub fn new(config: &PipelineConfig, t_first: f64) -> GeometryStage {
        GeometryStage {
            recon: Reconstructor::new(config.geometry),
            flow: FlowMeter::new(config.bulk_density_kg_m3),
            t_first,
        }
    }

    pub fn reconstructor(&self) -> &Reconstructor {
        &self.recon
    }

    pub fn into_reconstructor(self) -> Reconstructor {
        self.recon
    }

    /// Frame `k` (captured at `t` s with the belt at `v` m/s) through the geometry stage.
    pub fn process(
        &mut self,
        config: &PipelineConfig,
        k: usize,
        t: f64,
        v: f64,
        detected: FrameFeatures,
        gray: Option<::image::GrayImage>,
    ) -> FrameOutput {
        frame_output(
            config,
            &mut self.recon,
            &mut self.flow,
            k,
            t,
            self.t_first,
            v,
            detected,
            gray,
        )
    }
}

/// The geometry of one frame, and the record of everything it produced.
#[allow(clippy::too_many_arguments)]
fn frame_output(
    config: &PipelineConfig,
    recon: &mut Reconstructor,
    flow: &mut FlowMeter,
    k: usize,
    t: f64,
    t_first: f64,
    v: f64,
    detected: FrameFeatures,
    gray: Option<::image::GrayImage>,
) -> FrameOutput {
    let cal = &config.calibration;
    let t0 = Instant::now();
    let pixels: Vec<(f64, f64)> = detected
        .features
        .iter()
        .map(|p| (p.u as f64, p.v as f64))
        .collect();
    // Projected once: the row the reconstruction meshes and the profile the outputs show.
    let profile = project_pixels(cal, &pixels, PixelOrigin::Roi);
    let mut warnings = Vec::new();
    let geo = match recon.push(t, v, profile.clone()) {
        Ok(g) => {
            if let Some(hole) = g.hole_mm {
                let max = recon.params().max_span_mm;
                match recon.holes_in_a_row() {
                    1 => warnings.push(format!(
                        "frame {k}: {hole:.0} mm of belt since the last meshed row (more than --max-span {max:.0} mm): \
                         the surface leaves a hole there; the volume is interpolated across it"
                    )),
                    HOLES_REPORTED => warnings.push(format!(
                        "frame {k}: {HOLES_REPORTED} rows in a row each {hole:.0} mm or so apart, more than --max-span {max:.0} mm: \
                         no surface is built; if the belt moves that far between frames, raise --max-span \
                         (further holes are not reported until rows join again)"
                    )),
                    _ => {}
                }
            }
            Some(g)
        }
        Err(e) => {
            warnings.push(format!("frame {k}: {e}; no rows added"));
            None
        }
    };
    let z_mm = geo.as_ref().map_or(recon.travel().z_mm(), |g| g.z_mm);
    let dense: Vec<(f64, f64)> = detected
        .centre_line
        .iter()
        .map(|p| (p.u as f64, p.v as f64))
        .collect();
    let dense_profile = project_pixels(cal, &dense, PixelOrigin::Roi);
    let section = config
        .belt
        .as_ref()
        .map(|belt| cross_section(&dense_profile, belt));
    let area = section.map_or(0.0, |s| s.area_mm2);
    let sample = if geo.is_some() {
        flow.push(z_mm, area, v)
    } else {
        flow.push(z_mm, 0.0, 0.0)
    };
    let geometry_us = t0.elapsed().as_secs_f64() * 1e6;
    let (interpolated, strip) = match geo {
        Some(g) => {
            let rows = g
                .interpolated_rows
                .into_iter()
                .map(|r| (r.z_mm, r.points))
                .collect();
            (rows, g.strip)
        }
        None => (Vec::new(), Default::default()),
    };
    let skeleton_px = detected.skeleton.len();
    let interpolated_points = interpolated
        .iter()
        .map(|(_, p): &(f64, Vec<PlanePoint>)| p.len())
        .sum();
    FrameOutput {
        index: k as u64,
        capture_time_s: t - t_first,
        belt_speed_m_s: v,
        z_mm,
        roi: cal.roi,
        roi_gray: gray,
        binary: detected.binary,
        skeleton: config.keep_skeleton.then_some(detected.skeleton),
        features_px: detected.features,
        profile,
        dense_profile,
        interpolated,
        mesh: (!strip.chunk.is_empty()).then_some(strip.chunk),
        cross_section: section,
        mass_flow_t_h: config.bulk_density_kg_m3.map(|_| sample.mass_flow_t_h),
        metrics: FrameMetrics {
            frame: k as u64,
            timestamp_s: t,
            z_mm,
            skeleton_px,
            features: pixels.len(),
            interpolated: interpolated_points,
            triangles: strip.triangles,
            area_mm2: area,
            volume_flow_m3_h: sample.volume_flow_m3_h,
            cumulative_volume_m3: sample.cumulative_volume_m3,
            image_stage_us: detected.timings.total_us(),
            geometry_stage_us: geometry_us,
        },
        warnings,
        captured: None,
    }
}
