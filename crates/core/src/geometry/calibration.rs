//! The camera-to-laser-plane calibration (`calibration.toml`, docs/formats.md):
//! an optional OpenCV lens-distortion model undone first, then a homography from full-frame pixels
//! `(u, v, 1)` to `(x_mm, y_mm, w)` on the laser plane (paper §IV-A, Fig. 5).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::frame::Roi;
use crate::table::{Column, Header, Row, Rules, Table, TableError};

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{path}: cannot read the calibration: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid calibration file: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("calibration: {0}")]
    Invalid(String),
    #[error("{path}:{line}: {reason}")]
    Points {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("calibration needs at least 4 point correspondences, got {0}")]
    TooFewPoints(usize),
    #[error("calibration points are degenerate: {0}")]
    Degenerate(String),
}

/// OpenCV's pinhole intrinsics with the distortion `dist = [k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub dist: [f64; 5],
}

impl CameraModel {
    /// Applies the distortion to an ideal (undistorted) pixel: where a lens puts that ray.
    pub fn distort(&self, u: f64, v: f64) -> (f64, f64) {
        let (x, y) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (xd, yd) = self.distort_normalized(x, y);
        (xd * self.fx + self.cx, yd * self.fy + self.cy)
    }

    /// Undoes the distortion of an observed pixel (fixed-point iteration, as OpenCV's `undistortPoints`).
    pub fn undistort(&self, u: f64, v: f64) -> (f64, f64) {
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let [k1, k2, p1, p2, k3] = self.dist;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let converged = (nx - x).abs() < 1e-12 && (ny - y).abs() < 1e-12;
            (x, y) = (nx, ny);
            if converged {
                break;
            }
        }
        (x * self.fx + self.cx, y * self.fy + self.cy)
    }

    fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    fn is_valid(&self) -> bool {
        [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .chain(self.dist.iter())
            .all(|v| v.is_finite())
            && self.fx != 0.0
            && self.fy != 0.0
    }
}

/// A rolling-shutter sensor's readout: row `v` starts its exposure `(v − timestamp_row) · line_time_s`
/// after the frame's timestamp, so at belt speed `s` it sees the belt `s · (v − timestamp_row) ·
/// line_time_s` further along than the frame's row. A global shutter has none.
///
/// At high belt speeds the line's points on a heap and on the belt beside it are millimetres of belt
/// apart. The surface is rough at that scale, so no height correction from the row before can move a
/// point to the frame's row: the reconstruction places each point where it was seen instead
/// ([`Calibration::belt_offset_mm`]; docs/method.md, "flowtwin's detectors", the rolling shutter).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Readout {
    /// Seconds between the exposure starts of two successive sensor rows.
    pub line_time_s: f64,
    /// The full-frame row whose exposure the frame's timestamp marks; the ROI's middle when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp_row: Option<f64>,
}

impl Readout {
    /// The time (s) after the frame's timestamp at which full-frame row `v` was exposed.
    pub fn row_delay_s(&self, v: f64, roi: Roi) -> f64 {
        let reference = self
            .timestamp_row
            .unwrap_or(f64::from(roi.y) + 0.5 * f64::from(roi.height));
        (v - reference) * self.line_time_s
    }

    fn is_valid(&self) -> bool {
        self.line_time_s.is_finite()
            && self.line_time_s >= 0.0
            && self.timestamp_row.is_none_or(f64::is_finite)
    }
}

/// The file layout of `calibration.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CalibrationFile {
    image_to_plane: [[f64; 3]; 3],
    roi: Roi,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera: Option<CameraModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    readout: Option<Readout>,
}

/// A validated calibration: the homography is finite and invertible.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Full-frame pixel `(u, v, 1)` → `(x_mm, y_mm, w)` on the laser plane.
    pub image_to_plane: Matrix3<f64>,
    /// The inverse: plane `(x_mm, y_mm, 1)` → pixel.
    pub plane_to_image: Matrix3<f64>,
    pub roi: Roi,
    pub camera: Option<CameraModel>,
    /// The rolling shutter's readout, when the sensor has one.
    pub readout: Option<Readout>,
}

