//! The camera-to-laser-plane calibration of `../shared/CONTRACT.md` (`calibration.toml`):
//! an optional OpenCV lens-distortion model undone first, then a homography from full-frame pixels
//! `(u, v, 1)` to `(x_mm, y_mm, w)` on the laser plane (paper §IV-A, Fig. 5).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::image::Roi;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{path}: cannot read the calibration: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write the calibration: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid calibration file: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("calibration: {0}")]
    Invalid(String),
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

/// The file layout of `calibration.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CalibrationFile {
    image_to_plane: [[f64; 3]; 3],
    roi: Roi,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera: Option<CameraModel>,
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
        })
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
        )
    }

    pub fn to_toml(&self) -> String {
        let m = &self.image_to_plane;
        let file = CalibrationFile {
            image_to_plane: [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)])),
            roi: self.roi,
            camera: self.camera,
        };
        let body = toml::to_string(&file).unwrap_or_default();
        format!(
            "# pixel (u, v, 1) of the full frame -> (x_mm, y_mm, w) on the laser plane, row-major\n{body}"
        )
    }

    pub fn save(&self, path: &Path) -> Result<(), CalibrationError> {
        std::fs::write(path, self.to_toml()).map_err(|source| CalibrationError::Write {
            path: path.to_owned(),
            source,
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Calibration {
        let h = Matrix3::new(0.9, 0.01, -576.0, 0.002, -1.1, 420.0, 1e-6, 2e-5, 1.0);
        Calibration::new(h, Roi::PAPER, None).expect("valid")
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
        assert!(Calibration::new(singular, Roi::PAPER, None).is_err());
        let nan = Matrix3::new(f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Calibration::new(nan, Roi::PAPER, None).is_err());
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
