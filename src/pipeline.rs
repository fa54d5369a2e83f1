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

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use crossbeam_channel::bounded;

use crate::geometry::calibration::Calibration;
use crate::geometry::cloud::{PixelOrigin, project_pixels};
use crate::geometry::measure::{BeltProfile, FlowMeter, cross_section};
use crate::geometry::reconstruct::{GeometryParams, Reconstructor};
use crate::image::Frame;
use crate::image::preprocess::{RoiView, grayscale};
use crate::image::stage::{self, FrameFeatures, ImageParams};
use crate::io::frames::{self, FrameList};
use crate::sim::Simulator;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("the input has no frames")]
    NoFrames,
    #[error("a pipeline thread failed: {0}")]
    Thread(String),
}

/// Where frames come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// Rendered in memory by the simulator (its ROI-sized buffers).
    Simulator(Arc<Simulator>),
    /// A frame-sequence directory, decoded by the workers.
    Sequence(Arc<FrameList>),
}

impl Source {
    pub fn len(&self) -> usize {
        match self {
            Source::Simulator(s) => s.frame_count(),
            Source::Sequence(l) => l.records.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Capture time and belt speed of frame `k`.
    pub fn meta(&self, k: usize) -> (f64, f64) {
        match self {
            Source::Simulator(s) => (s.timestamp_s(k), s.belt_speed_m_s(k)),
            Source::Sequence(l) => (l.records[k].timestamp_s, l.records[k].belt_speed_m_s),
        }
    }

    /// Frame `k` and the ROI to read in it (the simulator renders the ROI alone).
    fn load(&self, k: usize, roi: Roi) -> Result<(Frame, Roi), String> {
        match self {
            Source::Simulator(s) => s
                .try_frame(k)
                .map(|f| (f.roi_image, Roi::full(roi.width, roi.height)))
                .map_err(|e| format!("frame {k}: {e}")),
            Source::Sequence(l) => {
                let path = l.path_of(&l.records[k]);
                frames::load_frame(&path)
                    .map(|f| (f, roi))
                    .map_err(|e| format!("frame {k}: {e}"))
            }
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
}

/// One frame out of an image-stage worker.
struct Detected {
    index: usize,
    captured: Instant,
    result: Result<(FrameFeatures, Option<::image::GrayImage>), String>,
}

/// What the sink says after each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Runs source → image stage (parallel, results put back in frame order) → geometry (sequential) →
/// `sink` (on the calling thread). Bounded queues keep memory flat; `stop` (e.g. Ctrl-C) ends the
/// input early, and everything already read still reaches the sink. A frame that fails (unreadable
/// image, time going backwards) becomes a warning in the next output; the stream goes on.
pub fn run(
    source: &Source,
    config: &PipelineConfig,
    stop: &AtomicBool,
    mut sink: impl FnMut(FrameOutput) -> Flow,
) -> Result<(RunSummary, Reconstructor), PipelineError> {
    let n = config.limit.map_or(source.len(), |l| l.min(source.len()));
    if n == 0 {
        return Err(PipelineError::NoFrames);
    }
    let started = Instant::now();
    let t_first = source.meta(0).0;
    let roi = config.calibration.roi;
    let workers = config.workers.max(1);
    let next = AtomicUsize::new(0);
    let sink_stop = AtomicBool::new(false);
    let (det_tx, det_rx) = bounded::<Detected>(4 * workers);
    let (out_tx, out_rx) = bounded::<FrameOutput>(16);

    let result = std::thread::scope(|scope| {
        for _ in 0..workers {
            let det_tx = det_tx.clone();
            let (next, sink_stop) = (&next, &sink_stop);
            scope.spawn(move || {
                loop {
                    if stop.load(Ordering::Relaxed) || sink_stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= n {
                        break;
                    }
                    if config.realtime {
                        let due = (source.meta(k).0 - t_first).max(0.0);
                        if let Some(wait) = std::time::Duration::try_from_secs_f64(due)
                            .ok()
                            .and_then(|d| (started + d).checked_duration_since(Instant::now()))
                        {
                            std::thread::sleep(wait);
                        }
                    }
                    let captured = Instant::now();
                    let result = source.load(k, roi).and_then(|(frame, roi)| {
                        let view =
                            RoiView::new(&frame, roi).map_err(|e| format!("frame {k}: {e}"))?;
                        let gray = (config.image_every > 0 && k % config.image_every == 0)
                            .then(|| grayscale(&view));
                        Ok((stage::detect(&view, &config.image), gray))
                    });
                    let det = Detected {
                        index: k,
                        captured,
                        result,
                    };
                    if det_tx.send(det).is_err() {
                        break;
                    }
                }
            });
        }
        drop(det_tx);

        let geometry = scope.spawn(move || geometry_loop(source, config, det_rx, out_tx));

        let mut summary = RunSummary::default();
        for out in out_rx.iter() {
            summary.frames += 1;
            summary.features += out.features_px.len();
            summary.triangles += out.metrics.triangles;
            summary.cumulative_volume_m3 = out.metrics.cumulative_volume_m3;
            summary.belt_travel_mm = out.z_mm;
            summary.warnings += out.warnings.len();
            if sink(out) == Flow::Stop {
                sink_stop.store(true, Ordering::Relaxed);
                break;
            }
        }
        drop(out_rx);
        let recon = geometry
            .join()
            .map_err(|_| PipelineError::Thread("the geometry thread panicked".into()))?;
        Ok::<_, PipelineError>((summary, recon))
    });
    let (mut summary, recon) = result?;
    summary.wall_s = started.elapsed().as_secs_f64();
    summary.stopped_early = summary.frames < n;
    Ok((summary, recon))
}

/// The sequential half: reorders the workers' results, reconstructs, measures.
fn geometry_loop(
    source: &Source,
    config: &PipelineConfig,
    det_rx: crossbeam_channel::Receiver<Detected>,
    out_tx: crossbeam_channel::Sender<FrameOutput>,
) -> Reconstructor {
    let mut geometry = GeometryStage::new(config, source.meta(0).0);
    let mut pending: BTreeMap<usize, Detected> = BTreeMap::new();
    let mut expected = 0usize;
    for det in det_rx.iter() {
        pending.insert(det.index, det);
        while let Some(det) = pending.remove(&expected) {
            expected += 1;
            let k = det.index;
            let (t, v) = source.meta(k);
            let captured = det.captured;
            // A frame that could not be read still moves the belt: it is pushed without points.
            let (features, gray, warning) = match det.result {
                Ok((f, g)) => (f, g, None),
                Err(e) => (
                    FrameFeatures::empty(),
                    None,
                    Some(format!("{e}; frame skipped")),
                ),
            };
            let mut out = geometry.process(config, k, t, v, features, gray);
            out.warnings.splice(0..0, warning);
            out.captured = Some(captured);
            if out_tx.send(out).is_err() {
                break;
            }
        }
    }
    geometry.into_reconstructor()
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
        Ok(g) => Some(g),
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