impl Calibration {
    /// Builds and validates a calibration (finite, non-singular homography; finite camera model).
    pub fn new(
        image_to_plane: Matrix3<f64>,
        roi: Roi,
        camera: Option<CameraModel>,
    ) -> Result<Self, CalibrationError> {
        if !image_to_plane.iter().all(|v| v.is_finite()) {
            return Err(CalibrationError::Invalid(
                "image_to_plane has a non-finite entry".into(),
            ));
        }
        let scale = image_to_plane.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let det = image_to_plane.determinant();
        if scale == 0.0 || !det.is_finite() || det.abs() <= 1e-12 * scale.powi(3) {
            return Err(CalibrationError::Invalid(format!(
                "image_to_plane is singular (determinant {det:e})"
            )));
        }
        let plane_to_image = image_to_plane
            .try_inverse()
            .ok_or_else(|| CalibrationError::Invalid("image_to_plane cannot be inverted".into()))?;
        if let Some(cam) = &camera
            && !cam.is_valid()
        {
            return Err(CalibrationError::Invalid(
                "camera intrinsics are not finite or fx/fy is 0".into(),
            ));
        }
        if roi.width == 0 || roi.height == 0 {
            return Err(CalibrationError::Invalid(format!("the ROI {roi} is empty")));
        }
        Ok(Calibration {
            image_to_plane,
            plane_to_image,
            roi,
            camera,
            readout: None,
        })
    }

    /// The same calibration with a rolling shutter's readout (`None`: a global shutter).
    pub fn with_readout(mut self, readout: Option<Readout>) -> Result<Self, CalibrationError> {
        if let Some(r) = &readout
            && !r.is_valid()
        {
            return Err(CalibrationError::Invalid(format!(
                "readout line_time_s {} must be finite and ≥ 0, timestamp_row finite",
                r.line_time_s
            )));
        }
        self.readout = readout.filter(|r| r.line_time_s > 0.0);
        Ok(self)
    }

    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            CalibrationError::Parse { reason, .. } | CalibrationError::Invalid(reason) => {
                CalibrationError::Parse {
                    path: path.to_owned(),
                    reason,
                }
            }
            other => other,
        })
    }

    pub fn from_toml(text: &str) -> Result<Self, CalibrationError> {
        let file: CalibrationFile = toml::from_str(text).map_err(|e| CalibrationError::Parse {
            path: PathBuf::new(),
            reason: e.to_string(),
        })?;
        Calibration::new(
            Matrix3::from_fn(|r, c| file.image_to_plane[r][c]),
            file.roi,
            file.camera,
        )?
        .with_readout(file.readout)
    }

    pub fn to_toml(&self) -> String {
        let m = &self.image_to_plane;
        let file = CalibrationFile {
            image_to_plane: [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)])),
            roi: self.roi,
            camera: self.camera,
            readout: self.readout,
        };
        let body = toml::to_string(&file).unwrap_or_default();
        format!(
            "# pixel (u, v, 1) of the full frame -> (x_mm, y_mm, w) on the laser plane, row-major\n{body}"
        )
    }

    /// How far along the belt (mm) past the frame's row the point `(x_mm, y_mm)` of the laser plane was
    /// seen with the belt at `v_m_s`: the [`Readout`]'s delay of the sensor row that sees it. 0 for a
    /// global shutter or a point the camera cannot see.
    pub fn belt_offset_mm(&self, x_mm: f64, y_mm: f64, v_m_s: f64) -> f64 {
        let Some(readout) = &self.readout else {
            return 0.0;
        };
        match self.plane_to_pixel(x_mm, y_mm) {
            Some((_, v)) if v_m_s.is_finite() => 1000.0 * v_m_s * readout.row_delay_s(v, self.roi),
            _ => 0.0,
        }
    }

    /// A full-frame pixel to `(x_mm, y_mm)` on the laser plane; `None` at the horizon (w ≈ 0).
    pub fn pixel_to_plane(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let (u, v) = match &self.camera {
            Some(cam) if cam.dist.iter().any(|&d| d != 0.0) => cam.undistort(u, v),
            _ => (u, v),
        };
        apply_homography(&self.image_to_plane, u, v)
    }

    /// A point of the laser plane to the full-frame pixel where the camera sees it.
    pub fn plane_to_pixel(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (u, v) = apply_homography(&self.plane_to_image, x, y)?;
        Some(match &self.camera {
            Some(cam) if cam.dist.iter().any(|&d| d != 0.0) => cam.distort(u, v),
            _ => (u, v),
        })
    }
}

