//! Scenes drawn from a family instead of chosen: every property of the stripe, the light, the
//! sensor, the material and the belt is drawn from a range, per seed, so that a figure measured
//! over many draws is a property of the method and not of one preset it was tuned on.
//!
//! A [`Setting`] fixes the two things a user would name (clean or harsh conditions, a slow or a
//! fast belt); [`draw`] draws one scene of it from a seed. The same `(setting, seed)` always gives
//! the same scene, and the scene renders with that seed too. The ranges are in
//! `docs/simulator.md`.

use flowtwin_core::rng::Rng;

use crate::config::{BedConfig, HeapConfig, LaserConfig, SceneConfig};

/// How hard the light and the sensor make the line to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Condition {
    /// A housed scanner: little ambient light, a low-noise sensor, a dry material.
    Clean,
    /// An open belt: bright and uneven ambient light, a noisy sensor, salt noise, dust,
    /// reflections, glints, sunlight, blooming and motion blur.
    Harsh,
}

/// The belt's speed band.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SpeedBand {
    /// 0.8–2.0 m/s (the paper's low-speed case is 1.2).
    Low,
    /// 4.0–6.5 m/s (the paper's high-speed case is 6).
    High,
}

/// One setting of the family: what the scenes drawn for it share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Setting {
    pub condition: Condition,
    pub speed: SpeedBand,
}

/// The four settings, by name.
pub const SETTINGS: [(&str, Setting); 4] = [
    (
        "clean-low",
        Setting {
            condition: Condition::Clean,
            speed: SpeedBand::Low,
        },
    ),
    (
        "clean-high",
        Setting {
            condition: Condition::Clean,
            speed: SpeedBand::High,
        },
    ),
    (
        "harsh-low",
        Setting {
            condition: Condition::Harsh,
            speed: SpeedBand::Low,
        },
    ),
    (
        "harsh-high",
        Setting {
            condition: Condition::Harsh,
            speed: SpeedBand::High,
        },
    ),
];

impl Setting {
    /// The setting of a name in [`SETTINGS`].
    pub fn named(name: &str) -> Option<Setting> {
        SETTINGS.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
    }

    /// Its name in [`SETTINGS`].
    pub fn name(&self) -> &'static str {
        SETTINGS
            .iter()
            .find(|(_, s)| s == self)
            .map_or("custom", |(n, _)| n)
    }

    fn index(&self) -> u64 {
        SETTINGS.iter().position(|(_, s)| s == self).unwrap_or(0) as u64
    }
}

/// Frames of a drawn scene unless the caller asks for another count.
pub const FRAMES: usize = 300;

/// What [`Rng::stream`] is keyed by for the draws (so a draw shares no numbers with a render).
const PURPOSE: u64 = 0xFA31_1E5C_E7E5;

/// The scene of `setting` for `seed`: `frames` frames at 60 fps (the material laid out over the
/// belt they see), its name `SETTING-SEED`.
pub fn draw(setting: Setting, seed: u64, frames: usize) -> SceneConfig {
    let mut r = Rng::stream(seed, PURPOSE, setting.index());
    let harsh = setting.condition == Condition::Harsh;
    let mut s = SceneConfig {
        name: format!("{}-{seed}", setting.name()),
        frames: frames.max(1),
        ..SceneConfig::default()
    };
    draw_belt_and_speed(&mut r, &mut s, setting.speed, harsh);
    draw_material(&mut r, &mut s);
    draw_stripe(&mut r, &mut s.laser, harsh);
    draw_light_and_sensor(&mut r, &mut s, harsh);
    s.description = format!(
        "drawn from the {} family for seed {seed}: {:.1} m/s, σ {:.1} px, p {:.1}, peak {:.0}, ambient {:.0}, noise {:.1}",
        setting.name(),
        s.motion.speed_m_s,
        s.laser.sigma_px,
        s.laser.profile_exponent,
        s.laser.peak,
        s.image.ambient,
        s.image.noise_sigma
    );
    s
}

fn chance(r: &mut Rng, p: f64) -> bool {
    r.f64() < p
}

/// A draw from the harsh range or the clean one (one number either way, so the draws after it
/// are the same in both conditions).
fn by_condition(r: &mut Rng, harsh: bool, harsh_range: (f64, f64), clean: (f64, f64)) -> f64 {
    let (lo, hi) = if harsh { harsh_range } else { clean };
    r.range(lo, hi)
}

