//! Measurements on the belt: the empty-belt profile (`belt.toml`), the cross-section of the load above it
//! per frame, volume and mass flow, cumulative volume, the load's centre offset and its peak height.
//! Areas are integrated over the dense (full-resolution) profile, not the simplified feature points.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::geometry::cloud::{PlanePoint, Row, polyline_y_at};

#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    #[error("{path}: cannot read the belt profile: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid belt profile: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("belt profile: {0}")]
    Invalid(String),
}

/// The file layout of `belt.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct BeltFile {
    x_mm: Vec<f64>,
    y_mm: Vec<f64>,
    /// The standard deviation (mm²) of the empty belt's cross-sections around 0, from the tare.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    noise_area_mm2: Option<f64>,
}

/// A cross-section below this many standard deviations of the empty belt's noise is taken for an
/// empty belt: without the floor, noise above the belt adds up frame after frame over an empty belt,
/// while noise below it is clipped (docs/method.md, "The tare").
const NOISE_FLOOR_SIGMAS: f64 = 3.0;

/// The empty belt's cross-section on the laser plane: `y(x)` piecewise linear through points of strictly
/// increasing `x`, held constant beyond the ends.
#[derive(Debug, Clone, PartialEq)]
pub struct BeltProfile {
    points: Vec<PlanePoint>,
    /// The standard deviation (mm²) of the empty belt's own cross-sections above this profile, as the
    /// tare measured it (0: not known, no noise floor).
    noise_area_mm2: f64,
}

impl BeltProfile {
    /// At least 2 finite points with distinct x (sorted here).
    pub fn new(points: Vec<PlanePoint>) -> Result<Self, MeasureError> {
        if points.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
            return Err(MeasureError::Invalid("a point is not finite".into()));
        }
        let n = points.len();
        let row = Row::new(0.0, points);
        if row.len() < 2 {
            return Err(MeasureError::Invalid(format!(
                "needs at least 2 points of distinct x, got {n}"
            )));
        }
        if row.len() < n {
            return Err(MeasureError::Invalid("two points have the same x".into()));
        }
        Ok(BeltProfile {
            points: row.points,
            noise_area_mm2: 0.0,
        })
    }

    /// The same profile with the measured noise of its cross-sections (mm², a standard deviation).
    pub fn with_noise(mut self, noise_area_mm2: f64) -> Self {
        self.noise_area_mm2 = if noise_area_mm2.is_finite() {
            noise_area_mm2.max(0.0)
        } else {
            0.0
        };
        self
    }

    /// The noise of the empty belt's cross-sections (mm², a standard deviation; 0 if unknown).
    pub fn noise_area_mm2(&self) -> f64 {
        self.noise_area_mm2
    }

    /// Cross-sections at or below this (mm²) are taken for an empty belt.
    fn noise_floor_mm2(&self) -> f64 {
        NOISE_FLOOR_SIGMAS * self.noise_area_mm2
    }

    /// A flat belt at height `y_mm` across `[x_min, x_max]`.
    pub fn flat(y_mm: f64, x_min: f64, x_max: f64) -> Result<Self, MeasureError> {
        Self::new(vec![
            PlanePoint::new(x_min, y_mm),
            PlanePoint::new(x_max, y_mm),
        ])
    }

    pub fn points(&self) -> &[PlanePoint] {
        &self.points
    }

    pub fn y_at(&self, x: f64) -> f64 {
        polyline_y_at(&self.points, x).unwrap_or(0.0)
    }

    pub fn from_toml(text: &str) -> Result<Self, MeasureError> {
        let file: BeltFile = toml::from_str(text).map_err(|e| MeasureError::Parse {
            path: PathBuf::new(),
            reason: e.to_string(),
        })?;
        if file.x_mm.len() != file.y_mm.len() {
            return Err(MeasureError::Invalid(format!(
                "{} x_mm but {} y_mm values",
                file.x_mm.len(),
                file.y_mm.len()
            )));
        }
        let belt = Self::new(
            file.x_mm
                .iter()
                .zip(&file.y_mm)
                .map(|(&x, &y)| PlanePoint::new(x, y))
                .collect(),
        )?;
        match file.noise_area_mm2 {
            Some(n) if !(n.is_finite() && n >= 0.0) => Err(MeasureError::Invalid(format!(
                "noise_area_mm2 = {n}: must be a finite number ≥ 0"
            ))),
            Some(n) => Ok(belt.with_noise(n)),
            None => Ok(belt),
        }
    }

    pub fn to_toml(&self) -> String {
        let file = BeltFile {
            x_mm: self.points.iter().map(|p| p.x).collect(),
            y_mm: self.points.iter().map(|p| p.y).collect(),
            noise_area_mm2: (self.noise_area_mm2 > 0.0).then_some(self.noise_area_mm2),
        };
        let body = toml::to_string(&file).unwrap_or_default();
        format!("# the empty belt's cross-section on the laser plane (mm), x increasing\n{body}")
    }

    pub fn load(path: &Path) -> Result<Self, MeasureError> {
        let text = std::fs::read_to_string(path).map_err(|source| MeasureError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            MeasureError::Parse { reason, .. } | MeasureError::Invalid(reason) => {
                MeasureError::Parse {
                    path: path.to_owned(),
                    reason,
                }
            }
            other => other,
        })
    }
}