/// `H · (a, b, 1)` dehomogenised; `None` where the result is at infinity or not finite.
pub fn apply_homography(h: &Matrix3<f64>, a: f64, b: f64) -> Option<(f64, f64)> {
    let p = h * Vector3::new(a, b, 1.0);
    if p.z.abs() < 1e-15 {
        return None;
    }
    let (x, y) = (p.x / p.z, p.y / p.z);
    (x.is_finite() && y.is_finite()).then_some((x, y))
}

/// One pixel ↔ laser-plane correspondence: a line `u,v,x_mm,y_mm` of the `calibrate --points` CSV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Full-frame pixel `(u, v)`.
    pub pixel: (f64, f64),
    /// `(x_mm, y_mm)` on the laser plane.
    pub plane: (f64, f64),
}

/// A homography fitted by [`fit_homography`] and how well it reproduces its own points on the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomographyFit {
    /// Pixel `(u, v, 1)` → `(x_mm, y_mm, w)`, scaled so that `h[(2, 2)] = 1` where possible.
    pub image_to_plane: Matrix3<f64>,
    /// Root-mean-square distance on the plane between the mapped pixels and their plane points.
    pub rms_mm: f64,
    /// The largest of those distances.
    pub max_mm: f64,
}

/// The homography from `pixels[i]` to `plane[i]` by the normalised DLT (Hartley & Zisserman, Alg. 4.2):
/// both point sets are moved to their centroid and scaled to a mean distance √2, the 2n × 9 system is
/// solved by SVD (the right singular vector of the smallest singular value), and the normalisation
/// is undone. Needs ≥ 4 finite correspondences that are not all collinear.
fn fit_homography(
    pixels: &[(f64, f64)],
    plane: &[(f64, f64)],
) -> Result<HomographyFit, CalibrationError> {
    if pixels.len() != plane.len() {
        return Err(CalibrationError::Invalid(format!(
            "{} pixels but {} plane points",
            pixels.len(),
            plane.len()
        )));
    }
    let n = pixels.len();
    if n < 4 {
        return Err(CalibrationError::TooFewPoints(n));
    }
    if let Some(i) = (0..n).find(|&i| {
        ![pixels[i].0, pixels[i].1, plane[i].0, plane[i].1]
            .iter()
            .all(|v| v.is_finite())
    }) {
        return Err(CalibrationError::Invalid(format!(
            "point {} has a non-finite coordinate",
            i + 1
        )));
    }
    let t_pix = normalizing_transform(pixels, "pixel")?;
    let t_plane = normalizing_transform(plane, "plane")?;
    let hn = null_homography(dlt_system(pixels, plane, &t_pix, &t_plane))?;
    let t_plane_inv = t_plane
        .try_inverse()
        .ok_or_else(|| CalibrationError::Degenerate("plane points coincide".into()))?;
    let mut m = t_plane_inv * hn * t_pix;
    let scale = if m[(2, 2)].abs() > 1e-12 * m.norm() {
        m[(2, 2)]
    } else {
        m.norm()
    };
    m /= scale;
    let mut sum2 = 0.0;
    let mut max = 0.0f64;
    for (&p, &q) in pixels.iter().zip(plane) {
        let (x, y) = apply_homography(&m, p.0, p.1).ok_or_else(|| {
            CalibrationError::Degenerate(format!("pixel ({}, {}) maps to infinity", p.0, p.1))
        })?;
        let d2 = (x - q.0).powi(2) + (y - q.1).powi(2);
        sum2 += d2;
        max = max.max(d2.sqrt());
    }
    Ok(HomographyFit {
        image_to_plane: m,
        rms_mm: (sum2 / n as f64).sqrt(),
        max_mm: max,
    })
}

