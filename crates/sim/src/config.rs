//! The scene description: belt, motion, material, camera, laser and image defects.
//!
//! Every field has a default taken from the paper (§V: 800 mm belt, gravel 10–20 mm, 1280×720 at
//! 60 fps, ROI 850×500, 1.2 m/s); a preset file in `assets/presets/` only names what differs.

use serde::{Deserialize, Serialize};

use super::SimError;
use flowtwin_core::frame::Roi;

/// The preset files, embedded so they work from any working directory.
pub const PRESETS: &[(&str, &str)] = &[
    (
        "low-speed",
        include_str!("../../../assets/presets/low-speed.toml"),
    ),
    (
        "high-speed",
        include_str!("../../../assets/presets/high-speed.toml"),
    ),
    (
        "empty-belt",
        include_str!("../../../assets/presets/empty-belt.toml"),
    ),
    ("harsh", include_str!("../../../assets/presets/harsh.toml")),
    (
        "realistic",
        include_str!("../../../assets/presets/realistic.toml"),
    ),
    (
        "realistic-slow",
        include_str!("../../../assets/presets/realistic-slow.toml"),
    ),
];

/// The preset `flowtwin run` and `flowtwin simulate` use when none is named.
pub const DEFAULT_PRESET: &str = "low-speed";

/// A whole simulated scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// A short name (the preset's), written into the ground truth.
    pub name: String,
    /// One line saying what the scene shows.
    pub description: String,
    /// Number of frames to render.
    pub frames: usize,
    pub belt: BeltConfig,
    pub motion: MotionConfig,
    pub material: MaterialConfig,
    pub camera: CameraConfig,
    pub laser: LaserConfig,
    pub image: ImageConfig,
    pub sensor: SensorConfig,
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            name: "custom".into(),
            description: String::new(),
            frames: 300,
            belt: BeltConfig::default(),
            motion: MotionConfig::default(),
            material: MaterialConfig::default(),
            camera: CameraConfig::default(),
            laser: LaserConfig::default(),
            image: ImageConfig::default(),
            sensor: SensorConfig::default(),
        }
    }
}

/// The belt's cross-section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeltConfig {
    /// Belt width in mm, measured along the belt surface (paper §V: 800 mm).
    pub width_mm: f64,
    /// Trough angle of the two wing rolls in degrees; 0 is a flat belt (the paper's).
    pub trough_angle_deg: f64,
    /// Length of the centre roll of a three-roll trough in mm (ignored on a flat belt).
    pub centre_roll_mm: f64,
}

impl Default for BeltConfig {
    fn default() -> Self {
        BeltConfig {
            width_mm: 800.0,
            trough_angle_deg: 0.0,
            centre_roll_mm: 315.0,
        }
    }
}

/// Belt speed over time and the frame clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Camera frame rate in frames per second (paper §V: 60).
    pub fps: f64,
    /// Constant belt speed in m/s when `speed_profile` is empty (paper §V-B: 1.2).
    pub speed_m_s: f64,
    /// Optional speed over time: `[[t_s, v_m_s], ...]`, piecewise linear, held constant outside
    /// (ramps, stops and restarts).
    pub speed_profile: Vec<[f64; 2]>,
    /// Standard deviation of the jitter of the frame timestamps in s (timestamps stay increasing).
    pub timestamp_jitter_s: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            fps: 60.0,
            speed_m_s: 1.2,
            speed_profile: Vec::new(),
            timestamp_jitter_s: 0.0,
        }
    }
}

/// The bulk material: its particles and where it lies on the belt (belt coordinate `z`, mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialConfig {
    /// Smallest particle size (diameter) in mm (paper §V: gravel 10–20 mm).
    pub particle_min_mm: f64,
    /// Largest particle size (diameter) in mm.
    pub particle_max_mm: f64,
    /// Vertical semi-axis of a particle over its horizontal semi-axis (1 = a sphere).
    pub particle_flatness: f64,
    /// Bulk density of the material in kg/m³ (gravel ≈ 1600), for kg ↔ volume.
    pub bulk_density_kg_m3: f64,
    /// Particles covering the surface of beds and heaps per (mean particle size)² of area; 0 = smooth.
    pub surface_particles: f64,
    /// Heaps (piles), each `count` times every `spacing_mm`.
    pub heaps: Vec<HeapConfig>,
    /// Continuous beds of material with a load in kg per metre.
    pub beds: Vec<BedConfig>,
    /// Loose particles lying singly on the bare belt, on a jittered lattice (they never touch).
    pub scatter: Vec<ScatterConfig>,
    /// Repeat all of the above every this many mm along the belt, forever (0: place it once). Each
    /// repetition draws its own particles, heap jitter and load waves from the seed and its number;
    /// the first is exactly the material without repetition. For scenes of any length (the soak).
    pub repeat_mm: f64,
}