/// The belt's trough and speed (the draws of one scene are taken in this order: belt, material,
/// stripe, light and sensor).
fn draw_belt_and_speed(r: &mut Rng, s: &mut SceneConfig, speed: SpeedBand, harsh: bool) {
    if chance(r, 0.5) {
        s.belt.trough_angle_deg = r.range(10.0, 30.0);
        s.belt.centre_roll_mm = r.range(280.0, 380.0);
    }
    s.motion.speed_m_s = match speed {
        SpeedBand::Low => r.range(0.8, 2.0),
        SpeedBand::High => r.range(4.0, 6.5),
    };
    if harsh {
        s.motion.timestamp_jitter_s = r.range(0.0, 0.0008);
    }
}

/// Rock sizes and shape, a bed, then a train of heaps, over the scene's length.
fn draw_material(r: &mut Rng, s: &mut SceneConfig) {
    let length = s.motion.speed_m_s * 1000.0 * s.frames as f64 / s.motion.fps;
    let m = &mut s.material;
    m.particle_min_mm = r.range(5.0, 15.0);
    m.particle_max_mm = m.particle_min_mm * r.range(1.4, 2.5);
    m.particle_flatness = r.range(0.5, 0.9);
    m.surface_particles = r.range(0.6, 1.4);
    let bed_start = r.range(0.03, 0.1) * length;
    let bed_length = r.range(0.35, 0.55) * length;
    m.beds = vec![BedConfig {
        start_mm: bed_start,
        length_mm: bed_length,
        load_kg_m: r.range(20.0, 60.0),
        width_fraction: r.range(0.45, 0.8),
        x_offset_mm: r.range(-80.0, 80.0),
        load_variation: r.range(0.0, 0.35),
        taper_mm: r.range(0.05, 0.15) * bed_length,
    }];
    let heaps_start = bed_start + bed_length + 0.05 * length;
    let heaps_span = 0.9 * length - heaps_start;
    let (height, width, p) = (
        r.range(50.0, 160.0),
        r.range(250.0, 550.0),
        r.range(0.8, 3.0),
    );
    // Each heap 0.3–0.9 m long (its semi-axis c along the belt); the mass follows from its volume
    // π a c h / (p + 1) (shorter in a short scene). One to five of them, as many as fit apart
    // (2.2 c) in the rest of the scene.
    let c = r.range(150.0, 450.0).min(0.1 * length);
    let count = (1 + r.below(5) as usize).min(((heaps_span / (2.2 * c)).floor() as usize).max(1));
    let volume_m3 = std::f64::consts::PI * 0.5 * width * c * height / (p + 1.0) * 1e-9;
    m.heaps = vec![HeapConfig {
        z_mm: heaps_start + c,
        x_mm: r.range(-60.0, 60.0),
        mass_kg: volume_m3 * m.bulk_density_kg_m3,
        height_mm: height,
        width_mm: width,
        shape_exponent: p,
        count,
        spacing_mm: heaps_span / count as f64,
        x_jitter_mm: r.range(0.0, 100.0),
    }];
}

/// The stripe: width, shape, peak (saturating or not), speckle and the material's texture.
fn draw_stripe(r: &mut Rng, l: &mut LaserConfig, harsh: bool) {
    l.sigma_px = r.range(1.2, 2.8);
    l.profile_exponent = r.range(1.5, 4.0);
    l.profile_skew = r.range(-0.25, 0.25);
    l.peak = if chance(r, 0.5) {
        r.range(400.0, 900.0)
    } else {
        r.range(180.0, 260.0)
    };
    l.speckle = by_condition(r, harsh, (0.2, 0.45), (0.05, 0.3));
    l.speckle_grain_px = r.range(0.0, 2.5);
    l.reflectance_variation = by_condition(r, harsh, (0.2, 0.4), (0.05, 0.3));
    l.glints_per_frame = by_condition(r, harsh, (0.0, 2.0), (0.0, 0.3));
    l.glint_gain = r.range(3.0, 6.0);
}

