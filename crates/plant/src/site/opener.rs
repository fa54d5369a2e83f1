//! Opens a conveyor's source as its site file says: the simulator (tared once on its own empty
//! belt), a frames directory or a video, with the pipeline settings `flowtwin run` uses by default
//! (the library's defaults), and the belt speed from a topic when the site names one.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_io::FrameSource;
use flowtwin_io::recorded::{RecordedInput, Recording};
use flowtwin_pipeline::PipelineConfig;
use flowtwin_sim::endless::EndlessSim;

use crate::config::{ConveyorSection, SourceSpec};
use crate::plan::{OpenError, OpenedSource, SourceOpener};
use crate::speed::{SpeedCell, SpeedFromTopic};

/// One conveyor's source.
pub(super) struct Opener {
    pub name: String,
    pub spec: SourceSpec,
    pub conveyor: ConveyorSection,
    pub speed: Option<SpeedCell>,
    /// The belt tared on a simulated conveyor's empty belt, once.
    pub tared: Mutex<Option<BeltProfile>>,
}

impl SourceOpener for Opener {
    fn open(&self, stop: &AtomicBool) -> Result<OpenedSource, OpenError> {
        let mut opened = match &self.spec {
            SourceSpec::Sim { preset, seed } => self.open_sim(preset, *seed, stop)?,
            SourceSpec::Frames(dir) => self.open_recorded(Recording::Frames(dir.clone()))?,
            SourceSpec::Video(url) => self.open_recorded(Recording::Video(url.clone()))?,
        };
        if let Some(cell) = &self.speed {
            opened.source = Arc::new(SpeedFromTopic::new(opened.source, cell.clone()));
        }
        opened.config.limit = None;
        Ok(opened)
    }
}

impl Opener {
    fn base_config(&self, calibration: Calibration) -> PipelineConfig {
        let mut geometry = GeometryParams::default();
        geometry.surface.keep_mm = Some(self.conveyor.conveyor_m * 1000.0);
        let mut config = PipelineConfig::new(ImageParams::default(), geometry, calibration);
        config.bulk_density_kg_m3 = self.conveyor.density_t_m3.map(|d| d * 1000.0);
        config.workers = self.conveyor.workers;
        config.realtime = self.conveyor.realtime;
        config
    }

    fn belt(&self) -> Result<Option<BeltProfile>, OpenError> {
        Ok(self
            .conveyor
            .belt
            .as_deref()
            .map(BeltProfile::load)
            .transpose()?)
    }

    /// The endless simulated conveyor; without a belt file, its own empty belt tared the first time.
    fn open_sim(
        &self,
        preset: &str,
        seed: u64,
        stop: &AtomicBool,
    ) -> Result<OpenedSource, OpenError> {
        let sim = EndlessSim::new(preset, seed)?;
        let mut config = self.base_config(sim.calibration().clone());
        config.belt = self.belt()?;
        if config.belt.is_none() {
            // A poisoned lock still holds a whole profile or none.
            let mut tared = self.tared.lock().unwrap_or_else(|p| p.into_inner());
            if tared.is_none() {
                let first = sim.first_chunk()?;
                let t = flowtwin_sim::tare::tare_simulated(
                    &first,
                    &config,
                    flowtwin_pipeline::tare::DEFAULT_STEP_MM,
                    stop,
                )
                .map_err(|e| format!("cannot tare the simulated empty belt: {e}"))?;
                *tared = Some(t.belt);
            }
            config.belt = tared.clone();
        }
        Ok(OpenedSource {
            source: Arc::new(sim) as Arc<dyn FrameSource>,
            config,
            warnings: Vec::new(),
        })
    }

    /// The conveyor's frames directory or video, with its pipeline settings and remarks.
    fn open_recorded(&self, recording: Recording) -> Result<OpenedSource, OpenError> {
        let input = self.recorded(recording).open()?;
        let mut config = self.base_config(input.calibration.clone());
        config.belt = self.belt()?;
        let mut warnings = input.warnings;
        if config.belt.is_none() {
            warnings.push(format!(
                "no belt profile (belt = \"belt.toml\" from `flowtwin tare`): {} measures no cross-section",
                self.name
            ));
        }
        Ok(OpenedSource {
            source: input.source,
            config,
            warnings,
        })
    }

    /// The conveyor's frames directory or video, as its site file names them.
    fn recorded(&self, recording: Recording) -> RecordedInput {
        let c = &self.conveyor;
        let mut input = RecordedInput::new(recording);
        input.calibration = c.calibration.clone();
        input.fps = c.fps;
        input.speed_m_s = c.speed_m_s;
        input.speed_csv = c.speed_csv.clone();
        // A speed from a topic replaces the frames' own: any valid one opens the input.
        if self.speed.is_some() {
            input.speed_m_s = Some(1.0);
        }
        if let Recording::Video(v) = &input.recording
            && v.starts_with("/dev/video")
        {
            input.video_format = Some("v4l2".into());
        }
        input
    }
}