/// Averages empty-belt profiles, frame by frame (`flowtwin tare`): every profile is sampled on the grid
/// `x = k · step_mm` within its own x range, and the mean is taken at grid points that at least half of the
/// profiles cover.
#[derive(Debug, Clone)]
pub struct Tare {
    step_mm: f64,
    profiles: usize,
    /// Per grid point: the sum of the heights, of their squares, and their count.
    bins: BTreeMap<i64, (f64, f64, usize)>,
}

impl Tare {
    pub fn new(step_mm: f64) -> Result<Self, MeasureError> {
        if step_mm.is_nan() || step_mm <= 0.0 {
            return Err(MeasureError::Invalid(format!(
                "the tare step {step_mm} mm is not positive"
            )));
        }
        Ok(Tare {
            step_mm,
            profiles: 0,
            bins: BTreeMap::new(),
        })
    }

    /// Adds one empty-belt profile (any order; non-finite points ignored).
    pub fn add(&mut self, profile: &[PlanePoint]) {
        let row = Row::new(0.0, profile.to_vec());
        let (Some(first), Some(last)) = (row.points.first(), row.points.last()) else {
            return;
        };
        self.profiles += 1;
        let k0 = (first.x / self.step_mm).ceil() as i64;
        let k1 = (last.x / self.step_mm).floor() as i64;
        for k in k0..=k1 {
            let y = polyline_y_at(&row.points, k as f64 * self.step_mm).unwrap_or(0.0);
            let bin = self.bins.entry(k).or_insert((0.0, 0.0, 0));
            bin.0 += y;
            bin.1 += y * y;
            bin.2 += 1;
        }
    }

    pub fn profiles(&self) -> usize {
        self.profiles
    }

    /// How much the profiles differ from frame to frame (mm): the 95th percentile over the grid of
    /// each point's standard deviation. An empty belt gives the measurement's noise (a few tenths of a
    /// mm); material passing gives tens of mm.
    pub fn spread_mm(&self) -> Option<f64> {
        let need = self.profiles.div_ceil(2).max(2);
        let mut sd: Vec<f64> = self
            .bins
            .values()
            .filter(|(_, _, n)| *n >= need)
            .map(|&(sum, sq, n)| {
                let mean = sum / n as f64;
                (sq / n as f64 - mean * mean).max(0.0).sqrt()
            })
            .collect();
        if sd.is_empty() {
            return None;
        }
        sd.sort_by(f64::total_cmp);
        Some(sd[(sd.len() - 1) * 95 / 100])
    }

    pub fn finish(&self) -> Result<BeltProfile, MeasureError> {
        let need = self.profiles.div_ceil(2).max(1);
        let points = self
            .bins
            .iter()
            .filter(|(_, (_, _, n))| *n >= need)
            .map(|(&k, &(sum, _, n))| PlanePoint::new(k as f64 * self.step_mm, sum / n as f64))
            .collect();
        BeltProfile::new(points).map_err(|e| {
            MeasureError::Invalid(format!(
                "{} profiles do not give a belt: {e}",
                self.profiles
            ))
        })
    }
}

/// Averages the given empty-belt profiles into one (see [`Tare`]).
pub fn tare<'a>(
    profiles: impl IntoIterator<Item = &'a [PlanePoint]>,
    step_mm: f64,
) -> Result<BeltProfile, MeasureError> {
    let mut t = Tare::new(step_mm)?;
    for p in profiles {
        t.add(p);
    }
    t.finish()
}

