//! The sequential half of the pipeline: the workers' results back in frame order, the timing checked,
//! each frame reconstructed and measured into its [`FrameOutput`].

use std::collections::BTreeMap;
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender};

use flowtwin_core::geometry::cloud::{PixelOrigin, PlanePoint, project_pixels};
use flowtwin_core::geometry::measure::{FlowMeter, FlowSample, cross_section};
use flowtwin_core::geometry::reconstruct::{FrameGeometry, Reconstructor};
use flowtwin_core::image::stage::FrameFeatures;
use flowtwin_io::FrameSource;
use flowtwin_io::export::{FrameMetrics, FrameStatus};

use super::detect::Detected;
use super::faults::{self, Episodes, TimeCheck};
use super::{FrameOutput, PipelineConfig};

/// Holes in a row after which they are reported once more (as a likely setting) and then not again.
const HOLES_REPORTED: usize = 3;

/// Reorders the workers' results, checks the timing, reconstructs and measures each frame into
/// `out`. Returns the reconstruction and the warnings left at the end (faults still going on).
pub(super) fn run(
    source: &dyn FrameSource,
    config: &PipelineConfig,
    detected: Receiver<Detected>,
    out: Sender<FrameOutput>,
) -> (Reconstructor, Vec<String>) {
    let mut stage: Option<GeometryStage> = None;
    let mut pending: BTreeMap<usize, Detected> = BTreeMap::new();
    let mut expected = 0usize;
    let mut timing = TimeCheck::new(source.stated_fps());
    let mut episodes = Episodes::default();
    'frames: for det in detected.iter() {
        pending.insert(det.index, det);
        while let Some(mut det) = pending.remove(&expected) {
            expected += 1;
            let (k, t, v) = (det.index, det.t, det.v);
            let stage = stage.get_or_insert_with(|| {
                GeometryStage::new(config, if t.is_finite() { t } else { 0.0 })
            });
            let verdict = timing.check(k, t, v);
            // The time on the corrected base (the clock may have jumped before).
            let t = verdict.t;
            det.notes.extend(verdict.faults);
            let status = faults::frame_status(&det.notes);
            // A frame that could not be read still moves the belt: it is pushed without points.
            let (features, gray) = det
                .result
                .take()
                .unwrap_or_else(|| (FrameFeatures::empty(), None));
            let detection = Detection {
                index: k,
                timestamp_s: t,
                belt_speed_m_s: v,
                features,
                gray,
                status,
            };
            let mut frame = stage.process(config, detection);
            if verdict.rejected {
                // The reconstruction's own message says the same as the time check's.
                frame.warnings.clear();
            }
            let mut warnings = det.input_warnings;
            warnings.extend(episodes.frame(k as u64, det.notes));
            warnings.append(&mut frame.warnings);
            frame.warnings = warnings;
            frame.captured = Some(det.captured);
            if out.send(frame).is_err() {
                break 'frames;
            }
        }
    }
    let recon = stage
        .map(GeometryStage::into_reconstructor)
        .unwrap_or_else(|| Reconstructor::new(config.geometry));
    (recon, episodes.finish())
}

/// One frame out of the image stage, for [`GeometryStage::process`].
#[derive(Debug, Clone)]
pub struct Detection {
    pub index: usize,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
    pub features: FrameFeatures,
    /// The grayscale ROI, when it is to be logged.
    pub gray: Option<::image::GrayImage>,
    /// What the checks so far made of the frame.
    pub status: FrameStatus,
}

impl Detection {
    /// A frame detected without faults: `ok`, or `no-line` when its skeleton is empty.
    pub fn new(
        index: usize,
        timestamp_s: f64,
        belt_speed_m_s: f64,
        features: FrameFeatures,
    ) -> Self {
        let status = if features.skeleton.is_empty() {
            FrameStatus::NoLine
        } else {
            FrameStatus::Ok
        };
        Detection {
            index,
            timestamp_s,
            belt_speed_m_s,
            features,
            gray: None,
            status,
        }
    }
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
            recon: Reconstructor::new(config.geometry).placed_by(&config.calibration),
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

