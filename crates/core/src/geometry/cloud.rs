//! The point cloud of §IV-A: feature pixels to `(x, y)` on the laser plane, and each frame's position `z`
//! along the belt from its timestamp and the belt speed.

use crate::geometry::calibration::Calibration;

/// A point on the laser plane, millimetres (`x` across the belt, `y` height; docs/formats.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanePoint {
    pub x: f64,
    pub y: f64,
}

impl PlanePoint {
    pub const fn new(x: f64, y: f64) -> Self {
        PlanePoint { x, y }
    }

    pub fn distance(self, other: PlanePoint) -> f64 {
        // Not `hypot`: millimetre coordinates cannot overflow, and sqrt is several times faster.
        let (dx, dy) = (self.x - other.x, self.y - other.y);
        (dx * dx + dy * dy).sqrt()
    }

    pub fn midpoint(self, other: PlanePoint) -> PlanePoint {
        PlanePoint::new(0.5 * (self.x + other.x), 0.5 * (self.y + other.y))
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error("frame {frame}: timestamp {t_s} s or belt speed {v_m_s} m/s is not finite")]
    NonFinite { frame: u64, t_s: f64, v_m_s: f64 },
    #[error("frame {frame}: timestamp {t_s} s is before the previous frame's {prev_s} s")]
    TimeReversed { frame: u64, t_s: f64, prev_s: f64 },
    #[error(
        "frame {frame}: negative belt speed {v_m_s} m/s (the surface is built in travel order)"
    )]
    NegativeSpeed { frame: u64, v_m_s: f64 },
}

/// The belt travel `z` (mm) of each frame: `z_0 = 0`, `z_k = z_{k-1} + v_k (t_k − t_{k-1})` (§IV-A;
/// the paper's `v_k t_k` with `t_k` the acquisition interval), `v_k` the speed logged with frame `k`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BeltTravel {
    frames: u64,
    last_t_s: Option<f64>,
    z_mm: f64,
}

impl BeltTravel {
    pub fn new() -> Self {
        Self::default()
    }

    /// Advances to the next frame, captured at `t_s` seconds with the belt at `v_m_s` m/s; returns its z (mm).
    pub fn advance(&mut self, t_s: f64, v_m_s: f64) -> Result<f64, CloudError> {
        let frame = self.frames;
        if !t_s.is_finite() || !v_m_s.is_finite() {
            return Err(CloudError::NonFinite { frame, t_s, v_m_s });
        }
        if v_m_s < 0.0 {
            return Err(CloudError::NegativeSpeed { frame, v_m_s });
        }
        if let Some(prev_s) = self.last_t_s {
            if t_s < prev_s {
                return Err(CloudError::TimeReversed { frame, t_s, prev_s });
            }
            // m/s × s = m; × 1000 for millimetres.
            self.z_mm += 1000.0 * v_m_s * (t_s - prev_s);
        }
        self.last_t_s = Some(t_s);
        self.frames += 1;
        Ok(self.z_mm)
    }

    /// The z (mm) of the latest frame (0 before and at the first).
    pub fn z_mm(&self) -> f64 {
        self.z_mm
    }

    /// Frames seen so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

/// Which pixel frame the image stage's coordinates are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PixelOrigin {
    /// Full-frame pixels (the calibration's own).
    #[default]
    FullFrame,
    /// Pixels of the ROI: `(u − roi.x, v − roi.y)`.
    Roi,
}

/// Projects pixels onto the laser plane (lens distortion undone first). Pixels that map to infinity
/// (beyond the horizon of the homography) are dropped.
pub fn project_pixels(
    cal: &Calibration,
    pixels: &[(f64, f64)],
    origin: PixelOrigin,
) -> Vec<PlanePoint> {
    let (du, dv) = match origin {
        PixelOrigin::FullFrame => (0.0, 0.0),
        PixelOrigin::Roi => (f64::from(cal.roi.x), f64::from(cal.roi.y)),
    };
    pixels
        .iter()
        .filter_map(|&(u, v)| cal.pixel_to_plane(u + du, v + dv))
        .map(|(x, y)| PlanePoint::new(x, y))
        .collect()
}

/// One row of the surface: points of the plane `z = z_mm`, strictly increasing in `x`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Row {
    pub z_mm: f64,
    pub points: Vec<PlanePoint>,
}