/// The DLT's 2n × 9 system `A h = 0` of the normalised correspondences (two rows a point).
fn dlt_system(
    pixels: &[(f64, f64)],
    plane: &[(f64, f64)],
    t_pix: &Matrix3<f64>,
    t_plane: &Matrix3<f64>,
) -> nalgebra::DMatrix<f64> {
    // Zero rows pad the system to 9 × 9 for n = 4, so that the SVD yields the full right null space.
    let rows = (2 * pixels.len()).max(9);
    let mut a = nalgebra::DMatrix::<f64>::zeros(rows, 9);
    for (i, (&p, &q)) in pixels.iter().zip(plane).enumerate() {
        let (x, y) = apply_affine(t_pix, p);
        let (xp, yp) = apply_affine(t_plane, q);
        let r = 2 * i;
        for (c, v) in [-x, -y, -1.0, 0.0, 0.0, 0.0, xp * x, xp * y, xp]
            .into_iter()
            .enumerate()
        {
            a[(r, c)] = v;
        }
        for (c, v) in [0.0, 0.0, 0.0, -x, -y, -1.0, yp * x, yp * y, yp]
            .into_iter()
            .enumerate()
        {
            a[(r + 1, c)] = v;
        }
    }
    a
}

/// The homography spanning the system's null space: the right singular vector of the smallest
/// singular value, when that alone is (near) zero and the matrix it makes is not singular.
fn null_homography(a: nalgebra::DMatrix<f64>) -> Result<Matrix3<f64>, CalibrationError> {
    let svd = a.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or_else(|| CalibrationError::Degenerate("the SVD did not converge".into()))?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let (s_min2, s_max) = (
        svd.singular_values[order[1]],
        svd.singular_values[order[order.len() - 1]],
    );
    // A second (near-)zero singular value: the points do not pin down a single homography.
    if s_min2.is_nan() || s_min2 <= 1e-10 * s_max {
        return Err(CalibrationError::Degenerate(
            "the correspondences do not determine a homography (too many collinear points?)".into(),
        ));
    }
    let h = v_t.row(order[0]);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let norm = hn.norm();
    let det = hn.determinant();
    if det.is_nan() || det.abs() <= 1e-10 * norm.powi(3) {
        return Err(CalibrationError::Degenerate(
            "the fitted homography is singular (are three of four points collinear?)".into(),
        ));
    }
    Ok(hn)
}

/// Hartley's similarity: centroid to the origin, mean distance √2; an error for coincident or collinear sets.
fn normalizing_transform(pts: &[(f64, f64)], what: &str) -> Result<Matrix3<f64>, CalibrationError> {
    let n = pts.len() as f64;
    let (cx, cy) = pts
        .iter()
        .fold((0.0, 0.0), |(sx, sy), &(x, y)| (sx + x / n, sy + y / n));
    let mean_dist = pts
        .iter()
        .map(|&(x, y)| (x - cx).hypot(y - cy))
        .sum::<f64>()
        / n;
    if mean_dist.is_nan() || mean_dist <= 0.0 {
        return Err(CalibrationError::Degenerate(format!(
            "all {what} points coincide"
        )));
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    // The 2 × 2 scatter of the normalised points: a vanishing small eigenvalue means collinear.
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        let (dx, dy) = ((x - cx) * s, (y - cy) * s);
        sxx += dx * dx / n;
        sxy += dx * dy / n;
        syy += dy * dy / n;
    }
    let half_tr = 0.5 * (sxx + syy);
    let disc = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    if half_tr - disc < 1e-9 * (half_tr + disc) {
        return Err(CalibrationError::Degenerate(format!(
            "the {what} points are collinear"
        )));
    }
    Ok(Matrix3::new(
        s,
        0.0,
        -s * cx,
        0.0,
        s,
        -s * cy,
        0.0,
        0.0,
        1.0,
    ))
}

fn apply_affine(t: &Matrix3<f64>, (x, y): (f64, f64)) -> (f64, f64) {
    (
        t[(0, 0)] * x + t[(0, 1)] * y + t[(0, 2)],
        t[(1, 0)] * x + t[(1, 1)] * y + t[(1, 2)],
    )
}