    /// One frame through the geometry: its row placed, interpolated and meshed, its cross-section
    /// and flow measured; the record of everything it produced.
    pub fn process(&mut self, config: &PipelineConfig, det: Detection) -> FrameOutput {
        let cal = &config.calibration;
        let (k, t, v) = (det.index, det.timestamp_s, det.belt_speed_m_s);
        let mut status = det.status;
        let started = Instant::now();
        // Projected once: the row the reconstruction meshes and the profile the outputs show.
        let profile = project_pixels(cal, &pixel_coords(&det.features.features), PixelOrigin::Roi);
        let mut warnings = Vec::new();
        let geo = self.place((k, t, v), &profile, &mut status, &mut warnings);
        let z_mm = geo.as_ref().map_or(self.recon.travel().z_mm(), |g| g.z_mm);
        let dense_profile = project_pixels(
            cal,
            &pixel_coords(&det.features.centre_line),
            PixelOrigin::Roi,
        );
        let section = config
            .belt
            .as_ref()
            .map(|belt| cross_section(&dense_profile, belt));
        let area = section.map_or(0.0, |s| s.area_mm2);
        // A frame that measured nothing leaves the flow meter alone: the next measured frame's
        // cross-section is joined to the last one's across it.
        let sample = if status.is_skipped() || matches!(status, FrameStatus::Rejected(_)) {
            self.flow.current()
        } else {
            let (area, v) = if geo.is_some() { (area, v) } else { (0.0, 0.0) };
            self.flow.push(z_mm, area, v)
        };
        let geometry_us = started.elapsed().as_secs_f64() * 1e6;
        let (interpolated, strip) = geo.map_or_else(Default::default, |g| {
            let rows: Vec<(f64, Vec<PlanePoint>)> = g
                .interpolated_rows
                .into_iter()
                .map(|r| (r.z_mm, r.points))
                .collect();
            (rows, g.strip)
        });
        let metrics = FrameMetrics {
            frame: k as u64,
            timestamp_s: t,
            z_mm,
            skeleton_px: det.features.skeleton.len(),
            features: det.features.features.len(),
            interpolated: interpolated.iter().map(|(_, p)| p.len()).sum(),
            triangles: strip.triangles,
            area_mm2: area,
            volume_flow_m3_h: sample.volume_flow_m3_h,
            cumulative_volume_m3: sample.cumulative_volume_m3,
            image_stage_us: det.features.timings.total_us(),
            geometry_stage_us: geometry_us,
            status,
        };
        FrameOutput {
            index: k as u64,
            capture_time_s: t - self.t_first,
            belt_speed_m_s: v,
            z_mm,
            roi: cal.roi,
            roi_gray: det.gray,
            binary: det.features.binary,
            skeleton: config.keep_skeleton.then_some(det.features.skeleton),
            features_px: det.features.features,
            profile,
            dense_profile,
            interpolated,
            mesh: (!strip.chunk.is_empty()).then_some(strip.chunk),
            coarse_mesh: strip.coarse.filter(|m| !m.is_empty()),
            surface_piece: self.recon.take_evicted(),
            cross_section: section,
            mass_flow_t_h: mass_flow(config, &sample),
            metrics,
            warnings,
            captured: None,
        }
    }

    /// Frame `k`'s row (time `t` s, belt at `v` m/s) pushed into the reconstruction, unless the frame's
    /// time or speed was refused
    /// (it never reaches the belt travel); a row the belt travel refuses rejects the frame.
    fn place(
        &mut self,
        (k, t, v): (usize, f64, f64),
        profile: &[PlanePoint],
        status: &mut FrameStatus,
        warnings: &mut Vec<String>,
    ) -> Option<FrameGeometry> {
        if matches!(status, FrameStatus::Rejected(_)) {
            return None;
        }
        match self.recon.push(t, v, profile.to_vec()) {
            Ok(g) => {
                warnings.extend(self.hole_warning(k, &g));
                Some(g)
            }
            Err(e) => {
                warnings.push(format!("frame {k}: {e}; no rows added"));
                if *status == FrameStatus::Ok {
                    *status = FrameStatus::Rejected("refused by the belt travel");
                }
                None
            }
        }
    }

    /// A hole in the surface (rows too far apart to join) is told at the first, once more as a likely
    /// setting after a few in a row, then not until rows join again.
    fn hole_warning(&self, k: usize, g: &FrameGeometry) -> Option<String> {
        let hole = g.hole_mm?;
        let max = self.recon.params().max_span_mm;
        match self.recon.holes_in_a_row() {
            1 => Some(format!(
                "frame {k}: {hole:.0} mm of belt since the last meshed row (more than --max-span {max:.0} mm): \
                 the surface leaves a hole there; the volume is interpolated across it"
            )),
            HOLES_REPORTED => Some(format!(
                "frame {k}: {HOLES_REPORTED} rows in a row each {hole:.0} mm or so apart, more than --max-span {max:.0} mm: \
                 no surface is built; if the belt moves that far between frames, raise --max-span \
                 (further holes are not reported until rows join again)"
            )),
            _ => None,
        }
    }
}

fn pixel_coords(points: &[flowtwin_core::image::features::PixelPoint]) -> Vec<(f64, f64)> {
    points.iter().map(|p| (p.u as f64, p.v as f64)).collect()
}

fn mass_flow(config: &PipelineConfig, sample: &FlowSample) -> Option<f64> {
    config.bulk_density_kg_m3.map(|_| sample.mass_flow_t_h)
}
