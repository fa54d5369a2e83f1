//! The belt of a simulated scene learned as a user would learn a real one: [`flowtwin_pipeline::tare::tare_source`]
//! on an empty recording of the same conveyor, with the scene's camera and the run's image stage.

use std::sync::atomic::AtomicBool;

use crate::{SimError, Simulator};
use flowtwin_pipeline::PipelineConfig;
use flowtwin_pipeline::tare::{TareError, TareOutcome, tare_source};

/// The empty-belt recording of a simulated scene uses the scene's seed plus this (another recording
/// of the same conveyor).
pub const TARE_SEED_OFFSET: u64 = 1000;

#[derive(Debug, thiserror::Error)]
pub enum SimTareError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Tare(#[from] TareError),
    #[error("the empty-belt preset's camera differs from `{0}`'s: a tare needs the same camera")]
    OtherCamera(String),
}

/// [`tare_source`] on an empty recording of `sim`'s conveyor ([`crate::SceneConfig::emptied`],
/// seed + [`TARE_SEED_OFFSET`]) with `config`'s image stage and the scene's calibration, averaged on
/// the grid `x = k · step_mm`. `stop` ends it early (Ctrl-C).
pub fn tare_simulated(
    sim: &Simulator,
    config: &PipelineConfig,
    step_mm: f64,
    stop: &AtomicBool,
) -> Result<TareOutcome, SimTareError> {
    let empty = Simulator::new(
        &sim.config().emptied()?,
        sim.seed().wrapping_add(TARE_SEED_OFFSET),
    )?;
    if empty.calibration() != sim.calibration() {
        return Err(SimTareError::OtherCamera(sim.config().name.clone()));
    }
    let config = PipelineConfig {
        calibration: sim.calibration().clone(),
        ..config.clone()
    };
    Ok(tare_source(&empty, &config, step_mm, stop)?)
}