impl Calibration {
    /// Fits and validates a calibration from correspondences of observed pixels. With a camera model the
    /// pixels are undistorted first, as [`Calibration::pixel_to_plane`] does.
    pub fn fit(
        points: &[Correspondence],
        roi: Roi,
        camera: Option<CameraModel>,
    ) -> Result<(Calibration, HomographyFit), CalibrationError> {
        let pixels: Vec<(f64, f64)> = points
            .iter()
            .map(|c| match &camera {
                Some(cam) => cam.undistort(c.pixel.0, c.pixel.1),
                None => c.pixel,
            })
            .collect();
        let plane: Vec<(f64, f64)> = points.iter().map(|c| c.plane).collect();
        let fit = fit_homography(&pixels, &plane)?;
        Ok((Calibration::new(fit.image_to_plane, roi, camera)?, fit))
    }
}

/// Reads the `u,v,x_mm,y_mm` correspondences of a CSV file (see [`parse_correspondences`]).
pub fn read_correspondences(path: &Path) -> Result<Vec<Correspondence>, CalibrationError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_correspondences(&text, path)
}

/// Parses correspondences, one per line. A header naming the columns `u`, `v`, `x_mm`, `y_mm` (any order,
/// more columns allowed) is optional; without one the first four columns are taken in that order. Blank lines
/// and lines starting with `#` are skipped. Errors name `path` and the 1-based line.
fn parse_correspondences(text: &str, path: &Path) -> Result<Vec<Correspondence>, CalibrationError> {
    let err = |line: u64, reason: String| CalibrationError::Points {
        path: path.to_owned(),
        line: line as usize,
        reason,
    };
    let rules = Rules {
        header: Header::Optional,
        comments: true,
    };
    let table = Table::<PointRow>::new(text, rules).map_err(|e| match e {
        TableError::Columns { line, .. } => err(line, e.to_string()),
        TableError::Empty { .. } => err(1, e.to_string()),
    })?;
    table
        .map(|(line, row)| {
            let r = row.map_err(|reason| err(line, reason))?;
            Ok(Correspondence {
                pixel: (r.u, r.v),
                plane: (r.x_mm, r.y_mm),
            })
        })
        .collect()
}

/// A row of the `calibrate --points` CSV.
#[derive(Deserialize)]
struct PointRow {
    u: f64,
    v: f64,
    x_mm: f64,
    y_mm: f64,
}

impl Row for PointRow {
    const COLUMNS: &'static [Column] = &[
        Column::number("u"),
        Column::number("v"),
        Column::number("x_mm"),
        Column::number("y_mm"),
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Calibration {
        let h = Matrix3::new(0.9, 0.01, -576.0, 0.002, -1.1, 420.0, 1e-6, 2e-5, 1.0);
        Calibration::new(h, Roi::PAPER, None).expect("valid")
    }

    type Pairs = (Vec<(f64, f64)>, Vec<(f64, f64)>);

    #[test]
    fn a_readout_round_trips_and_times_rows_from_its_reference() {
        let readout = Readout {
            line_time_s: 2e-6,
            timestamp_row: None,
        };
        let cal = sample().with_readout(Some(readout)).expect("valid");
        let back = Calibration::from_toml(&cal.to_toml()).expect("parses");
        assert_eq!(back.readout, Some(readout));
        // Roi::PAPER is rows 150..650: its middle, row 400, is the timestamp's row.
        let r = back.readout.expect("kept");
        assert_eq!(r.row_delay_s(400.0, back.roi), 0.0);
        assert!((r.row_delay_s(650.0, back.roi) - 250.0 * 2e-6).abs() < 1e-15);
        let early = Readout {
            timestamp_row: Some(150.0),
            ..readout
        };
        assert!((early.row_delay_s(400.0, back.roi) - 250.0 * 2e-6).abs() < 1e-15);
        // A global shutter writes no section; a negative line time is refused by name.
        assert!(!sample().to_toml().contains("readout"));
        // A point the camera sees in row 650, 250 rows below the middle: 250 · 2 µs · 6 m/s = 3 mm on.
        let (x, y) = back.pixel_to_plane(640.0, 650.0).expect("on the plane");
        assert!((back.belt_offset_mm(x, y, 6.0) - 3.0).abs() < 1e-9);
        assert_eq!(sample().belt_offset_mm(x, y, 6.0), 0.0);
        let bad = format!("{}\n[readout]\nline_time_s = -1e-6\n", sample().to_toml());
        let err = Calibration::from_toml(&bad)
            .expect_err("negative")
            .to_string();
        assert!(err.contains("line_time_s"), "{err}");
    }

