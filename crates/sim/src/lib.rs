//! The conveyor simulator: a laser-line camera over a belt carrying bulk material, with ground truth.
//!
//! The default input of `flowtwin run`, the source of test data, and the ground truth the paper did
//! not have. One [`SceneConfig`] (a preset from `assets/presets/`, see [`SceneConfig::preset`])
//! describes the belt, its speed over time, the material, the camera, the laser and the image
//! defects; [`Simulator::new`] builds the scene once (the surface height field, the frame clock,
//! the noise fields) and then renders any frame on demand, deterministically for a seed.
//!
//! Modules, one per concern: [`config`] (the scene file), [`scene`] (belt and material → height
//! field), [`field`] (the height field streamed in tiles along z: any scene length in bounded
//! memory), [`camera`] (pinhole, pose, calibration), [`noise`] (precomputed background and speckle),
//! [`render`] (the stripe), [`truth`] (true profiles and `truth.json`), [`rng`] (SplitMix64),
//! [`output`] (writing a frame sequence to disk), [`tare`] (the simulated belt learned as a real one),
//! [`synthetic`] (rows of feature points without an image, for the geometry's tests). The simulator is a
//! [`flowtwin_io::FrameSource`] like any recorded input.
//!
//! Coordinates are those of docs/formats.md: `x` across the belt (0 at the centre line, positive to the right
//! as the camera sees it), `y` the height on the laser plane (0 = the belt surface at the centre
//! line), `z` the belt travel since frame 0 (`z_k = z_{k-1} + v_k (t_k - t_{k-1})`); mm, s, m/s.

pub mod camera;
pub mod config;
pub mod endless;
pub mod field;
pub mod noise;
pub mod output;
pub mod render;
pub mod scene;
mod source;
pub mod tare;
pub mod truth;

pub use flowtwin_core::{rng, synthetic};

use std::path::PathBuf;

use nalgebra::Vector3;

pub use config::{
    BedConfig, BeltConfig, CameraConfig, CameraSide, DEFAULT_PRESET, HeapConfig, ImageConfig,
    LaserConfig, MaterialConfig, MotionConfig, ScatterConfig, SceneConfig, SensorConfig,
    preset_names,
};
pub use output::{ImageFormat, write_sequence};
pub use scene::{Particle, PlacedHeap};
pub use truth::TrueProfile;

use camera::Camera;
use field::{FieldView, HeightField};
use flowtwin_core::frame::Frame;
use flowtwin_core::geometry::calibration::{Calibration, Readout};
use noise::{MARGIN, NoiseFields};
use render::{GaussLut, Span, Target};
use rng::Rng;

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

/// Stream identifiers for [`Rng::stream`].
const STREAM_TIME: u64 = 0x71AE;
const STREAM_FRAME: u64 = 0xF4A3E;
const STREAM_GLINT: u64 = 0x611A7;
/// Most instants one exposure is rendered at (motion blur and rolling shutter).
const MAX_EXPOSURE_STEPS: usize = 48;

/// A frame's secondary reflection: samples `s0..s0 + len` of the line, `offset` pixels below it,
/// tilting by `tilt` pixels a sample.
struct Reflection {
    s0: usize,
    len: usize,
    offset: f64,
    tilt: f64,
}

/// How one frame's stripe looks beyond the true profile: the reflectance's shift, the glints and
/// the reflection.
struct LineLook<'a> {
    rshift: usize,
    glints: &'a [(usize, usize)],
    reflection: Option<Reflection>,
}

/// A built scene: renders frames and answers ground-truth questions.
#[derive(Debug, Clone)]
pub struct Simulator {
    config: SceneConfig,
    seed: u64,
    camera: Camera,
    calibration: Calibration,
    field: HeightField,
    noise: NoiseFields,
    timestamps: Vec<f64>,
    speeds: Vec<f64>,
    z: Vec<f64>,
    /// Smooth relative reflectance variation along the line, cycled with a per-frame shift.
    reflectance: Vec<f32>,
    luts: Vec<GaussLut>,
    /// x of the profile samples: from -half_extent in PROFILE_STEP_MM steps.
    n_samples: usize,
}

/// The belt speed at time `t` from the motion settings (m/s).
fn speed_at(m: &MotionConfig, t: f64) -> f64 {
    let p = &m.speed_profile;
    if p.is_empty() {
        return m.speed_m_s;
    }
    if t <= p[0][0] {
        return p[0][1];
    }
    for w in p.windows(2) {
        let ([t0, v0], [t1, v1]) = (w[0], w[1]);
        if t <= t1 {
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0);
        }
    }
    p[p.len() - 1][1]
}