impl Default for MaterialConfig {
    fn default() -> Self {
        MaterialConfig {
            particle_min_mm: 10.0,
            particle_max_mm: 20.0,
            particle_flatness: 0.7,
            bulk_density_kg_m3: 1600.0,
            surface_particles: 1.0,
            heaps: Vec::new(),
            beds: Vec::new(),
            scatter: Vec::new(),
            repeat_mm: 0.0,
        }
    }
}

/// A heap: the elliptic mound `y = h (1 - r²)^p`, `r² = (dx/a)² + (dz/c)²`, volume `π a c h / (p + 1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeapConfig {
    /// Belt coordinate of the first heap's centre in mm.
    pub z_mm: f64,
    /// Across-belt position of the centre in mm (0 = centre line; off-centre loading ≠ 0).
    pub x_mm: f64,
    /// Mass of one heap in kg; sets its length along the belt.
    pub mass_kg: f64,
    /// Peak height above the belt in mm.
    pub height_mm: f64,
    /// Width across the belt in mm (2a).
    pub width_mm: f64,
    /// Shape exponent p (1 = paraboloid, larger = steeper flanks and a rounder top).
    pub shape_exponent: f64,
    /// How many such heaps.
    pub count: usize,
    /// Distance between consecutive heap centres in mm.
    pub spacing_mm: f64,
    /// Random across-belt offset of each heap, up to ± this in mm.
    pub x_jitter_mm: f64,
}

impl Default for HeapConfig {
    fn default() -> Self {
        HeapConfig {
            z_mm: 500.0,
            x_mm: 0.0,
            mass_kg: 20.0,
            height_mm: 100.0,
            width_mm: 450.0,
            shape_exponent: 1.5,
            count: 1,
            spacing_mm: 1500.0,
            x_jitter_mm: 0.0,
        }
    }
}

/// A continuous bed: a parabolic cross-section whose area is `load / density`, tapered at both ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BedConfig {
    /// Belt coordinate where the bed starts, mm.
    pub start_mm: f64,
    /// Length of the bed along the belt, mm (the ends taper over `taper_mm`).
    pub length_mm: f64,
    /// Load in kg per metre of belt.
    pub load_kg_m: f64,
    /// Width of the bed's footprint as a fraction of the belt width.
    pub width_fraction: f64,
    /// Across-belt offset of the bed's centre, mm (off-centre loading).
    pub x_offset_mm: f64,
    /// Relative amplitude of slow load variations along the belt (0 = uniform).
    pub load_variation: f64,
    /// Length over which the load ramps up at the start and down at the end, mm.
    pub taper_mm: f64,
}

impl Default for BedConfig {
    fn default() -> Self {
        BedConfig {
            start_mm: 200.0,
            length_mm: 3000.0,
            load_kg_m: 40.0,
            width_fraction: 0.7,
            x_offset_mm: 0.0,
            load_variation: 0.2,
            taper_mm: 300.0,
        }
    }
}

/// Loose particles on the bare belt, one per lattice cell so none overlap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScatterConfig {
    /// Belt coordinate where the scatter starts, mm.
    pub start_mm: f64,
    /// Length along the belt, mm.
    pub length_mm: f64,
    /// Width across the belt, mm (centred on `x_offset_mm`).
    pub width_mm: f64,
    /// Across-belt offset of the centre, mm.
    pub x_offset_mm: f64,
    /// Lattice spacing, mm (at least the largest particle size).
    pub spacing_mm: f64,
    /// Probability that a lattice cell holds a particle.
    pub fill: f64,
}