/// The load in one cross-section, above the empty belt.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CrossSection {
    /// Area (mm²) between the profile and the belt: the signed integral of the height above the belt,
    /// clamped at 0 (noise below the belt cancels noise above it).
    pub area_mm2: f64,
    /// The area-weighted centroid x (mm): the load's offset from the belt centre line (x = 0); 0 if no load.
    pub centre_offset_mm: f64,
    /// The greatest height (mm) of the profile above the belt (0 if none).
    pub peak_height_mm: f64,
    /// Width (mm) over which the profile is above the belt.
    pub loaded_width_mm: f64,
    /// How far (mm) the profile dips below the belt at its lowest (0 if never), and over what width
    /// it is below: a profile well below its belt over a wide stretch says the belt does not fit.
    pub below_mm: f64,
    pub below_width_mm: f64,
    /// The width of belt the profile covers (mm).
    pub measured_width_mm: f64,
    /// The signed integral of the height above the belt (mm²), before the noise floor and the clamp.
    pub signed_area_mm2: f64,
}

/// `∫ max(0, h)`, `∫ x · max(0, h)` and the loaded width over a segment where `h` is linear.
fn positive_part(xa: f64, ha: f64, xb: f64, hb: f64) -> (f64, f64, f64) {
    let dx = xb - xa;
    if dx <= 0.0 || (ha <= 0.0 && hb <= 0.0) {
        return (0.0, 0.0, 0.0);
    }
    let (xa, ha, xb, hb) = if ha >= 0.0 && hb >= 0.0 {
        (xa, ha, xb, hb)
    } else {
        // Clip to where h ≥ 0 (the root of the linear h).
        let xm = xa + dx * ha / (ha - hb);
        if ha > 0.0 {
            (xa, ha, xm, 0.0)
        } else {
            (xm, 0.0, xb, hb)
        }
    };
    let dx = xb - xa;
    let area = 0.5 * (ha + hb) * dx;
    let moment = dx * (xa * (2.0 * ha + hb) + xb * (ha + 2.0 * hb)) / 6.0;
    (area, moment, dx)
}

/// The cross-section of a (dense) profile above the belt: the difference of the two piecewise-linear
/// curves is integrated exactly over the profile's x range (breakpoints of both, zero crossings clipped).
pub fn cross_section(profile: &[PlanePoint], belt: &BeltProfile) -> CrossSection {
    let row;
    let pts = if profile.is_sorted_by(|a, b| a.x < b.x) {
        profile
    } else {
        row = Row::new(0.0, profile.to_vec());
        &row.points[..]
    };
    let (Some(first), Some(last)) = (pts.first(), pts.last()) else {
        return CrossSection::default();
    };
    let belt_pts = belt.points();
    let (mut i, mut j) = (0, belt_pts.partition_point(|p| p.x <= first.x));
    let mut prev: Option<(f64, f64)> = None;
    let mut out = CrossSection::default();
    let (mut moment, mut positive, mut signed) = (0.0, 0.0, 0.0);
    let mut push = |x: f64, h: f64, out: &mut CrossSection| {
        if let Some((xa, ha)) = prev {
            let (a, m, w) = positive_part(xa, ha, x, h);
            positive += a;
            moment += m;
            out.loaded_width_mm += w;
            out.below_width_mm += positive_part(xa, -ha, x, -h).2;
            out.measured_width_mm += x - xa;
            signed += 0.5 * (ha + h) * (x - xa);
        }
        out.peak_height_mm = out.peak_height_mm.max(h);
        out.below_mm = out.below_mm.max(-h);
        prev = Some((x, h));
    };
    while i < pts.len() {
        if j < belt_pts.len() && belt_pts[j].x < pts[i].x && belt_pts[j].x < last.x {
            let x = belt_pts[j].x;
            let y = polyline_y_at(pts, x).unwrap_or(0.0);
            push(x, y - belt_pts[j].y, &mut out);
            j += 1;
        } else {
            let p = pts[i];
            push(p.x, p.y - belt.y_at(p.x), &mut out);
            i += 1;
        }
    }
    // The area is the signed integral: measurement noise around an empty belt cancels across the
    // belt instead of adding its positive half point by point. What is left of it (the clipped
    // integral reads several percent of a pass's volume over a long empty stretch) is a few mm² per
    // frame, either side of 0: at or below the noise floor the tare measured, the belt is empty.
    // Centroid and width are of the part above the belt.
    out.signed_area_mm2 = signed;
    out.area_mm2 = if signed > belt.noise_floor_mm2() {
        signed
    } else {
        0.0
    };
    if positive > 0.0 {
        out.centre_offset_mm = moment / positive;
    }
    out
}

