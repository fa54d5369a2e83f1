//! The conveyor simulator: a laser-line camera over a belt carrying bulk material, with ground truth.
//!
//! The default input of `flowtwin run`, the source of test data, and the ground truth the paper did
//! not have. One [`SceneConfig`] (a preset from `assets/presets/`, see [`SceneConfig::preset`])
//! describes the belt, its speed over time, the material, the camera, the laser and the image
//! defects; [`Simulator::new`] builds the scene once (the surface height field, the frame clock,
//! the noise fields) and then renders any frame on demand, deterministically for a seed.
//!
//! Where to start: [`SceneConfig::preset`] (or [`SceneConfig::from_toml`]) and [`Simulator::new`];
//! [`Simulator::frame`] renders a frame, [`Simulator::truth_profile`] and [`Simulator::height_at`] give
//! the truth; the simulator is a [`flowtwin_io::FrameSource`] like any recorded input.
//! [`write_sequence`] writes a scene to disk in the frame-sequence format with its `truth.json`;
//! [`endless::EndlessSim`] is a conveyor that never ends (`serve`'s `sim:` source); [`tare`] learns
//! the simulated empty belt as a real one is learned; [`family::draw`] draws scenes from ranges
//! rather than presets, for figures no preset was tuned on.
//!
//! Inside, one module per concern: the scene file ([`config`]), belt and material to a height field
//! (`scene`), the field streamed in tiles along z so any scene length fits in bounded memory
//! (`field`), the posed pinhole camera ([`camera`]), the precomputed background and speckle
//! (`noise`), the stripe's drawing primitives (`render`), one frame's exposure (`exposure`), the true
//! profiles and `truth.json` (`truth`).
//!
//! Coordinates are those of docs/formats.md: `x` across the belt (0 at the centre line, positive to the right
//! as the camera sees it), `y` the height on the laser plane (0 = the belt surface at the centre
//! line), `z` the belt travel since frame 0 (`z_k = z_{k-1} + v_k (t_k - t_{k-1})`); mm, s, m/s.

pub mod camera;
pub mod config;
pub mod endless;
mod exposure;
pub mod family;
mod field;
mod noise;
pub mod output;
mod render;
mod scene;
mod simulator;
mod source;
pub mod tare;
mod truth;
mod validate;

pub use flowtwin_core::{rng, synthetic};

use std::path::PathBuf;

pub use config::{
    BedConfig, BeltConfig, CameraConfig, CameraSide, DEFAULT_PRESET, HeapConfig, ImageConfig,
    LaserConfig, MaterialConfig, MotionConfig, ScatterConfig, SceneConfig, SensorConfig,
    preset_names,
};
pub use field::TILE_CACHE;
pub use output::{ImageFormat, write_sequence};
pub use scene::{Particle, PlacedHeap};
pub use simulator::Simulator;
pub use truth::{TrueProfile, TruthFile};

use flowtwin_core::frame::Frame;

/// Everything that can go wrong building or writing a simulated scene.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("unknown preset `{name}`; the known presets are: {known}")]
    UnknownPreset { name: String, known: String },
    #[error("scene file: {0}")]
    Parse(String),
    #[error("scene: `{field}` {reason}")]
    Invalid { field: String, reason: String },
    #[error("scene too large: {0}")]
    TooLarge(String),
    #[error("frame {index} does not exist (the scene has {count} frames)")]
    FrameOutOfRange { index: usize, count: usize },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Frames(#[from] flowtwin_io::frames::FramesError),
    #[error("{0}")]
    Output(String),
}

/// One rendered frame, as the image stage receives it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    pub index: usize,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
    /// Belt travel since frame 0, mm (z of docs/formats.md).
    pub z_mm: f64,
    /// The ROI-sized RGB buffer (what the image stage reads); the ROI is in `calibration().roi`.
    pub roi_image: Frame,
}

/// An owning iterator over a simulator's frames (see [`Simulator::into_frames`]); the simulator
/// stays reachable for ground truth through [`SimFrames::simulator`].
#[derive(Debug, Clone)]
pub struct SimFrames {
    sim: std::sync::Arc<Simulator>,
    next: usize,
}

impl SimFrames {
    pub fn simulator(&self) -> &std::sync::Arc<Simulator> {
        &self.sim
    }
}

impl Iterator for SimFrames {
    type Item = SimFrame;

    fn next(&mut self) -> Option<SimFrame> {
        let frame = self.sim.try_frame(self.next).ok()?;
        self.next += 1;
        Some(frame)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.sim.frame_count().saturating_sub(self.next);
        (left, Some(left))
    }
}

impl ExactSizeIterator for SimFrames {}

/// Spacing of the ground-truth profile samples, mm.
pub const PROFILE_STEP_MM: f64 = 1.0;