    fn grid_points(h: &Matrix3<f64>) -> Pairs {
        let mut pix = Vec::new();
        let mut plane = Vec::new();
        for &(u, v) in &[
            (100.0, 200.0),
            (1100.0, 180.0),
            (1150.0, 650.0),
            (150.0, 640.0),
            (640.0, 400.0),
            (300.0, 500.0),
        ] {
            pix.push((u, v));
            plane.push(apply_homography(h, u, v).expect("finite"));
        }
        (pix, plane)
    }

    #[test]
    fn dlt_recovers_the_matrix_from_exact_correspondences() {
        let truth = sample().image_to_plane;
        for n in [4, 6] {
            let (pix, plane) = grid_points(&truth);
            let fit = fit_homography(&pix[..n], &plane[..n]).expect("fits");
            // Equal up to scale; both have h22 = 1.
            let rel = (fit.image_to_plane - truth).norm() / truth.norm();
            assert!(rel < 1e-9, "n = {n}: relative error {rel:e}");
            assert!(fit.rms_mm < 1e-9, "{}", fit.rms_mm);
        }
    }

    #[test]
    fn dlt_reports_the_rms_of_noisy_points() {
        let truth = sample().image_to_plane;
        let (pix, mut plane) = grid_points(&truth);
        for (i, p) in plane.iter_mut().enumerate() {
            p.0 += if i % 2 == 0 { 0.5 } else { -0.5 };
        }
        let fit = fit_homography(&pix, &plane).expect("fits");
        assert!(fit.rms_mm > 0.1 && fit.rms_mm < 0.6, "{}", fit.rms_mm);
    }

    #[test]
    fn dlt_rejects_too_few_collinear_and_non_finite_points() {
        let truth = sample().image_to_plane;
        let (pix, plane) = grid_points(&truth);
        assert!(matches!(
            fit_homography(&pix[..3], &plane[..3]),
            Err(CalibrationError::TooFewPoints(3))
        ));
        let line: Vec<(f64, f64)> = (0..6).map(|i| (10.0 * i as f64, 5.0 * i as f64)).collect();
        assert!(matches!(
            fit_homography(&line, &plane),
            Err(CalibrationError::Degenerate(_))
        ));
        // Three of four collinear: no homography maps them onto a proper quadrilateral.
        let three = [(0.0, 0.0), (10.0, 0.0), (20.0, 0.0), (0.0, 10.0)];
        let quad = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
        assert!(matches!(
            fit_homography(&three, &quad),
            Err(CalibrationError::Degenerate(_))
        ));
        let mut bad = pix.clone();
        bad[2].0 = f64::NAN;
        assert!(matches!(
            fit_homography(&bad, &plane),
            Err(CalibrationError::Invalid(reason)) if reason.contains("non-finite")
        ));
    }

    proptest::proptest! {
        #[test]
        fn dlt_recovers_random_homographies(
            persp in (-2e-4..2e-4f64, -2e-4..2e-4f64),
            scale in 0.5..2.0f64,
            angle in -0.3..0.3f64,
            shift in (-700.0..700.0f64, -700.0..700.0f64),
            pixels in proptest::collection::vec((0.0..1280.0f64, 0.0..720.0f64), 8..20),
        ) {
            let (c, s) = (angle.cos() * scale, angle.sin() * scale);
            let truth = Matrix3::new(c, -s, shift.0, s, c, shift.1, persp.0 * 0.1, persp.1 * 0.1, 1.0);
            let plane: Option<Vec<(f64, f64)>> =
                pixels.iter().map(|&(u, v)| apply_homography(&truth, u, v)).collect();
            let plane = plane.expect("finite");
            // Random points may be (nearly) collinear; the fit may refuse them, but never return a wrong H.
            if let Ok(fit) = fit_homography(&pixels, &plane) {
                let rel = (fit.image_to_plane - truth).norm() / truth.norm();
                proptest::prop_assert!(rel < 1e-6, "relative error {rel:e}");
                proptest::prop_assert!(fit.rms_mm < 1e-6);
            }
        }
    }