impl Default for ScatterConfig {
    fn default() -> Self {
        ScatterConfig {
            start_mm: 100.0,
            length_mm: 500.0,
            width_mm: 500.0,
            x_offset_mm: 0.0,
            spacing_mm: 30.0,
            fill: 0.5,
        }
    }
}

/// Which way the belt runs as seen from the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraSide {
    /// The camera stands where the material goes: it sees material that has passed the line.
    Downstream,
    /// The camera stands where the material comes from: it sees material about to reach the line.
    Upstream,
}

/// The pinhole camera and its pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width in pixels (paper §V: 1280).
    pub width: u32,
    /// Image height in pixels (paper §V: 720).
    pub height: u32,
    /// Focal length in pixels, horizontal.
    pub fx: f64,
    /// Focal length in pixels, vertical.
    pub fy: f64,
    /// Principal point, u.
    pub cx: f64,
    /// Principal point, v.
    pub cy: f64,
    /// OpenCV lens distortion `[k1, k2, p1, p2, k3]` (zeros: none).
    pub dist: [f64; 5],
    /// Height of the camera's centre above the belt, mm.
    pub height_mm: f64,
    /// Distance of the camera from the laser plane along the belt, mm (> 0).
    pub distance_mm: f64,
    /// Height on the laser plane the optical axis passes through, mm.
    pub target_height_mm: f64,
    /// Which side of the laser plane the camera stands on.
    pub side: CameraSide,
    /// The region of interest the image stage reads (paper §V: 850×500).
    pub roi: Roi,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width: 1280,
            height: 720,
            fx: 1100.0,
            fy: 1100.0,
            cx: 640.0,
            cy: 360.0,
            dist: [0.0; 5],
            height_mm: 750.0,
            distance_mm: 1100.0,
            target_height_mm: 320.0,
            side: CameraSide::Downstream,
            roi: Roi::PAPER,
        }
    }
}

/// The line laser and the look of its stripe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaserConfig {
    /// Height of the laser's exit window above the belt centre, mm (the sheet fans out from there).
    pub height_mm: f64,
    /// Standard deviation of the stripe's Gaussian cross-profile in pixels.
    pub sigma_px: f64,
    /// Peak stripe intensity before the colour and saturation (255 = just saturating green).
    pub peak: f64,
    /// The laser colour, linear RGB weights (green: 0.35, 1.0, 0.35).
    pub colour: [f64; 3],
    /// Speckle contrast: relative standard deviation of the per-pixel intensity (0 = none).
    pub speckle: f64,
    /// Relative variation of the surface reflectance along the line (0 = uniform).
    pub reflectance_variation: f64,
    /// Speckle grain: the correlation length of the speckle pattern in pixels (0 = every pixel
    /// independent). Real speckle is a grain of a few pixels, set by the aperture: neighbouring rows
    /// of the stripe brighten and darken together, which pulls a centroid off the centre.
    pub speckle_grain_px: f64,
    /// Mean number of specular glints per frame: short pieces of the line (wet material, a polished
    /// stone) that mirror the laser into the camera, `glint_gain` times as bright.
    pub glints_per_frame: f64,
    /// A glint's brightness relative to the stripe.
    pub glint_gain: f64,
    /// The exponent `p` of the stripe's cross-profile `exp(-½ (d/σ)^p)`: 2 is the Gaussian, larger is
    /// flat-topped (a multimode laser, a defocused line), smaller is peaked with long tails (light
    /// scattered inside the material).
    pub profile_exponent: f64,
    /// Asymmetry of the cross-profile: σ is `sigma_px (1 − skew)` above the line and
    /// `sigma_px (1 + skew)` below it (0: symmetric), as an oblique view of a translucent surface
    /// gives. It moves a centroid off the line's true centre.
    pub profile_skew: f64,
}

impl Default for LaserConfig {
    fn default() -> Self {
        LaserConfig {
            height_mm: 1200.0,
            sigma_px: 1.6,
            peak: 520.0,
            colour: [0.35, 1.0, 0.35],
            speckle: 0.2,
            reflectance_variation: 0.15,
            speckle_grain_px: 0.0,
            glints_per_frame: 0.0,
            glint_gain: 6.0,
            profile_exponent: 2.0,
            profile_skew: 0.0,
        }
    }
}