/// The ambient light, its defects and the sensor.
fn draw_light_and_sensor(r: &mut Rng, s: &mut SceneConfig, harsh: bool) {
    let i = &mut s.image;
    let e = &mut s.sensor;
    if harsh {
        i.ambient = r.range(25.0, 50.0);
        i.ambient_gradient = r.range(0.2, 0.5);
        i.noise_sigma = r.range(4.0, 8.0);
        i.salt_pepper = r.range(0.001, 0.004);
        i.dust_per_frame = r.range(2.0, 8.0);
        i.reflection_probability = r.range(0.3, 0.7);
        i.reflection_strength = r.range(0.25, 0.5);
        i.reflection_offset_px = r.range(20.0, 35.0);
        i.sunlight = if chance(r, 0.5) {
            r.range(10.0, 40.0)
        } else {
            0.0
        };
        i.sunlight_radius_px = r.range(80.0, 200.0);
        e.exposure_s = r.range(0.0002, 0.0006);
        e.shot_noise = r.range(0.3, 1.0);
        e.blooming = r.range(0.0, 0.4);
    } else {
        i.ambient = r.range(5.0, 25.0);
        i.ambient_gradient = r.range(0.0, 0.3);
        i.noise_sigma = r.range(0.5, 3.0);
        i.salt_pepper = r.range(0.0, 0.0005);
        i.dust_per_frame = r.range(0.0, 1.0);
        i.reflection_probability = r.range(0.0, 0.1);
        e.exposure_s = r.range(0.0, 0.0003);
        e.shot_noise = r.range(0.0, 0.3);
    }
    i.noise_fields = 4;
    if chance(r, 0.3) {
        e.line_time_s = 2e-6;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_draw_is_a_valid_scene_within_its_ranges() {
        for (name, setting) in SETTINGS {
            for (seed, frames) in (0..40)
                .map(|s| (s, FRAMES))
                .chain((40..50).map(|s| (s, 40)))
            {
                let s = draw(setting, seed, frames);
                s.validate()
                    .unwrap_or_else(|e| panic!("{name} {seed}: {e}"));
                assert_eq!(s.name, format!("{name}-{seed}"));
                let v = s.motion.speed_m_s;
                match setting.speed {
                    SpeedBand::Low => assert!((0.8..2.0).contains(&v)),
                    SpeedBand::High => assert!((4.0..6.5).contains(&v)),
                }
                assert!((1.2..2.8).contains(&s.laser.sigma_px));
                match setting.condition {
                    Condition::Clean => assert!(s.image.noise_sigma < 3.0),
                    Condition::Harsh => assert!(s.image.noise_sigma >= 4.0),
                }
                // The material lies inside the scene's length, the heaps apart from each other.
                let length = v * 1000.0 * s.frames as f64 / s.motion.fps;
                let h = &s.material.heaps[0];
                let c = h.mass_kg / s.material.bulk_density_kg_m3 * 1e9 * (h.shape_exponent + 1.0)
                    / (std::f64::consts::PI * 0.5 * h.width_mm * h.height_mm);
                let end = h.z_mm + (h.count - 1) as f64 * h.spacing_mm + c;
                assert!(end < length, "{name} {seed}: {end} vs {length}");
                assert!(h.count == 1 || h.spacing_mm > 2.0 * c, "{name} {seed}");
                let b = &s.material.beds[0];
                assert!(b.start_mm + b.length_mm < h.z_mm - c, "{name} {seed}");
            }
        }
    }

    #[test]
    fn a_seed_draws_the_same_scene_and_seeds_differ() {
        let a = draw(SETTINGS[0].1, 8001, FRAMES);
        assert_eq!(a, draw(SETTINGS[0].1, 8001, FRAMES));
        assert_ne!(a, draw(SETTINGS[0].1, 8002, FRAMES));
        // The same seed in another setting draws other numbers, not the same scene slower.
        assert_ne!(
            a.laser.sigma_px,
            draw(SETTINGS[2].1, 8001, FRAMES).laser.sigma_px
        );
    }

    #[test]
    fn the_draws_cover_the_ranges() {
        // Over 200 draws the stripe widths reach both ends of 1.2–2.8 px and both kinds of peak
        // occur (saturating above 400, not below 260).
        let draws: Vec<SceneConfig> = (0..200).map(|s| draw(SETTINGS[3].1, s, FRAMES)).collect();
        let sig: Vec<f64> = draws.iter().map(|d| d.laser.sigma_px).collect();
        assert!(sig.iter().any(|&s| s < 1.4) && sig.iter().any(|&s| s > 2.6));
        assert!(draws.iter().any(|d| d.laser.peak > 400.0));
        assert!(draws.iter().any(|d| d.laser.peak < 260.0));
        assert!(draws.iter().any(|d| d.belt.trough_angle_deg > 0.0));
        assert!(draws.iter().any(|d| d.belt.trough_angle_deg == 0.0));
    }

    #[test]
    fn names_round_trip() {
        for (name, setting) in SETTINGS {
            assert_eq!(Setting::named(name), Some(setting));
            assert_eq!(setting.name(), name);
        }
        assert_eq!(Setting::named("muddy"), None);
    }
}