fn micro(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

impl Simulator {
    /// Builds the scene: validates the config, rasterises the material, precomputes the noise.
    pub fn new(config: &SceneConfig, seed: u64) -> Result<Simulator, SimError> {
        config.validate()?;
        let cfg = config.clone();
        let camera = Camera::new(&cfg.camera)?;
        // A rolling shutter's readout is the camera's to know: its timestamps mark the ROI's middle row.
        let readout = (cfg.sensor.line_time_s > 0.0).then_some(Readout {
            line_time_s: cfg.sensor.line_time_s,
            timestamp_row: None,
        });
        let calibration = camera
            .calibration(cfg.camera.roi)?
            .with_readout(readout)
            .map_err(|e| SimError::Invalid {
                field: "sensor.line_time_s".into(),
                reason: e.to_string(),
            })?;

        // The frame clock: nominal times with jitter, logged to the microsecond (as frames.csv).
        let m = &cfg.motion;
        let mut timestamps = Vec::with_capacity(cfg.frames);
        let mut speeds = Vec::with_capacity(cfg.frames);
        let mut z = Vec::with_capacity(cfg.frames);
        for k in 0..cfg.frames {
            let mut jitter = 0.0;
            if m.timestamp_jitter_s > 0.0 {
                let mut r = Rng::stream(seed, STREAM_TIME, k as u64);
                jitter = (r.normal() * m.timestamp_jitter_s)
                    .clamp(-3.0 * m.timestamp_jitter_s, 3.0 * m.timestamp_jitter_s);
            }
            let t = micro((k as f64 / m.fps + jitter).max(0.0));
            let v = micro(speed_at(m, t));
            let zk = match k {
                0 => 0.0,
                _ => z[k - 1] + v * 1000.0 * (t - timestamps[k - 1]),
            };
            timestamps.push(t);
            speeds.push(v);
            z.push(zk);
        }
        let z_last = z.last().copied().unwrap_or(0.0);
        // The camera's rays cross material up to `distance` away from the plane on its side.
        let margin = cfg
            .camera
            .distance_mm
            .min(cfg.camera.distance_mm * scene::MAX_HEIGHT_MM / cfg.camera.height_mm)
            + 16.0;
        let (z_lo, z_hi) = match cfg.camera.side {
            CameraSide::Downstream => (-margin, z_last + 16.0),
            CameraSide::Upstream => (-16.0, z_last + margin),
        };
        let field = HeightField::build(&cfg, seed, z_lo, z_hi)?;
        // The fields cover the ROI (plus the offset margin): only the ROI is ever rendered.
        let noise = NoiseFields::new(
            cfg.camera.roi.width,
            cfg.camera.roi.height,
            &cfg.image,
            &cfg.laser,
            seed,
        );
        let mut rr = Rng::stream(seed, 0x4EF1, 0);
        let knots: Vec<f64> = (0..129).map(|_| rr.range(-1.0, 1.0)).collect();
        let reflectance = (0..4096)
            .map(|i| {
                let f = i as f64 / 32.0;
                let (j, t) = (f as usize, f.fract());
                let s = t * t * (3.0 - 2.0 * t);
                (knots[j] * (1.0 - s) + knots[j + 1] * s) as f32
            })
            .collect();
        let sigma = cfg.laser.sigma_px as f32;
        let luts = vec![GaussLut::new(sigma), GaussLut::new(sigma * 1.5)];
        let n_samples = (2.0 * field.belt.half_extent / PROFILE_STEP_MM).floor() as usize + 1;
        Ok(Simulator {
            config: cfg,
            seed,
            camera,
            calibration,
            field,
            noise,
            timestamps,
            speeds,
            z,
            reflectance,
            luts,
            n_samples,
        })
    }

    /// Builds the named preset.
    pub fn from_preset(name: &str, seed: u64) -> Result<Simulator, SimError> {
        Simulator::new(&SceneConfig::preset(name)?, seed)
    }

    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The calibration of the simulated camera and laser (ROI and intrinsics included).
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The posed camera (for projecting ground truth).
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn frame_count(&self) -> usize {
        self.timestamps.len()
    }

    /// Timestamp of frame `k`, s (as logged, to the microsecond). Panics if `k >= frame_count()`.
    pub fn timestamp_s(&self, k: usize) -> f64 {
        self.timestamps[k]
    }

    /// Belt speed logged with frame `k`, m/s. Panics if `k >= frame_count()`.
    pub fn belt_speed_m_s(&self, k: usize) -> f64 {
        self.speeds[k]
    }

    /// Belt travel of frame `k`, mm (`z_0 = 0`). Panics if `k >= frame_count()`.
    pub fn z_mm(&self, k: usize) -> f64 {
        self.z[k]
    }

    /// Renders frame `k` (ROI only). Panics if `k >= frame_count()`; see [`Simulator::try_frame`].
    pub fn frame(&self, k: usize) -> SimFrame {
        match self.try_frame(k) {
            Ok(f) => f,
            Err(e) => panic!("{e}"),
        }
    }

    pub fn try_frame(&self, k: usize) -> Result<SimFrame, SimError> {
        self.check(k)?;
        let roi = self.calibration.roi;
        let mut buf = Vec::new();
        self.render_into(k, roi.x, roi.y, roi.width, roi.height, &mut buf);
        let img = ::image::RgbImage::from_raw(roi.width, roi.height, buf)
            .ok_or_else(|| SimError::Output("ROI buffer size mismatch".into()))?;
        Ok(SimFrame {
            index: k,
            timestamp_s: self.timestamps[k],
            belt_speed_m_s: self.speeds[k],
            z_mm: self.z[k],
            roi_image: Frame::Rgb(img),
        })
    }

    /// Renders the ROI of frame `k` into `buf` (RGB, `roi.width * roi.height * 3` bytes), reusing
    /// its allocation: the allocation-free path for benchmarks and live runs.
    pub fn render_roi_into(&self, k: usize, buf: &mut Vec<u8>) -> Result<(), SimError> {
        self.check(k)?;
        let roi = self.calibration.roi;
        self.render_into(k, roi.x, roi.y, roi.width, roi.height, buf);
        Ok(())
    }

    /// The whole camera frame (e.g. 1280×720) of frame `k`, for writing to disk: the ROI exactly as
    /// [`Simulator::frame`] renders it, plain ambient outside (keeps the files small).
    pub fn full_frame(&self, k: usize) -> Result<Frame, SimError> {
        self.check(k)?;
        let (w, h) = (self.config.camera.width, self.config.camera.height);
        let roi = self.calibration.roi;
        let mut roi_buf = Vec::new();
        self.render_into(k, roi.x, roi.y, roi.width, roi.height, &mut roi_buf);
        let ambient = self.config.image.ambient.round().clamp(0.0, 255.0) as u8;
        let mut buf = vec![ambient; w as usize * h as usize * 3];
        let (rw, stride) = (roi.width as usize * 3, w as usize * 3);
        for r in 0..roi.height as usize {
            let dst = (roi.y as usize + r) * stride + roi.x as usize * 3;
            buf[dst..dst + rw].copy_from_slice(&roi_buf[r * rw..(r + 1) * rw]);
        }
        let img = ::image::RgbImage::from_raw(w, h, buf)
            .ok_or_else(|| SimError::Output("frame buffer size mismatch".into()))?;
        Ok(Frame::Rgb(img))
    }

    /// All frames in order (ROI images).
    pub fn iter(&self) -> impl Iterator<Item = SimFrame> + '_ {
        (0..self.frame_count()).map(|k| self.frame(k))
    }

    /// An owning frame source (`Send`): the in-memory input of `flowtwin run`, e.g. moved into a
    /// producer thread.
    pub fn into_frames(self) -> SimFrames {
        SimFrames {
            sim: std::sync::Arc::new(self),
            next: 0,
        }
    }

    fn check(&self, k: usize) -> Result<(), SimError> {
        if k < self.frame_count() {
            Ok(())
        } else {
            Err(SimError::FrameOutOfRange {
                index: k,
                count: self.frame_count(),
            })
        }
    }

    /// The surface height `y` at `(x, z)`, mm (z = belt coordinate: the section frame k sees at z_k).
    pub fn height_at(&self, x: f64, z: f64) -> f64 {
        self.field.height_at(x, z)
    }

    /// The empty belt's surface height at `x`, mm.
    pub fn belt_y(&self, x: f64) -> f64 {
        self.field.belt.y(x)
    }

    /// Half the horizontal extent of the belt: it spans `x ∈ [-h, h]`, mm.
    pub fn belt_half_extent_mm(&self) -> f64 {
        self.field.belt.half_extent
    }

    /// Volume of material above the empty belt between belt coordinates `z0` and `z1`, mm³.
    pub fn true_volume_between(&self, z0: f64, z1: f64) -> f64 {
        self.field.volume_between(z0, z1)
    }

    /// Volume between the first and the last frame's z, mm³.
    pub fn total_volume_mm3(&self) -> f64 {
        self.true_volume_between(0.0, self.z.last().copied().unwrap_or(0.0))
    }

    /// The particles placed (surface particles and scatter), in belt coordinates. With
    /// `material.repeat_mm > 0`, those of the first repetition.
    pub fn particles(&self) -> &[Particle] {
        self.field.particles()
    }

    /// The heaps placed, in belt coordinates. With `material.repeat_mm > 0`, those of the first
    /// repetition.
    pub fn heaps(&self) -> &[PlacedHeap] {
        self.field.heaps()
    }

    /// Height-field tiles now held in memory (each ≈ 2 MB; bounded however long the scene is).
    pub fn cached_tiles(&self) -> usize {
        self.field.cached_tiles()
    }

    /// The highest point of the surface, mm; for a repeating scene an upper bound (the grid's
    /// ceiling, 650 mm).
    pub fn max_height_mm(&self) -> f64 {
        self.field.max_height
    }

    /// The true profile of frame `k`: y(x) every [`PROFILE_STEP_MM`] across the belt, with where the
    /// line is lit and seen. Panics if `k >= frame_count()`.
    pub fn truth_profile(&self, k: usize) -> TrueProfile {
        self.profile_at(k, self.z[k])
    }

    /// The true profile along the cut frame `k`'s sensor saw, with the frame's row at `z`: with a rolling
    /// shutter each sample's height is the surface's where the sensor row that sees it was exposed
    /// (`z` plus the belt's travel in that row's delay from the ROI's middle), which is where the
    /// reconstruction places the point it measures there. Without one, [`Simulator::profile_at`].
    pub fn seen_profile(&self, k: usize, z: f64) -> TrueProfile {
        let mut p = self.profile_at(k, z);
        let lt = self.config.sensor.line_time_s;
        if lt <= 0.0 {
            return p;
        }
        let roi = self.calibration.roi;
        let r_mid = f64::from(roi.y) + 0.5 * f64::from(roi.height);
        let mm_per_row = 1000.0 * self.speeds.get(k).copied().unwrap_or(0.0) * lt;
        for i in 0..p.len() {
            let x = p.x_mm(i);
            // The row depends on the height it sees, the height on the row: a fixed point, reached to
            // well under a micrometre in three steps since a row moves the belt by 0.012 mm.
            let mut y = p.y_mm[i];
            for _ in 0..3 {
                let Some((_, v)) = self.camera.project_plane(x, y) else {
                    break;
                };
                y = self.height_at(x, z + mm_per_row * (v - r_mid));
            }
            p.y_mm[i] = y;
        }
        p
    }

    /// The true profile at belt coordinate `z` as frame `index` would see it.
    pub fn profile_at(&self, index: usize, z: f64) -> TrueProfile {
        let n = self.n_samples;
        let he = self.field.belt.half_extent;
        let x0 = -he;
        // Only material near the plane on the camera's side can block its rays.
        let cam = &self.config.camera;
        let dir = match cam.side {
            CameraSide::Downstream => -1.0,
            CameraSide::Upstream => 1.0,
        };
        let reach_of = |h: f64| (cam.distance_mm * h / cam.height_mm).min(cam.distance_mm);
        // The tiles this profile reads, held for its reads (one lock, not one per read). A repeating
        // scene has no global maximum: the tiles within the camera's distance bound the occluders.
        let margin = 2.0 * scene::BLOCK as f64;
        let (view, reach) = if self.field.max_height_is_exact() {
            let reach = reach_of(self.field.max_height);
            (
                self.field.view(z - 2.0 * dir, z + dir * (reach + margin)),
                reach,
            )
        } else {
            let view = self
                .field
                .view(z - 2.0 * dir, z + dir * (cam.distance_mm + margin));
            let reach = reach_of(view.max_height());
            (view, reach)
        };
        let mut y = Vec::with_capacity(n);
        let mut belt_y = Vec::with_capacity(n);
        for i in 0..n {
            let x = x0 + i as f64 * PROFILE_STEP_MM;
            y.push(view.height_at(x, z));
            belt_y.push(self.field.belt.y(x));
        }
        let lit = self.laser_lit(x0, &y);
        let thick = view.max_between(z, z + dir * (reach + 1.0));
        let seen: Vec<bool> = (0..n)
            .map(|i| self.camera_sees(&view, x0 + i as f64 * PROFILE_STEP_MM, y[i], z, thick))
            .collect();
        let visible = lit.iter().zip(&seen).map(|(&l, &s)| l && s).collect();
        TrueProfile {
            index,
            z_mm: z,
            x0_mm: x0,
            dx_mm: PROFILE_STEP_MM,
            y_mm: y,
            belt_y_mm: belt_y,
            lit,
            seen,
            visible,
        }
    }

    /// Laser shadow: the sheet fans out from `(0, laser.height_mm)`; sweeping outwards from the
    /// centre, a point is lit unless a point nearer the centre rises above the ray to it.
    fn laser_lit(&self, x0: f64, y: &[f64]) -> Vec<bool> {
        let hl = self.config.laser.height_mm;
        let n = y.len();
        let mut lit = vec![true; n];
        let centre = ((-x0) / PROFILE_STEP_MM).round() as usize;
        for dir in [1i64, -1] {
            let mut best = f64::INFINITY;
            let mut i = centre as i64;
            while i >= 0 && (i as usize) < n {
                let iu = i as usize;
                let d = (x0 + iu as f64 * PROFILE_STEP_MM).abs();
                if y[iu] >= hl {
                    lit[iu] = false;
                } else if d > 1e-9 {
                    let ratio = (hl - y[iu]) / d;
                    if ratio > best + 1e-9 {
                        lit[iu] = false;
                    }
                    best = best.min(ratio);
                }
                i += dir;
            }
        }
        lit
    }

    /// Whether the camera's ray to the plane point `(x, y)` at belt coordinate `z` is clear.
    /// `thick` bounds the material thickness between the plane and the camera.
    fn camera_sees(&self, field: &FieldView, x: f64, y: f64, z: f64, thick: f64) -> bool {
        let cam = &self.config.camera;
        let (hc, d) = (cam.height_mm, cam.distance_mm);
        // The ray's x runs from 0 (camera) to x: the belt under it is highest at x (the trough
        // rises outwards), so nothing along it is higher than this.
        let ymax = thick + self.field.belt.y(x);
        if ymax <= y || hc <= y {
            return true;
        }
        let dir = match cam.side {
            CameraSide::Downstream => -1.0,
            CameraSide::Upstream => 1.0,
        };
        // Along the ray, w is the distance from the plane; the ray's height falls as w → 0.
        let w_start = (d * (ymax - y) / (hc - y)).min(d);
        let ray = |w: f64| -> (f64, f64) {
            let t = 1.0 - w / d;
            (x * t, hc + t * (y - hc))
        };
        const STEP: f64 = scene::GRID_MM;
        const COARSE: f64 = scene::BLOCK as f64 * scene::GRID_MM;
        let mut w = w_start;
        while w > 0.5 {
            let w_lo = (w - COARSE).max(0.5);
            let (xa, _) = ray(w);
            let (xb, yb) = ray(w_lo);
            let (za, zb) = (z + dir * w, z + dir * w_lo);
            let bmax = [
                field.block_max_at(xa, za),
                field.block_max_at(xb, za),
                field.block_max_at(xa, zb),
                field.block_max_at(xb, zb),
            ]
            .iter()
            .map(|m| m.unwrap_or(0.0))
            .fold(0.0f64, f64::max);
            let belt_max = self.field.belt.y(xa).max(self.field.belt.y(xb));
            if bmax + belt_max > yb {
                // Above `bmax + belt_max` nothing can block: start where the ray sinks below it.
                let w_enter = d * (bmax + belt_max - y) / (hc - y);
                let mut s = w.min(w_enter);
                while s >= w_lo {
                    let (xr, yr) = ray(s);
                    if field.height_at(xr, z + dir * s) > yr + 0.02 {
                        return false;
                    }
                    s -= STEP;
                }
            }
            w = w_lo;
            if w <= 0.5 {
                break;
            }
        }
        true
    }

    /// Renders frame `k` into the window `(x0, y0, w, h)` of the full frame (inside the ROI).
    fn render_into(&self, k: usize, x0: u32, y0: u32, w: u32, h: u32, buf: &mut Vec<u8>) {
        let mut rng = Rng::stream(self.seed, STREAM_FRAME, k as u64);
        let field = rng.below(self.noise.fields.len() as u64) as usize;
        let (ox, oy) = (
            rng.below(MARGIN as u64) as usize,
            rng.below(MARGIN as u64) as usize,
        );
        let speckle_off = (
            rng.below(noise::SPECKLE_W as u64) as usize,
            rng.below(noise::SPECKLE_H as u64) as usize,
        );
        let rshift = rng.below(self.reflectance.len() as u64) as usize;
        // Field coordinates are relative to the ROI's corner.
        let roi = self.calibration.roi;
        self.noise.copy_window(
            field,
            ox,
            oy,
            (x0 - roi.x) as usize,
            (y0 - roi.y) as usize,
            w as usize,
            h as usize,
            buf,
        );

        let laser = &self.config.laser;
        let im = &self.config.image;
        let n = self.n_samples;
        // The secondary reflection's draw (a fainter, wider copy of part of the line, below it),
        // made once for every instant of the exposure.
        let reflection = (im.reflection_probability > 0.0 && rng.f64() < im.reflection_probability)
            .then(|| {
                let len = ((0.2 + 0.5 * rng.f64()) * n as f64) as usize;
                let s0 = rng.below((n - len.min(n) + 1) as u64) as usize;
                let offset = im.reflection_offset_px * rng.range(0.8, 1.2);
                let tilt = rng.range(-0.02, 0.02);
                Reflection {
                    s0,
                    len,
                    offset,
                    tilt,
                }
            });
        let glints = self.glints(k);
        let line = LineLook {
            rshift,
            glints: &glints,
            reflection,
        };
        let colour = laser.colour.map(|c| c as f32);
        let mut target = Target {
            x0: x0 as i32,
            y0: y0 as i32,
            w: w as i32,
            h: h as i32,
            buf: buf.as_mut_slice(),
        };
        let mut scratch = Vec::with_capacity(64);
        let mut spans: Vec<Span> = Vec::with_capacity(n + 64);
        let sensor = &self.config.sensor;
        if !sensor.any() {
            self.line_spans(&self.truth_profile(k), &line, &mut spans);
            spans.sort_by_key(|s| s.col);
            render::paint_spans(
                &spans,
                &self.luts,
                colour,
                &self.noise,
                speckle_off,
                &mut target,
                &mut scratch,
            );
        } else {
            // The exposure: instants across every window row's integration time (rolling shutter:
            // each row's starts `line_time_s` after the one above), each the profile at the belt's
            // place then, weighted by the share of each row's exposure it stands for.
            let (t_exp, lt) = (sensor.exposure_s, sensor.line_time_s);
            let roi = self.calibration.roi;
            let r_mid = f64::from(roi.y) + 0.5 * f64::from(roi.height);
            let tc = move |r: f64| (r - r_mid) * lt;
            let t_lo = tc(f64::from(y0)) - 0.5 * t_exp;
            let t_hi = tc(f64::from(y0 + h.max(1) - 1)) + 0.5 * t_exp;
            let extent = t_hi - t_lo;
            let wanted = if t_exp > 0.0 { t_exp / 4.0 } else { 4.0 * lt };
            let count = if extent > 0.0 && wanted > 0.0 {
                ((extent / wanted).ceil() as usize).clamp(1, MAX_EXPOSURE_STEPS)
            } else {
                1
            };
            let step = if extent > 0.0 {
                extent / count as f64
            } else {
                0.0
            };
            let mut acc = vec![0f32; w as usize * h as usize];
            let speed_mm_s = self.speeds[k] * 1000.0;
            for j in 0..count {
                let t = t_lo + (j as f64 + 0.5) * step;
                spans.clear();
                self.line_spans(
                    &self.profile_at(k, self.z[k] + speed_mm_s * t),
                    &line,
                    &mut spans,
                );
                spans.sort_by_key(|s| s.col);
                let weight = |r: i32| -> f32 {
                    if count == 1 {
                        return 1.0;
                    }
                    let c = tc(f64::from(r));
                    if t_exp > 0.0 {
                        let lo = (t - 0.5 * step).max(c - 0.5 * t_exp);
                        let hi = (t + 0.5 * step).min(c + 0.5 * t_exp);
                        ((hi - lo).max(0.0) / t_exp) as f32
                    } else {
                        // An instant per row: the step that holds its start.
                        let i = (((c - t_lo) / step).floor().max(0.0) as usize).min(count - 1);
                        if i == j { 1.0 } else { 0.0 }
                    }
                };
                render::accumulate_spans(
                    &spans,
                    &self.luts,
                    (x0 as i32, y0 as i32, w as i32, h as i32),
                    &weight,
                    &mut acc,
                    &mut scratch,
                );
            }
            render::expose(
                &mut acc,
                colour,
                &self.noise,
                speckle_off,
                sensor.blooming as f32,
                sensor.shot_noise as f32,
                rng::mix64(self.seed ^ rng::mix64(k as u64 ^ 0x5407)),
                &mut target,
            );
        }
        if im.dust_per_frame > 0.0 {
            let count = rng.poisson(im.dust_per_frame, 10_000);
            let roi = self.calibration.roi;
            for _ in 0..count {
                let u = roi.x as f64 + rng.f64() * roi.width as f64;
                let v = roi.y as f64 + rng.f64() * roi.height as f64;
                let radius = rng.range(0.6, 2.2) as f32;
                let peak = rng.range(60.0, 320.0) as f32;
                render::paint_blob(u as f32, v as f32, radius, peak, colour, &mut target);
            }
        }
    }

    /// Frame `k`'s glints: `(first sample, samples)` pieces of the line `laser.glint_gain` times as
    /// bright (a Poisson number of them, `laser.glints_per_frame` on average).
    fn glints(&self, k: usize) -> Vec<(usize, usize)> {
        let laser = &self.config.laser;
        if laser.glints_per_frame <= 0.0 {
            return Vec::new();
        }
        let mut rng = Rng::stream(self.seed, STREAM_GLINT, k as u64);
        let count = rng.poisson(laser.glints_per_frame, 1000);
        (0..count)
            .map(|_| {
                let len = 2 + rng.below(7) as usize;
                (rng.below(self.n_samples as u64) as usize, len)
            })
            .collect()
    }

    /// The stripe's spans for one true profile: the visible runs of the line (with the surface's
    /// reflectance and the glints), and the reflection below it when the frame has one.
    fn line_spans(&self, profile: &TrueProfile, look: &LineLook<'_>, spans: &mut Vec<Span>) {
        let laser = &self.config.laser;
        let n = profile.len();
        let gain_of = |i: usize| -> f32 {
            let r = self.reflectance[(i + look.rshift) % self.reflectance.len()];
            (laser.peak * (1.0 + laser.reflectance_variation * f64::from(r))) as f32
        };
        let mut points: Vec<(f64, f64, f32)> = Vec::with_capacity(n);
        for i in 0..n {
            let p = self
                .camera
                .project_plane(profile.x_mm(i), profile.y_mm[i])
                .unwrap_or((f64::NAN, f64::NAN));
            points.push((p.0, p.1, gain_of(i)));
        }
        let glint = laser.glint_gain as f32;
        for &(s0, len) in look.glints {
            for p in points.iter_mut().skip(s0).take(len) {
                p.2 *= glint;
            }
        }
        let sigma = self.luts[0].sigma;
        let mut run: Vec<(f64, f64, f32)> = Vec::with_capacity(n);
        let mut start = None;
        for i in 0..=n {
            let vis = i < n && profile.visible[i];
            match (vis, start) {
                (true, None) => start = Some(i),
                (false, Some(s)) => {
                    run.clear();
                    run.extend(points[s..i].iter().filter(|p| p.0.is_finite()));
                    render::spans_from_polyline(&run, sigma, spans);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(r) = &look.reflection {
            // A copy of the line's visible runs: where the line is hidden, so is its reflection (one
            // polyline across the gap would draw a straight bridge of light no surface reflects).
            let strength = self.config.image.reflection_strength as f32;
            run.clear();
            for (j, p) in points[r.s0..(r.s0 + r.len).min(n)].iter().enumerate() {
                if p.0.is_finite() && profile.visible[r.s0 + j] {
                    let dv = r.offset + r.tilt * j as f64;
                    run.push((p.0, p.1 + dv, p.2 * strength));
                } else if !run.is_empty() {
                    render::spans_from_polyline(&run, self.luts[1].sigma, spans);
                    run.clear();
                }
            }
            render::spans_from_polyline(&run, self.luts[1].sigma, spans);
        }
    }

    /// The ground truth of the whole scene, in the `truth.json` layout ([`truth`]); `file(k)` names
    /// frame k's image. Each frame's profile is computed when the list is serialized, not before.
    pub fn truth_file<'a, F: Fn(usize) -> String + 'a>(
        &'a self,
        file: F,
    ) -> truth::TruthFile<truth::FrameList<impl Fn(usize) -> truth::TruthFrame + 'a>> {
        let he = self.field.belt.half_extent;
        let belt_y_mm = (0..self.n_samples)
            .map(|i| truth::milli(self.belt_y(-he + i as f64 * PROFILE_STEP_MM)))
            .collect();
        let frame_list = truth::FrameList {
            frames: self.frame_count(),
            frame: move |k| {
                let p = self.truth_profile(k);
                truth::TruthFrame {
                    index: k,
                    file: file(k),
                    timestamp_s: self.timestamps[k],
                    belt_speed_m_s: self.speeds[k],
                    z_mm: truth::milli(self.z[k]),
                    area_mm2: truth::milli(p.area_mm2()),
                    y_mm: p.y_mm.iter().map(|&v| truth::milli(v)).collect(),
                    visible: truth::mask_string(&p.visible),
                }
            },
        };
        let total = self.total_volume_mm3();
        truth::TruthFile {
            format: truth::TRUTH_FORMAT,
            scene: self.config.name.clone(),
            seed: self.seed,
            frames: self.frame_count(),
            belt: truth::TruthBelt {
                width_mm: self.config.belt.width_mm,
                trough_angle_deg: self.config.belt.trough_angle_deg,
                centre_roll_mm: self.config.belt.centre_roll_mm,
                half_extent_mm: he,
            },
            x_mm: truth::TruthAxis {
                start: -he,
                step: PROFILE_STEP_MM,
                count: self.n_samples,
            },
            belt_y_mm,
            total_volume_mm3: truth::milli(total),
            total_volume_m3: total * 1e-9,
            z_range_mm: [0.0, truth::milli(self.z.last().copied().unwrap_or(0.0))],
            frame_list,
        }
    }

    /// Projects a point of the laser plane with the simulated camera (distortion included).
    pub fn project_plane(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.camera.project(Vector3::new(x, y, 0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the line is hidden, its reflection is too: no light is drawn in the columns of a gap.
    #[test]
    fn a_reflection_does_not_bridge_a_hidden_stretch_of_the_line() {
        let sim = Simulator::from_preset("high-speed", 5).expect("preset");
        let mut profile = sim.truth_profile(0);
        let n = profile.len();
        let (a, b) = (n / 2 - 60, n / 2 + 60);
        for v in &mut profile.visible[a..b] {
            *v = false;
        }
        let look = LineLook {
            rshift: 0,
            glints: &[],
            reflection: Some(Reflection {
                s0: 0,
                len: n,
                offset: 26.0,
                tilt: 0.0,
            }),
        };
        let mut spans = Vec::new();
        sim.line_spans(&profile, &look, &mut spans);
        let mut line_only = Vec::new();
        let plain = LineLook {
            reflection: None,
            ..look
        };
        sim.line_spans(&profile, &plain, &mut line_only);
        // The reflection is drawn: about as many spans again as the line's.
        assert!(
            spans.len() > line_only.len() * 3 / 2,
            "{} spans",
            spans.len()
        );
        let column = |i: usize| {
            sim.project_plane(profile.x_mm(i), profile.y_mm[i])
                .expect("seen")
                .0
        };
        let (lo, hi) = (
            column(a - 1).ceil() as i32 + 1,
            column(b).floor() as i32 - 1,
        );
        assert!(hi - lo > 50, "a gap of {} columns", hi - lo);
        assert!(spans.iter().any(|s| s.col < lo) && spans.iter().any(|s| s.col > hi));
        let inside: Vec<i32> = spans
            .iter()
            .filter(|s| (lo..=hi).contains(&s.col))
            .map(|s| s.col)
            .collect();
        assert!(inside.is_empty(), "light in the gap's columns {inside:?}");
    }

    /// Without a rolling shutter the seen profile is the profile; with one, each sample's height is the
    /// surface's where its sensor row was exposed, on a standing belt the same again.
    #[test]
    fn the_seen_profile_follows_the_rolling_shutter() {
        let mut cfg = SceneConfig::preset("high-speed").expect("preset");
        cfg.frames = 60;
        let plain = Simulator::new(&cfg, 6).expect("scene");
        let k = 40;
        let z = plain.z_mm(k);
        assert_eq!(plain.seen_profile(k, z), plain.profile_at(k, z));
        cfg.sensor.line_time_s = 4e-6;
        let rolling = Simulator::new(&cfg, 6).expect("scene");
        let (seen, at_row) = (rolling.seen_profile(k, z), rolling.profile_at(k, z));
        let roi = rolling.calibration().roi;
        let r_mid = f64::from(roi.y) + 0.5 * f64::from(roi.height);
        let mm_per_row = 1000.0 * rolling.belt_speed_m_s(k) * 4e-6;
        let mut moved = 0;
        for i in (0..seen.len()).step_by(7) {
            let x = seen.x_mm(i);
            let (_, v) = rolling.project_plane(x, seen.y_mm[i]).expect("seen");
            let there = rolling.height_at(x, z + mm_per_row * (v - r_mid));
            assert!((seen.y_mm[i] - there).abs() < 1e-3, "sample {i}");
            moved += usize::from((seen.y_mm[i] - at_row.y_mm[i]).abs() > 0.05);
        }
        assert!(moved > 5, "the shutter moved {moved} samples");
    }
}