/// Ambient light, sensor noise and the optical defects pruning and filtering exist for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageConfig {
    /// Ambient gray level of the dark scene (0–255).
    pub ambient: f64,
    /// Relative brightening of the ambient towards the image centre (lens vignetting inverted).
    pub ambient_gradient: f64,
    /// Standard deviation of the sensor noise per channel, gray levels.
    pub noise_sigma: f64,
    /// Fraction of pixels that are salt (255) or pepper (0).
    pub salt_pepper: f64,
    /// Mean number of lit dust motes per frame (small bright blobs anywhere).
    pub dust_per_frame: f64,
    /// Probability that a frame shows a secondary reflection below the line.
    pub reflection_probability: f64,
    /// How far below the line the reflection appears, pixels.
    pub reflection_offset_px: f64,
    /// Reflection intensity relative to the stripe.
    pub reflection_strength: f64,
    /// Number of precomputed noise fields cycled through (more = less repetition).
    pub noise_fields: usize,
    /// Sunlight through a gap in the housing: a broad bright patch, its peak in gray levels added to
    /// the ambient (0 = none). Where it falls, the global threshold cuts a wider stripe.
    pub sunlight: f64,
    /// The sunlit patch's radius (its Gaussian σ), pixels.
    pub sunlight_radius_px: f64,
}

impl Default for ImageConfig {
    fn default() -> Self {
        ImageConfig {
            ambient: 16.0,
            ambient_gradient: 0.3,
            noise_sigma: 2.0,
            salt_pepper: 0.0005,
            dust_per_frame: 0.0,
            reflection_probability: 0.0,
            reflection_offset_px: 25.0,
            reflection_strength: 0.4,
            noise_fields: 3,
            sunlight: 0.0,
            sunlight_radius_px: 120.0,
        }
    }
}

/// The camera's sensor: exposure, readout and the noise of the light itself. All off by default
/// (an ideal global-shutter sensor with an instant exposure); the `realistic` preset turns them on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Exposure time, seconds: the belt moves on while the pixels integrate, so the stripe is the
    /// mean of the profiles over `speed × exposure` of belt (motion blur; 0.5 ms at 6 m/s is 3 mm).
    /// The exposure is centred on the frame's timestamp.
    pub exposure_s: f64,
    /// Rolling shutter: the delay between the exposures of consecutive rows, seconds (0 = global
    /// shutter). Rows below the ROI's middle see the belt later, rows above earlier.
    pub line_time_s: f64,
    /// Shot noise: gray levels per photo-electron. The light's own Poisson noise has a standard
    /// deviation of `sqrt(shot_noise × signal)` gray levels (0 = none); `image.noise_sigma` is the
    /// read noise beside it.
    pub shot_noise: f64,
    /// Blooming: the fraction of the charge above a saturated pixel's full well that spills into the
    /// next row, on either side (0 = clipping only). A bright stripe grows wider and flat-topped.
    pub blooming: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            exposure_s: 0.0,
            line_time_s: 0.0,
            shot_noise: 0.0,
            blooming: 0.0,
        }
    }
}

impl SensorConfig {
    /// Whether any sensor effect is on (otherwise frames render on the plain path).
    pub fn any(&self) -> bool {
        self.exposure_s > 0.0
            || self.line_time_s > 0.0
            || self.shot_noise > 0.0
            || self.blooming > 0.0
    }
}

impl SceneConfig {
    /// The same conveyor on another day, without material: this scene's belt (flat or troughed), camera,
    /// laser and image conditions with the `empty-belt` preset's frames and speed (what a tare records).
    pub fn emptied(&self) -> Result<SceneConfig, SimError> {
        let mut empty = SceneConfig::preset("empty-belt")?;
        empty.belt = self.belt.clone();
        empty.camera = self.camera.clone();
        empty.laser = self.laser.clone();
        empty.image = self.image.clone();
        empty.sensor = self.sensor.clone();
        Ok(empty)
    }

