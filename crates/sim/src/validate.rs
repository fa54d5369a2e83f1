//! The scene file's values checked, section by section: every error names the field and the bound it
//! broke, so a bad scene file is refused before anything is built.

use crate::SimError;
use crate::config::{
    BeltConfig, CameraConfig, ImageConfig, LaserConfig, MAX_FRAMES, MAX_PARTICLES, MaterialConfig,
    MotionConfig, SceneConfig, SensorConfig,
};

fn bad(field: &str, why: impl std::fmt::Display) -> SimError {
    SimError::Invalid {
        field: field.to_owned(),
        reason: why.to_string(),
    }
}

fn pos(field: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("must be a positive number, got {v}")))
    }
}

fn nonneg(field: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("must be a number ≥ 0, got {v}")))
    }
}

fn finite(field: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(field, format!("must be finite, got {v}")))
    }
}

fn unit(field: &str, v: f64) -> Result<(), SimError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(bad(field, format!("must lie in [0, 1], got {v}")))
    }
}

/// `v` within `[lo, hi]` (and finite), else `must lie in [lo, hi]`.
fn within(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(bad(field, format!("must lie in [{lo}, {hi}]")))
    }
}

impl SceneConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.frames == 0 {
            return Err(bad("frames", "must be at least 1"));
        }
        if self.frames > MAX_FRAMES {
            return Err(bad(
                "frames",
                format!(
                    "must be at most {MAX_FRAMES} (46 hours at 60 fps), got {}",
                    self.frames
                ),
            ));
        }
        self.belt.validate()?;
        self.motion.validate()?;
        self.material.validate(self.belt.width_mm)?;
        self.camera.validate()?;
        self.laser.validate()?;
        self.image.validate()?;
        self.sensor.validate(self.motion.fps, self.camera.height)
    }
}

impl BeltConfig {
    fn validate(&self) -> Result<(), SimError> {
        pos("belt.width_mm", self.width_mm)?;
        if !(0.0..60.0).contains(&self.trough_angle_deg) {
            return Err(bad(
                "belt.trough_angle_deg",
                format!("must lie in [0, 60), got {}", self.trough_angle_deg),
            ));
        }
        if self.trough_angle_deg > 0.0 {
            pos("belt.centre_roll_mm", self.centre_roll_mm)?;
            if self.centre_roll_mm >= self.width_mm {
                return Err(bad(
                    "belt.centre_roll_mm",
                    format!("must be shorter than the belt width {}", self.width_mm),
                ));
            }
        }
        Ok(())
    }
}

impl MotionConfig {
    fn validate(&self) -> Result<(), SimError> {
        pos("motion.fps", self.fps)?;
        nonneg("motion.speed_m_s", self.speed_m_s)?;
        nonneg("motion.timestamp_jitter_s", self.timestamp_jitter_s)?;
        if self.timestamp_jitter_s * 3.0 >= 0.5 / self.fps {
            return Err(bad(
                "motion.timestamp_jitter_s",
                "must be well below half the frame interval (3σ < 0.5/fps)",
            ));
        }
        let mut last_t = f64::NEG_INFINITY;
        for (i, [t, v]) in self.speed_profile.iter().enumerate() {
            finite(&format!("motion.speed_profile[{i}] time"), *t)?;
            nonneg(&format!("motion.speed_profile[{i}] speed"), *v)?;
            if *t <= last_t {
                return Err(bad(
                    &format!("motion.speed_profile[{i}]"),
                    "times must increase",
                ));
            }
            last_t = *t;
        }
        Ok(())
    }
}

