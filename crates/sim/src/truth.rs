//! Ground truth: each frame's true profile, and the `truth.json` file `flowtwin simulate` writes.
//!
//! ## `truth.json` (format `flowtwin-sim-truth/1`)
//! ```json
//! {
//!   "format": "flowtwin-sim-truth/1",
//!   "scene": "low-speed", "seed": 1, "frames": 300,
//!   "belt": { "width_mm": 800.0, "trough_angle_deg": 0.0, "centre_roll_mm": 315.0, "half_extent_mm": 400.0 },
//!   "x_mm": { "start": -400.0, "step": 1.0, "count": 801 },
//!   "belt_y_mm": [0.0, ...],                 // the empty belt y_belt(x) at the x samples
//!   "total_volume_mm3": 1.23e8,              // above the empty belt, z from frame 0 to the last frame
//!   "total_volume_m3": 0.123,
//!   "z_range_mm": [0.0, 5980.0],
//!   "frame_list": [
//!     { "index": 0, "file": "frame_00000.png", "timestamp_s": 0.0, "belt_speed_m_s": 1.2,
//!       "z_mm": 0.0, "area_mm2": 0.0,         // cross-section above the belt (true, occluded parts too)
//!       "y_mm": [0.0, ...],                   // the true surface y(x) at z_mm, one per x sample, 0.001 mm
//!       "visible": "1111...0011" }            // per x sample: 1 = the camera sees the line there
//!   ]
//! }
//! ```
//! `x` samples run from `x_mm.start` in `x_mm.step` steps; `visible` is 1 where the laser reaches the
//! surface (no laser shadow) and the camera's ray to it is not blocked by material.

use serde::Serialize;

/// The true cross-section at one frame, sampled across the belt.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueProfile {
    pub index: usize,
    /// Belt travel of the frame (the laser plane's belt coordinate), mm.
    pub z_mm: f64,
    /// x of sample 0, mm.
    pub x0_mm: f64,
    /// Spacing of the samples, mm.
    pub dx_mm: f64,
    /// The true surface height y(x) at the samples, mm.
    pub y_mm: Vec<f64>,
    /// The empty belt y_belt(x) at the samples, mm.
    pub belt_y_mm: Vec<f64>,
    /// The laser sheet reaches the surface (no laser shadow).
    pub lit: Vec<bool>,
    /// The camera's ray to the surface point is not blocked by material.
    pub seen: Vec<bool>,
    /// `lit && seen`: where the camera sees the line.
    pub visible: Vec<bool>,
}

impl TrueProfile {
    pub fn len(&self) -> usize {
        self.y_mm.len()
    }

    pub fn is_empty(&self) -> bool {
        self.y_mm.is_empty()
    }

    pub fn x_mm(&self, i: usize) -> f64 {
        self.x0_mm + i as f64 * self.dx_mm
    }

    /// The cross-section above the empty belt, mm² (trapezoid rule).
    pub fn area_mm2(&self) -> f64 {
        let d: Vec<f64> = self
            .y_mm
            .iter()
            .zip(&self.belt_y_mm)
            .map(|(y, b)| (y - b).max(0.0))
            .collect();
        d.windows(2).map(|w| 0.5 * (w[0] + w[1])).sum::<f64>() * self.dx_mm
    }
}

/// The whole file; `L` is the frame list, serialized as a JSON array: [`FrameList`] writes it frame by frame,
/// so an hour-long scene's truth never sits in memory at once.
#[derive(Debug, Serialize)]
pub struct TruthFile<L: Serialize = Vec<TruthFrame>> {
    pub format: &'static str,
    pub scene: String,
    pub seed: u64,
    pub frames: usize,
    pub belt: TruthBelt,
    pub x_mm: TruthAxis,
    pub belt_y_mm: Vec<f64>,
    pub total_volume_mm3: f64,
    pub total_volume_m3: f64,
    pub z_range_mm: [f64; 2],
    pub frame_list: L,
}

/// A frame list made while it is written: `frame(k)` for k in `0..frames`, each dropped once serialized.
pub struct FrameList<F> {
    pub frames: usize,
    pub frame: F,
}

impl<F: Fn(usize) -> TruthFrame> Serialize for FrameList<F> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.frames))?;
        for k in 0..self.frames {
            seq.serialize_element(&(self.frame)(k))?;
        }
        seq.end()
    }
}

#[derive(Debug, Serialize)]
pub struct TruthBelt {
    pub width_mm: f64,
    pub trough_angle_deg: f64,
    pub centre_roll_mm: f64,
    pub half_extent_mm: f64,
}

#[derive(Debug, Serialize)]
pub struct TruthAxis {
    pub start: f64,
    pub step: f64,
    pub count: usize,
}

#[derive(Debug, Serialize)]
pub struct TruthFrame {
    pub index: usize,
    pub file: String,
    pub timestamp_s: f64,
    pub belt_speed_m_s: f64,
    pub z_mm: f64,
    pub area_mm2: f64,
    pub y_mm: Vec<f64>,
    pub visible: String,
}

pub const TRUTH_FORMAT: &str = "flowtwin-sim-truth/1";

/// Rounds to 0.001 (keeps the file short; far below any measurement error).
pub fn milli(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// `"1011..."` for a visibility mask.
pub fn mask_string(mask: &[bool]) -> String {
    mask.iter().map(|&b| if b { '1' } else { '0' }).collect()
}
