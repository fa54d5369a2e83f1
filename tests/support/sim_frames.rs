//! Simulator frames through the real stages one at a time (image stage, then the pipeline's
//! `GeometryStage`), for the recording tests and `examples/record_sim.rs`.

#![allow(dead_code)]

use std::sync::Arc;

use flowtwin_core::geometry::cloud::PlanePoint;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::preprocess::{RoiView, grayscale};
use flowtwin_core::image::stage::{ImageParams, detect};
use flowtwin_pipeline::{Detection, FrameOutput, GeometryStage, PipelineConfig};
use flowtwin_sim::Simulator;

pub struct SimDriver {
    pub sim: Arc<Simulator>,
    config: PipelineConfig,
    geometry: GeometryStage,
    pub image_every: u64,
    pub keep_binary: bool,
}

impl SimDriver {
    pub fn new(preset: &str, seed: u64) -> SimDriver {
        let sim = Arc::new(Simulator::from_preset(preset, seed).expect("preset"));
        let h = sim.belt_half_extent_mm();
        let pts: Vec<PlanePoint> = (0..=100)
            .map(|i| {
                let x = -h + 2.0 * h * f64::from(i) / 100.0;
                PlanePoint::new(x, sim.belt_y(x))
            })
            .collect();
        let config = PipelineConfig {
            image: ImageParams::default(),
            geometry: GeometryParams::default(),
            calibration: sim.calibration().clone(),
            belt: BeltProfile::new(pts).ok(),
            bulk_density_kg_m3: Some(1600.0),
            image_every: 10,
            keep_skeleton: true,
            workers: 1,
            limit: None,
            realtime: false,
        };
        let geometry = GeometryStage::new(&config, sim.timestamp_s(0));
        SimDriver {
            sim,
            config,
            geometry,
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
        let view = RoiView::full(&sf.roi_image).expect("roi view");
        let params = ImageParams {
            keep_binary: self.keep_binary,
            ..self.config.image
        };
        let detected = detect(&view, &params);
        let roi_gray = (k as u64)
            .is_multiple_of(self.image_every)
            .then(|| grayscale(&view));
        let mut detection = Detection::new(k, sf.timestamp_s, sf.belt_speed_m_s, detected);
        detection.gray = roi_gray;
        self.geometry.process(&self.config, detection)
    }
}