impl MaterialConfig {
    fn validate(&self, belt_width_mm: f64) -> Result<(), SimError> {
        pos("material.particle_min_mm", self.particle_min_mm)?;
        pos("material.particle_max_mm", self.particle_max_mm)?;
        if self.particle_max_mm < self.particle_min_mm {
            return Err(bad(
                "material.particle_max_mm",
                "must be at least particle_min_mm",
            ));
        }
        pos("material.particle_flatness", self.particle_flatness)?;
        pos("material.bulk_density_kg_m3", self.bulk_density_kg_m3)?;
        nonneg("material.surface_particles", self.surface_particles)?;
        self.validate_heaps()?;
        self.validate_beds()?;
        self.validate_scatter()?;
        self.validate_repeat()?;
        let cells = self.particle_estimate(belt_width_mm);
        if cells > MAX_PARTICLES {
            return Err(bad(
                "material",
                format!(
                    "would place about {cells:.0} particles (at most {MAX_PARTICLES:.0}): fewer or shorter beds, heaps or scatter, or a lower surface_particles"
                ),
            ));
        }
        Ok(())
    }

    fn validate_heaps(&self) -> Result<(), SimError> {
        for (i, h) in self.heaps.iter().enumerate() {
            let f = |n: &str| format!("material.heaps[{i}].{n}");
            finite(&f("z_mm"), h.z_mm)?;
            finite(&f("x_mm"), h.x_mm)?;
            pos(&f("mass_kg"), h.mass_kg)?;
            pos(&f("height_mm"), h.height_mm)?;
            pos(&f("width_mm"), h.width_mm)?;
            pos(&f("shape_exponent"), h.shape_exponent)?;
            if h.count == 0 {
                return Err(bad(&f("count"), "must be at least 1"));
            }
            nonneg(&f("spacing_mm"), h.spacing_mm)?;
            nonneg(&f("x_jitter_mm"), h.x_jitter_mm)?;
        }
        Ok(())
    }

    fn validate_beds(&self) -> Result<(), SimError> {
        for (i, bd) in self.beds.iter().enumerate() {
            let f = |n: &str| format!("material.beds[{i}].{n}");
            finite(&f("start_mm"), bd.start_mm)?;
            pos(&f("length_mm"), bd.length_mm)?;
            nonneg(&f("load_kg_m"), bd.load_kg_m)?;
            pos(&f("width_fraction"), bd.width_fraction)?;
            if bd.width_fraction > 1.2 {
                return Err(bad(&f("width_fraction"), "must be at most 1.2"));
            }
            finite(&f("x_offset_mm"), bd.x_offset_mm)?;
            unit(&f("load_variation"), bd.load_variation)?;
            nonneg(&f("taper_mm"), bd.taper_mm)?;
        }
        Ok(())
    }

    fn validate_scatter(&self) -> Result<(), SimError> {
        for (i, s) in self.scatter.iter().enumerate() {
            let f = |n: &str| format!("material.scatter[{i}].{n}");
            finite(&f("start_mm"), s.start_mm)?;
            pos(&f("length_mm"), s.length_mm)?;
            pos(&f("width_mm"), s.width_mm)?;
            finite(&f("x_offset_mm"), s.x_offset_mm)?;
            if !(s.spacing_mm.is_finite() && s.spacing_mm >= self.particle_max_mm) {
                return Err(bad(
                    &f("spacing_mm"),
                    format!(
                        "must be at least material.particle_max_mm = {}",
                        self.particle_max_mm
                    ),
                ));
            }
            unit(&f("fill"), s.fill)?;
        }
        Ok(())
    }

    fn validate_repeat(&self) -> Result<(), SimError> {
        nonneg("material.repeat_mm", self.repeat_mm)?;
        if self.repeat_mm <= 0.0 {
            return Ok(());
        }
        if self.repeat_mm < 100.0 {
            return Err(bad(
                "material.repeat_mm",
                format!(
                    "must be 0 (no repetition) or at least 100 mm, got {}",
                    self.repeat_mm
                ),
            ));
        }
        let (lo, hi) = self.z_extent();
        if hi - lo > 16.0 * self.repeat_mm {
            return Err(bad(
                "material.repeat_mm",
                format!(
                    "the material spans {:.0} mm of belt, more than 16 repetitions of {} mm would overlap",
                    hi - lo,
                    self.repeat_mm
                ),
            ));
        }
        Ok(())
    }
}