    #[test]
    fn csv_errors_name_file_and_line() {
        let path = Path::new("pts.csv");
        let ok = parse_correspondences("u,v,x_mm,y_mm\n1,2,3,4\n\n# note\n5,6,7,8\n", path)
            .expect("parses");
        assert_eq!(ok.len(), 2);
        assert_eq!(ok[1].pixel, (5.0, 6.0));
        let reordered = parse_correspondences("x_mm,y_mm,u,v\n3,4,1,2\n", path).expect("parses");
        assert_eq!(reordered[0].pixel, (1.0, 2.0));
        let err = parse_correspondences("u,v,x_mm,y_mm\n1,2,3,4\n1,2,abc,4\n", path).unwrap_err();
        assert_eq!(
            err.to_string(),
            "pts.csv:3: `x_mm` = `abc` is not a finite number"
        );
        let err = parse_correspondences("1,2,3\n", path).unwrap_err();
        assert_eq!(err.to_string(), "pts.csv:1: missing field `y_mm`");
        // A header in any case, with a column missing.
        let err = parse_correspondences("# points\nU,V,X_MM\n1,2,3\n", path).unwrap_err();
        assert!(
            matches!(&err, CalibrationError::Points { line: 2, reason, .. }
                if reason == "header must name the columns u,v,x_mm,y_mm, found `U,V,X_MM`"),
            "{err}"
        );
    }

    #[test]
    fn toml_round_trip_keeps_every_entry() {
        let cal = sample();
        let back = Calibration::from_toml(&cal.to_toml()).expect("parses");
        assert_eq!(back.image_to_plane, cal.image_to_plane);
        assert_eq!(back.roi, cal.roi);
    }

    #[test]
    fn plane_to_pixel_inverts_pixel_to_plane() {
        let cal = sample();
        let (x, y) = cal.pixel_to_plane(700.0, 400.0).expect("finite");
        let (u, v) = cal.plane_to_pixel(x, y).expect("finite");
        assert!(
            (u - 700.0).abs() < 1e-9 && (v - 400.0).abs() < 1e-9,
            "{u} {v}"
        );
    }

    #[test]
    fn singular_and_non_finite_homographies_are_rejected() {
        let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Calibration::new(singular, Roi::PAPER, None),
            Err(CalibrationError::Invalid(reason)) if reason.contains("singular")
        ));
        let nan = Matrix3::new(f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Calibration::new(nan, Roi::PAPER, None),
            Err(CalibrationError::Invalid(reason)) if reason.contains("non-finite")
        ));
    }

    #[test]
    fn undistort_inverts_distort() {
        let cam = CameraModel {
            fx: 1100.0,
            fy: 1100.0,
            cx: 640.0,
            cy: 360.0,
            dist: [-0.2, 0.05, 0.001, -0.001, 0.0],
        };
        for &(u, v) in &[(100.0, 80.0), (640.0, 360.0), (1200.0, 700.0)] {
            let (du, dv) = cam.distort(u, v);
            let (uu, vv) = cam.undistort(du, dv);
            assert!(
                (uu - u).abs() < 1e-6 && (vv - v).abs() < 1e-6,
                "{u},{v} -> {uu},{vv}"
            );
        }
    }

    #[test]
    fn missing_field_names_the_reason() {
        let err =
            Calibration::from_toml("roi = { x = 0, y = 0, width = 10, height = 10 }").unwrap_err();
        assert!(err.to_string().contains("image_to_plane"), "{err}");
    }
}