/// One frame's flow figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowSample {
    pub area_mm2: f64,
    /// Area × belt speed, m³/h.
    pub volume_flow_m3_h: f64,
    /// Volume flow × bulk density, t/h (0 without a density).
    pub mass_flow_t_h: f64,
    /// Volume passed so far, m³ (the cross-sections integrated over the belt travel, trapezoid rule).
    pub cumulative_volume_m3: f64,
    /// Mass passed so far, t (0 without a density).
    pub cumulative_mass_t: f64,
}

/// Integrates cross-sections along the belt travel into volume (and, with a bulk density, mass).
#[derive(Debug, Clone, Default)]
pub struct FlowMeter {
    bulk_density_kg_m3: Option<f64>,
    last: Option<(f64, f64)>,
    cumulative_mm3: f64,
}

impl FlowMeter {
    /// `bulk_density_kg_m3`: e.g. ~1600 for gravel; `None` for volume only.
    pub fn new(bulk_density_kg_m3: Option<f64>) -> Self {
        FlowMeter {
            bulk_density_kg_m3: bulk_density_kg_m3.filter(|d| d.is_finite() && *d > 0.0),
            ..Default::default()
        }
    }

    /// The frame at belt position `z_mm` (non-decreasing) with cross-section `area_mm2`, belt at `v_m_s`.
    pub fn push(&mut self, z_mm: f64, area_mm2: f64, v_m_s: f64) -> FlowSample {
        let area = if area_mm2.is_finite() {
            area_mm2.max(0.0)
        } else {
            0.0
        };
        if let Some((z0, a0)) = self.last {
            let dz = z_mm - z0;
            if dz > 0.0 {
                self.cumulative_mm3 += 0.5 * (a0 + area) * dz;
            }
        }
        self.last = Some((z_mm, area));
        // mm² → m² is 1e-6; per hour × 3600.
        let volume_flow_m3_h = area * 1e-6 * v_m_s.max(0.0) * 3600.0;
        let cumulative_volume_m3 = self.cumulative_mm3 * 1e-9;
        let t_per_m3 = self.bulk_density_kg_m3.map_or(0.0, |d| d / 1000.0);
        FlowSample {
            area_mm2: area,
            volume_flow_m3_h,
            mass_flow_t_h: volume_flow_m3_h * t_per_m3,
            cumulative_volume_m3,
            cumulative_mass_t: cumulative_volume_m3 * t_per_m3,
        }
    }

    pub fn cumulative_volume_m3(&self) -> f64 {
        self.cumulative_mm3 * 1e-9
    }

    /// The totals so far, for a frame that measured nothing (its area and flow are unknown, 0 here).
    pub fn current(&self) -> FlowSample {
        let cumulative_volume_m3 = self.cumulative_volume_m3();
        FlowSample {
            cumulative_volume_m3,
            cumulative_mass_t: cumulative_volume_m3
                * self.bulk_density_kg_m3.map_or(0.0, |d| d / 1000.0),
            ..Default::default()
        }
    }
}

/// Per-frame measurement of the load: the cross-section of a frame's dense profile above the belt and the
/// flow figures. Without an empty-belt profile every area is 0 (docs/formats.md: `area_mm2` is 0 where no belt
/// profile is known).
#[derive(Debug, Clone, Default)]
pub struct LoadMeter {
    belt: Option<BeltProfile>,
    flow: FlowMeter,
}

impl LoadMeter {
    pub fn new(belt: Option<BeltProfile>, bulk_density_kg_m3: Option<f64>) -> Self {
        LoadMeter {
            belt,
            flow: FlowMeter::new(bulk_density_kg_m3),
        }
    }

    pub fn belt(&self) -> Option<&BeltProfile> {
        self.belt.as_ref()
    }

