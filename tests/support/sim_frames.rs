//! A minimal stand-in for the pipeline: simulator → image stage → geometry → `FrameOutput`s, for the
//! recording tests and `examples/record_sim.rs` (the real pipeline is `flowtwin::pipeline`).

#![allow(dead_code)]

use std::time::Instant;

use flowtwin::geometry::cloud::{PixelOrigin, PlanePoint, project_pixels};
use flowtwin::geometry::export::FrameMetrics;
use flowtwin::geometry::measure::{BeltProfile, FlowMeter, cross_section};
use flowtwin::geometry::reconstruct::{GeometryParams, Reconstructor};
use flowtwin::image::preprocess::{RoiView, grayscale};
use flowtwin::image::stage::{ImageParams, detect};
use flowtwin::pipeline::FrameOutput;
use flowtwin::sim::Simulator;

pub struct SimDriver {
    pub sim: Simulator,
    rec: Reconstructor,
    params: ImageParams,
    belt: Option<BeltProfile>,
    flow: FlowMeter,
    pub image_every: u64,
    pub keep_binary: bool,
}

impl SimDriver {
    pub fn new(preset: &str, seed: u64) -> SimDriver {
        let sim = Simulator::from_preset(preset, seed).expect("preset");
        let h = sim.belt_half_extent_mm();
        let pts: Vec<PlanePoint> = (0..=100)
            .map(|i| {
                let x = -h + 2.0 * h * f64::from(i) / 100.0;
                PlanePoint::new(x, sim.belt_y(x))
            })
            .collect();
        let belt = BeltProfile::new(pts).ok();
        SimDriver {
            sim,
            rec: Reconstructor::new(GeometryParams::default()),
            params: ImageParams::default(),
            belt,
            flow: FlowMeter::new(Some(1600.0)),
            image_every: 10,
            keep_binary: false,
        }
    }

    pub fn frame_count(&self) -> usize {
        self.sim.frame_count()
    }

    /// Frame `k` through the stages (frames must come in order).
    pub fn frame(&mut self, k: usize) -> FrameOutput {
        let sf = self.sim.frame(k);
        let cal = self.sim.calibration().clone();
        let t0 = Instant::now();
        let view = RoiView::full(&sf.roi_image).expect("roi view");
        let params = ImageParams {
            keep_binary: self.keep_binary,
            ..self.params
        };
        let ff = detect(&view, &params);
        let image_us = t0.elapsed().as_secs_f64() * 1e6;
        let roi_gray = (k as u64)
            .is_multiple_of(self.image_every)
            .then(|| grayscale(&view));
        let pixels: Vec<(f64, f64)> = ff
            .features
            .iter()
            .map(|p| (f64::from(p.u), f64::from(p.v)))
            .collect();
        let t1 = Instant::now();
        let profile = project_pixels(&cal, &pixels, PixelOrigin::Roi);
        let g = self
            .rec
            .push(sf.timestamp_s, sf.belt_speed_m_s, profile.clone())
            .expect("geometry");
        let geometry_us = t1.elapsed().as_secs_f64() * 1e6;
        let cs = self.belt.as_ref().map(|b| cross_section(&profile, b));
        let sample = self.flow.push(
            g.z_mm,
            cs.as_ref().map_or(0.0, |c| c.area_mm2),
            sf.belt_speed_m_s,
        );
        let mesh = (!g.strip.chunk.is_empty()).then(|| g.strip.chunk.clone());
        FrameOutput {
            index: k as u64,
            capture_time_s: sf.timestamp_s,
            belt_speed_m_s: sf.belt_speed_m_s,
            z_mm: g.z_mm,
            roi: cal.roi,
            roi_gray,
            binary: ff.binary,
            skeleton: Some(ff.skeleton.clone()),
            features_px: ff.features.clone(),
            profile,
            interpolated: g
                .interpolated_rows
                .iter()
                .map(|r| (r.z_mm, r.points.clone()))
                .collect(),
            mesh,
            cross_section: cs,
            mass_flow_t_h: Some(sample.mass_flow_t_h),
            metrics: FrameMetrics {
                frame: k as u64,
                timestamp_s: sf.timestamp_s,
                z_mm: g.z_mm,
                skeleton_px: ff.skeleton.len(),
                features: ff.features.len(),
                interpolated: g.interpolated,
                triangles: g.strip.triangles,
                area_mm2: sample.area_mm2,
                volume_flow_m3_h: sample.volume_flow_m3_h,
                cumulative_volume_m3: sample.cumulative_volume_m3,
                image_stage_us: image_us,
                geometry_stage_us: geometry_us,
            },
            warnings: if ff.features.is_empty() {
                vec![format!("frame {k}: no laser line found")]
            } else {
                Vec::new()
            },
        }
    }
}