impl CameraConfig {
    fn validate(&self) -> Result<(), SimError> {
        if self.width == 0 || self.height == 0 {
            return Err(bad("camera.width/height", "the image must not be empty"));
        }
        pos("camera.fx", self.fx)?;
        pos("camera.fy", self.fy)?;
        finite("camera.cx", self.cx)?;
        finite("camera.cy", self.cy)?;
        for (i, d) in self.dist.iter().enumerate() {
            finite(&format!("camera.dist[{i}]"), *d)?;
        }
        pos("camera.height_mm", self.height_mm)?;
        pos("camera.distance_mm", self.distance_mm)?;
        finite("camera.target_height_mm", self.target_height_mm)?;
        if self.target_height_mm >= self.height_mm {
            return Err(bad(
                "camera.target_height_mm",
                "must be below the camera (camera.height_mm)",
            ));
        }
        if !self.roi.fits(self.width, self.height) {
            return Err(bad(
                "camera.roi",
                format!(
                    "the ROI {} does not lie inside the {}x{} frame",
                    self.roi, self.width, self.height
                ),
            ));
        }
        Ok(())
    }
}

impl LaserConfig {
    fn validate(&self) -> Result<(), SimError> {
        pos("laser.height_mm", self.height_mm)?;
        within("laser.sigma_px", self.sigma_px, 0.3, 20.0)?;
        nonneg("laser.peak", self.peak)?;
        for (i, v) in self.colour.iter().enumerate() {
            nonneg(&format!("laser.colour[{i}]"), *v)?;
        }
        unit("laser.speckle", self.speckle)?;
        unit("laser.reflectance_variation", self.reflectance_variation)?;
        within("laser.speckle_grain_px", self.speckle_grain_px, 0.0, 16.0)?;
        within("laser.glints_per_frame", self.glints_per_frame, 0.0, 100.0)?;
        nonneg("laser.glint_gain", self.glint_gain)?;
        within("laser.profile_exponent", self.profile_exponent, 1.0, 8.0)?;
        within("laser.profile_skew", self.profile_skew, -0.6, 0.6)
    }
}

impl ImageConfig {
    fn validate(&self) -> Result<(), SimError> {
        within("image.ambient", self.ambient, 0.0, 255.0)?;
        unit("image.ambient_gradient", self.ambient_gradient)?;
        nonneg("image.noise_sigma", self.noise_sigma)?;
        unit("image.salt_pepper", self.salt_pepper)?;
        nonneg("image.dust_per_frame", self.dust_per_frame)?;
        unit("image.reflection_probability", self.reflection_probability)?;
        nonneg("image.reflection_offset_px", self.reflection_offset_px)?;
        nonneg("image.reflection_strength", self.reflection_strength)?;
        if self.noise_fields == 0 || self.noise_fields > 16 {
            return Err(bad("image.noise_fields", "must lie in 1..=16"));
        }
        within("image.sunlight", self.sunlight, 0.0, 255.0)?;
        pos("image.sunlight_radius_px", self.sunlight_radius_px)
    }
}

impl SensorConfig {
    /// The frame interval bounds exposure and readout: a sensor cannot integrate longer than it.
    fn validate(&self, fps: f64, rows: u32) -> Result<(), SimError> {
        let interval = 1.0 / fps;
        if !(self.exposure_s.is_finite() && (0.0..=interval).contains(&self.exposure_s)) {
            return Err(bad(
                "sensor.exposure_s",
                format!("must lie in [0, {interval:.4}] (the frame interval)"),
            ));
        }
        let readout = self.line_time_s * f64::from(rows);
        if !(self.line_time_s.is_finite() && self.line_time_s >= 0.0 && readout <= interval) {
            return Err(bad(
                "sensor.line_time_s",
                format!(
                    "must be ≥ 0, and its readout of the {rows} rows within the frame interval \
                     ({interval:.4} s)"
                ),
            ));
        }
        within("sensor.shot_noise", self.shot_noise, 0.0, 10.0)?;
        unit("sensor.blooming", self.blooming)
    }
}