    /// The frame at belt position `z_mm`, belt at `v_m_s`, with its dense profile on the laser plane.
    pub fn push(
        &mut self,
        z_mm: f64,
        v_m_s: f64,
        dense: &[PlanePoint],
    ) -> (CrossSection, FlowSample) {
        let section = self
            .belt
            .as_ref()
            .map(|b| cross_section(dense, b))
            .unwrap_or_default();
        let flow = self.flow.push(z_mm, section.area_mm2, v_m_s);
        (section, flow)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<PlanePoint> {
        v.iter().map(|&(x, y)| PlanePoint::new(x, y)).collect()
    }

    fn flat() -> BeltProfile {
        BeltProfile::flat(0.0, -400.0, 400.0).expect("valid")
    }

    #[test]
    fn trapezoid_plate_section() {
        // Top 200, bottom 300, height 50: (200 + 300) / 2 · 50 = 12 500 mm², centred.
        let p = pts(&[
            (-400.0, 0.0),
            (-150.0, 0.0),
            (-100.0, 50.0),
            (100.0, 50.0),
            (150.0, 0.0),
            (400.0, 0.0),
        ]);
        let s = cross_section(&p, &flat());
        assert!((s.area_mm2 - 12_500.0).abs() < 1e-9, "{s:?}");
        assert!(s.centre_offset_mm.abs() < 1e-9);
        assert_eq!(s.peak_height_mm, 50.0);
        assert!((s.loaded_width_mm - 300.0).abs() < 1e-9);
    }

    #[test]
    fn offset_prism_section_and_its_centroid() {
        // Triangle of base 200 and height 80 centred at x = 50: area 8000, centroid 50.
        let p = pts(&[
            (-400.0, 0.0),
            (-50.0, 0.0),
            (50.0, 80.0),
            (150.0, 0.0),
            (400.0, 0.0),
        ]);
        let s = cross_section(&p, &flat());
        assert!((s.area_mm2 - 8000.0).abs() < 1e-9, "{s:?}");
        assert!((s.centre_offset_mm - 50.0).abs() < 1e-9, "{s:?}");
        // Skewed triangle (0,0) (30,60) (90,0): centroid x = (0 + 30 + 90) / 3 = 40.
        let s = cross_section(&pts(&[(0.0, 0.0), (30.0, 60.0), (90.0, 0.0)]), &flat());
        assert!(
            (s.area_mm2 - 2700.0).abs() < 1e-9 && (s.centre_offset_mm - 40.0).abs() < 1e-9,
            "{s:?}"
        );
    }

    #[test]
    fn troughed_belt_and_parts_below_it() {
        // A V-trough y = |x| / 10; the load is 10 mm above it over [−200, 200] (profile sampled coarsely,
        // the belt's kink at 0 lies between profile points and is honoured).
        let belt =
            BeltProfile::new(pts(&[(-400.0, 40.0), (0.0, 0.0), (400.0, 40.0)])).expect("valid");
        let p = pts(&[(-200.0, 30.0), (-50.0, 15.0), (50.0, 15.0), (200.0, 30.0)]);
        let s = cross_section(&p, &belt);
        // Between ±50 the profile is flat at 15 while the belt dips to 0: extra triangle 50·5 … exactly
        // ∫(15 − |x|/10) over [−50, 50] = 1500 − 250 = 1250; outside, 10 × 300 = 3000.
        assert!((s.area_mm2 - 4250.0).abs() < 1e-9, "{s:?}");
        assert!((s.peak_height_mm - 15.0).abs() < 1e-12);
        // A profile dipping below the belt: what is below cancels what is above ((−10,−10)→(10,10):
        // +50 − 50 = 0) and the loaded width is the part above (10); (−10,−5)→(10,15): the signed
        // integral 0.5 · (−5 + 15) · 20 = 100.
        let s = cross_section(&pts(&[(-10.0, -10.0), (10.0, 10.0)]), &flat());
        assert!(
            s.area_mm2.abs() < 1e-12 && (s.loaded_width_mm - 10.0).abs() < 1e-12,
            "{s:?}"
        );
        let s = cross_section(&pts(&[(-10.0, -5.0), (10.0, 15.0)]), &flat());
        assert!((s.area_mm2 - 100.0).abs() < 1e-12, "{s:?}");
        // Entirely below: 0, not negative.
        let s = cross_section(&pts(&[(-10.0, -3.0), (10.0, -1.0)]), &flat());
        assert_eq!(s.area_mm2, 0.0);
    }

    #[test]
    fn flat_plate_and_prism_volumes_over_a_pass() {
        // The trapezoid plate section (12 500 mm²) over 1000 mm of belt, frames 20 mm apart at 1.2 m/s.
        let plate = pts(&[(-150.0, 0.0), (-100.0, 50.0), (100.0, 50.0), (150.0, 0.0)]);
        let prism = pts(&[(-100.0, 0.0), (0.0, 80.0), (100.0, 0.0)]);
        for (section, area) in [(plate, 12_500.0), (prism, 8000.0)] {
            let mut meter = FlowMeter::new(Some(1600.0));
            let mut last = FlowSample::default();
            for k in 0..=50 {
                let a = cross_section(&section, &flat()).area_mm2;
                last = meter.push(20.0 * k as f64, a, 1.2);
            }
            let expect_m3 = area * 1000.0 * 1e-9;
            assert!(
                (last.cumulative_volume_m3 - expect_m3).abs() < 1e-12,
                "{last:?}"
            );
            assert!((last.volume_flow_m3_h - area * 1e-6 * 1.2 * 3600.0).abs() < 1e-9);
            assert!((last.mass_flow_t_h - last.volume_flow_m3_h * 1.6).abs() < 1e-9);
            assert!((last.cumulative_mass_t - expect_m3 * 1.6).abs() < 1e-12);
        }
    }

    #[test]
    fn load_meter_is_zero_without_a_belt() {
        let p = pts(&[(-100.0, 0.0), (0.0, 80.0), (100.0, 0.0)]);
        let (s, f) = LoadMeter::new(None, None).push(0.0, 1.0, &p);
        assert_eq!((s.area_mm2, f.volume_flow_m3_h), (0.0, 0.0));
        let mut meter = LoadMeter::new(Some(flat()), Some(1600.0));
        meter.push(0.0, 1.0, &p);
        let (s, f) = meter.push(100.0, 1.0, &p);
        assert!((s.area_mm2 - 8000.0).abs() < 1e-9);
        assert!((f.cumulative_volume_m3 - 8000.0 * 100.0 * 1e-9).abs() < 1e-15);
        assert!((f.volume_flow_m3_h - 8000.0e-6 * 3600.0).abs() < 1e-9);
    }

    #[test]
    fn the_noise_floor_zeroes_an_empty_belts_small_cross_sections() {
        let belt = BeltProfile::flat(0.0, -100.0, 100.0)
            .unwrap()
            .with_noise(2.0);
        assert_eq!(belt.noise_floor_mm2(), 6.0);
        let at = |h: f64| {
            let p = [PlanePoint::new(-100.0, h), PlanePoint::new(100.0, h)];
            cross_section(&p, &belt)
        };
        // 0.025 mm over 200 mm: 5 mm², below the floor; 0.05 mm: 10 mm², above it.
        assert_eq!(at(0.025).area_mm2, 0.0);
        assert!((at(0.025).signed_area_mm2 - 5.0).abs() < 1e-9);
        assert!((at(0.05).area_mm2 - 10.0).abs() < 1e-9);
        assert_eq!(at(-1.0).area_mm2, 0.0);
        assert!(
            (at(-1.0).below_mm - 1.0).abs() < 1e-12
                && (at(-1.0).below_width_mm - 200.0).abs() < 1e-9
        );
        // The noise goes into belt.toml and comes back.
        let back = BeltProfile::from_toml(&belt.to_toml()).unwrap();
        assert_eq!(back, belt);
        assert!(matches!(
            BeltProfile::from_toml("x_mm = [0.0, 1.0]\ny_mm = [0.0, 0.0]\nnoise_area_mm2 = -1.0\n"),
            Err(MeasureError::Invalid(reason)) if reason.contains("noise_area_mm2")
        ));
        let plain = BeltProfile::from_toml("x_mm = [0.0, 1.0]\ny_mm = [0.0, 0.0]\n").unwrap();
        assert_eq!(plain.noise_floor_mm2(), 0.0);
    }

    #[test]
    fn tare_averages_and_round_trips_through_toml() {
        let a = pts(&[(-400.0, 1.0), (400.0, 1.0)]);
        let b = pts(&[(-390.0, 3.0), (0.0, 5.0), (410.0, 3.0)]);
        let belt = tare([&a[..], &b[..]], 10.0).expect("tare");
        assert_eq!(belt.points().first().map(|p| p.x), Some(-400.0));
        assert_eq!(belt.y_at(0.0), 3.0); // (1 + 5) / 2
        assert!((belt.y_at(-390.0) - 2.0).abs() < 1e-12);
        let back = BeltProfile::from_toml(&belt.to_toml()).expect("parses");
        assert_eq!(back, belt);
        for text in [
            "x_mm = [0.0]\ny_mm = [1.0]",
            "x_mm = [0.0, 1.0]\ny_mm = [1.0]",
        ] {
            let e = BeltProfile::from_toml(text);
            assert!(matches!(e, Err(MeasureError::Invalid(_))), "{e:?}");
        }
        let none = tare(std::iter::empty(), 10.0);
        assert!(matches!(none, Err(MeasureError::Invalid(_))), "{none:?}");
    }
}
