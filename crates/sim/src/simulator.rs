//! A built scene ([`Simulator`]): the frame clock, the height field and the noise fields made once,
//! then any frame rendered on demand ([`crate::exposure`]) and every ground-truth question answered:
//! the true and the seen profile of a frame, heights, volumes, `truth.json`.

use nalgebra::Vector3;

use flowtwin_core::frame::Frame;
use flowtwin_core::geometry::calibration::{Calibration, Readout};

use crate::camera::Camera;
use crate::config::{CameraSide, MotionConfig, SceneConfig};
use crate::field::{FieldView, HeightField};
use crate::noise::NoiseFields;
use crate::render::StripeLut;
use crate::rng::Rng;
use crate::scene::{self, Particle, PlacedHeap};
use crate::truth::{self, TrueProfile};
use crate::{PROFILE_STEP_MM, SimError, SimFrame, SimFrames};

/// Stream identifier of the frame clock's jitter for [`Rng::stream`].
const STREAM_TIME: u64 = 0x71AE;

/// A built scene: renders frames and answers ground-truth questions.
#[derive(Debug, Clone)]
pub struct Simulator {
    pub(crate) config: SceneConfig,
    pub(crate) seed: u64,
    pub(crate) camera: Camera,
    pub(crate) calibration: Calibration,
    pub(crate) field: HeightField,
    pub(crate) noise: NoiseFields,
    pub(crate) timestamps: Vec<f64>,
    pub(crate) speeds: Vec<f64>,
    pub(crate) z: Vec<f64>,
    /// Smooth relative reflectance variation along the line, cycled with a per-frame shift.
    pub(crate) reflectance: Vec<f32>,
    pub(crate) luts: Vec<StripeLut>,
    /// x of the profile samples: from -half_extent in PROFILE_STEP_MM steps.
    pub(crate) n_samples: usize,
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

/// The frame clock: nominal times with jitter, logged to the microsecond (as `frames.csv` has them),
/// the belt speed at each and the belt travel `z_k = z_{k-1} + v_k (t_k - t_{k-1})`.
struct FrameClock {
    timestamps: Vec<f64>,
    speeds: Vec<f64>,
    z: Vec<f64>,
}

impl FrameClock {
    fn new(m: &MotionConfig, frames: usize, seed: u64) -> FrameClock {
        let mut clock = FrameClock {
            timestamps: Vec::with_capacity(frames),
            speeds: Vec::with_capacity(frames),
            z: Vec::with_capacity(frames),
        };
        for k in 0..frames {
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
                _ => clock.z[k - 1] + v * 1000.0 * (t - clock.timestamps[k - 1]),
            };
            clock.timestamps.push(t);
            clock.speeds.push(v);
            clock.z.push(zk);
        }
        clock
    }
}

/// A smooth relative variation of the surface's reflectance along the line (128 smoothstep pieces
/// over 4096 samples, in [-1, 1]), cycled with a per-frame shift.
fn reflectance_along_the_line(seed: u64) -> Vec<f32> {
    let mut rr = Rng::stream(seed, 0x4EF1, 0);
    let knots: Vec<f64> = (0..129).map(|_| rr.range(-1.0, 1.0)).collect();
    (0..4096)
        .map(|i| {
            let f = i as f64 / 32.0;
            let (j, t) = (f as usize, f.fract());
            let s = t * t * (3.0 - 2.0 * t);
            (knots[j] * (1.0 - s) + knots[j + 1] * s) as f32
        })
        .collect()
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

        let FrameClock {
            timestamps,
            speeds,
            z,
        } = FrameClock::new(&cfg.motion, cfg.frames, seed);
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
        let reflectance = reflectance_along_the_line(seed);
        let sigma = cfg.laser.sigma_px as f32;
        let (p, skew) = (
            cfg.laser.profile_exponent as f32,
            cfg.laser.profile_skew as f32,
        );
        // The line, and its secondary reflection (wider, the same shape).
        let luts = vec![
            StripeLut::shaped(sigma, p, skew),
            StripeLut::shaped(sigma * 1.5, p, skew),
        ];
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
