//! The simulator as one more input of the pipeline: frames rendered on demand, the ROI alone.

use crate::Simulator;
use flowtwin_core::frame::Roi;
use flowtwin_io::{FrameFault, FrameSource, SourceFrame};

impl FrameSource for Simulator {
    fn name(&self) -> &str {
        &self.config().name
    }

    fn frame_count(&self) -> Option<usize> {
        Some(Simulator::frame_count(self))
    }

    fn stated_fps(&self) -> Option<f64> {
        Some(self.config().motion.fps)
    }

    fn meta(&self, k: usize) -> Option<(f64, f64)> {
        (k < Simulator::frame_count(self)).then(|| (self.timestamp_s(k), self.belt_speed_m_s(k)))
    }

    /// The simulator renders the ROI alone: the whole buffer is read.
    fn load(&self, k: usize, roi: Roi) -> Result<SourceFrame, FrameFault> {
        self.try_frame(k)
            .map(|f| SourceFrame {
                frame: f.roi_image,
                roi: Roi::full(roi.width, roi.height),
                remarks: Vec::new(),
            })
            .map_err(|e| FrameFault::unreadable(format!("frame {k}: {e}")))
    }

    fn crop(&self) -> Option<Roi> {
        Some(self.calibration().roi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SceneConfig;

    #[test]
    fn frames_come_by_index_with_their_clock() {
        let mut config = SceneConfig::preset("low-speed").expect("preset");
        config.frames = 3;
        let sim = Simulator::new(&config, 5).expect("scene");
        let source: &dyn FrameSource = &sim;
        assert_eq!(source.frame_count(), Some(3));
        assert_eq!(source.stated_fps(), Some(60.0));
        let (t1, v1) = source.meta(1).expect("frame 1");
        assert!((t1 - 1.0 / 60.0).abs() < 1e-6 && (v1 - 1.2).abs() < 1e-9);
        assert!(source.meta(3).is_none());
        let roi = sim.calibration().roi;
        let f = source.load(2, roi).expect("rendered");
        assert_eq!((f.frame.width(), f.frame.height()), (roi.width, roi.height));
        assert_eq!(f.roi, Roi::full(roi.width, roi.height));
        assert_eq!(source.crop(), Some(roi));
        assert!(source.load(3, roi).unwrap_err().message.contains("frame 3"));
        assert!(source.open_stream().expect("indexed").is_none());
    }
}