/// Points closer than this in `x` are one point: the mesh is a height field over `(x, z)`, and its
/// vertices are `f32`, so two points far closer than `f32` resolves at the belt's width would make a
/// triangle whose orientation rounding decides; a pixel is three orders of magnitude wider.
const X_EPSILON_MM: f64 = 1e-3;

impl Row {
    /// A row from points in any order: non-finite points dropped, sorted by `x`, and of points with the
    /// same `x` (within [`X_EPSILON_MM`]) only the first kept, since Delaunay in `(x, z)` would merge them.
    pub fn new(z_mm: f64, mut points: Vec<PlanePoint>) -> Row {
        points.retain(|p| p.x.is_finite() && p.y.is_finite());
        if !points.is_sorted_by(|a, b| a.x < b.x) {
            points.sort_by(|a, b| a.x.total_cmp(&b.x));
        }
        points.dedup_by(|b, a| b.x - a.x < X_EPSILON_MM);
        Row { z_mm, points }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The piecewise-linear profile at `x`, held constant beyond the ends; `None` for an empty row.
    pub fn y_at(&self, x: f64) -> Option<f64> {
        polyline_y_at(&self.points, x)
    }
}

/// `y(x)` of a polyline sorted by `x`, linear between points, constant beyond the ends.
pub fn polyline_y_at(points: &[PlanePoint], x: f64) -> Option<f64> {
    let first = points.first()?;
    let last = points.last()?;
    if x <= first.x {
        return Some(first.y);
    }
    if x >= last.x {
        return Some(last.y);
    }
    let i = points.partition_point(|p| p.x <= x);
    let (a, b) = (points[i - 1], points[i]);
    let t = (x - a.x) / (b.x - a.x);
    Some(a.y + t * (b.y - a.y))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Roi;
    use nalgebra::Matrix3;

    #[test]
    fn belt_travel_integrates_speed_over_intervals() {
        let mut travel = BeltTravel::new();
        assert_eq!(travel.advance(10.0, 6.0), Ok(0.0));
        let z1 = travel.advance(10.0 + 1.0 / 60.0, 6.0).expect("ok");
        assert!((z1 - 100.0).abs() < 1e-9, "{z1}");
        // v_k is the speed logged with frame k, applied over (t_{k-1}, t_k].
        let z2 = travel.advance(10.0 + 2.0 / 60.0, 1.2).expect("ok");
        assert!((z2 - 120.0).abs() < 1e-9, "{z2}");
        assert!(matches!(
            travel.advance(10.0, 1.0),
            Err(CloudError::TimeReversed { frame: 3, .. })
        ));
        assert!(matches!(
            travel.advance(11.0, f64::NAN),
            Err(CloudError::NonFinite { .. })
        ));
        assert!(matches!(
            travel.advance(11.0, -1.0),
            Err(CloudError::NegativeSpeed { .. })
        ));
        assert_eq!(travel.frames(), 3);
    }

    #[test]
    fn row_sorts_drops_non_finite_and_same_x() {
        let row = Row::new(
            5.0,
            vec![
                PlanePoint::new(3.0, 1.0),
                PlanePoint::new(f64::NAN, 0.0),
                PlanePoint::new(-1.0, 2.0),
                PlanePoint::new(3.0, 9.0),
            ],
        );
        assert_eq!(
            row.points,
            vec![PlanePoint::new(-1.0, 2.0), PlanePoint::new(3.0, 1.0)]
        );
        assert_eq!(row.y_at(1.0), Some(1.5));
        assert_eq!(row.y_at(-9.0), Some(2.0));
        assert_eq!(Row::default().y_at(0.0), None);
    }

    #[test]
    fn roi_pixels_are_shifted_to_the_full_frame() {
        // x = u − 640, y = 720 − v: a pure translation/flip.
        let h = Matrix3::new(1.0, 0.0, -640.0, 0.0, -1.0, 720.0, 0.0, 0.0, 1.0);
        let cal = Calibration::new(h, Roi::PAPER, None).expect("valid");
        let full = project_pixels(&cal, &[(640.0, 700.0)], PixelOrigin::FullFrame);
        assert_eq!(full, vec![PlanePoint::new(0.0, 20.0)]);
        let roi = project_pixels(&cal, &[(425.0, 550.0)], PixelOrigin::Roi);
        assert_eq!(roi, vec![PlanePoint::new(0.0, 20.0)]);
    }
}