    /// Loads the named preset (`assets/presets/NAME.toml`, embedded in the binary).
    pub fn preset(name: &str) -> Result<SceneConfig, SimError> {
        let (_, text) =
            PRESETS
                .iter()
                .find(|(n, _)| *n == name)
                .ok_or_else(|| SimError::UnknownPreset {
                    name: name.to_owned(),
                    known: preset_names().join(", "),
                })?;
        SceneConfig::from_toml(text).map_err(|e| match e {
            SimError::Parse(reason) => SimError::Parse(format!("preset {name}: {reason}")),
            other => other,
        })
    }

    /// Parses and validates a scene TOML (the preset format).
    pub fn from_toml(text: &str) -> Result<SceneConfig, SimError> {
        let cfg: SceneConfig = toml::from_str(text).map_err(|e| SimError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The scene as TOML (every field, defaults included).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The same scene without any noise or defect: no sensor noise, shot noise, salt-and-pepper,
    /// speckle, reflectance variation, glints, dust, reflections, ambient gradient, sunlight or
    /// timestamp jitter (exposure, readout and blooming are the sensor's, not noise: they stay).
    pub fn noise_free(mut self) -> SceneConfig {
        self.image.noise_sigma = 0.0;
        self.image.salt_pepper = 0.0;
        self.image.dust_per_frame = 0.0;
        self.image.reflection_probability = 0.0;
        self.image.ambient_gradient = 0.0;
        self.laser.speckle = 0.0;
        self.laser.reflectance_variation = 0.0;
        self.laser.glints_per_frame = 0.0;
        self.image.sunlight = 0.0;
        self.sensor.shot_noise = 0.0;
        self.motion.timestamp_jitter_s = 0.0;
        self
    }
}

/// Most frames a scene may have (the frame clock is held in memory: 24 bytes a frame).
pub const MAX_FRAMES: usize = 10_000_000;
/// Most particles one placement of the material may hold (≈ 70 bytes each, and the time to place them).
pub(crate) const MAX_PARTICLES: f64 = 20e6;

impl MaterialConfig {
    /// The belt coordinates the material (one repetition) covers, mm (`(0, 0)` without material).
    pub fn z_extent(&self) -> (f64, f64) {
        let mut ext: Option<(f64, f64)> = None;
        let mut add = |a: f64, b: f64| {
            ext = Some(ext.map_or((a, b), |(lo, hi)| (lo.min(a), hi.max(b))));
        };
        for b in &self.beds {
            add(b.start_mm, b.start_mm + b.length_mm);
        }
        for h in &self.heaps {
            let c = h.mass_kg / self.bulk_density_kg_m3 * 1e9 * (h.shape_exponent + 1.0)
                / (std::f64::consts::PI * 0.5 * h.width_mm * h.height_mm);
            add(h.z_mm - c, h.z_mm + h.count as f64 * h.spacing_mm + c);
        }
        for s in &self.scatter {
            add(s.start_mm, s.start_mm + s.length_mm + s.spacing_mm);
        }
        ext.unwrap_or((0.0, 0.0))
    }

    /// About how many particles one placement of the material holds (surface sites and scatter
    /// lattice cells), to refuse scenes that would not fit in memory.
    pub fn particle_estimate(&self, belt_width_mm: f64) -> f64 {
        let mean_d = 0.5 * (self.particle_min_mm + self.particle_max_mm);
        let per_area = self.surface_particles / (mean_d * mean_d);
        let mut n = 0.0;
        for b in &self.beds {
            n += per_area * b.length_mm * b.width_fraction * belt_width_mm;
        }
        for h in &self.heaps {
            let c = h.mass_kg / self.bulk_density_kg_m3 * 1e9 * (h.shape_exponent + 1.0)
                / (std::f64::consts::PI * 0.5 * h.width_mm * h.height_mm);
            n += h.count as f64 * (1.0 + per_area * std::f64::consts::PI * 0.5 * h.width_mm * c);
        }
        for s in &self.scatter {
            let cells = (s.length_mm / s.spacing_mm).floor().max(1.0)
                * (s.width_mm / s.spacing_mm).floor().max(1.0);
            n += cells;
        }
        if n.is_nan() { f64::INFINITY } else { n }
    }
}

/// The names of the embedded presets.
pub fn preset_names() -> Vec<&'static str> {
    PRESETS.iter().map(|(n, _)| *n).collect()
}
