//! The pinhole camera, its pose over the belt, and the calibration it implies.
//!
//! World frame of the simulator: `x` across the belt (x of docs/formats.md: to the right as the camera
//! sees it), `y` up (the height of docs/formats.md, 0 = belt surface at the centre line), `w` along the
//! belt, the laser plane at `w = 0`, the camera at `w = +distance_mm`. Which way the material runs
//! relative to `w` is [`CameraSide`]: downstream cameras see material that has passed the line.

use nalgebra::{Matrix3, Vector3};

use super::SimError;
use super::config::{CameraConfig, CameraSide};
use flowtwin_core::geometry::calibration::{Calibration, CameraModel};

/// A posed pinhole camera with OpenCV lens distortion.
#[derive(Debug, Clone)]
pub struct Camera {
    /// World → camera rotation (rows: camera x right, y down, z forward, in world coordinates).
    pub rotation: Matrix3<f64>,
    /// Camera centre in world coordinates `(x, y, w)`, mm.
    pub centre: Vector3<f64>,
    pub model: CameraModel,
    pub width: u32,
    pub height: u32,
    pub side: CameraSide,
}

impl Camera {
    pub fn new(cfg: &CameraConfig) -> Result<Camera, SimError> {
        let centre = Vector3::new(0.0, cfg.height_mm, cfg.distance_mm);
        let target = Vector3::new(0.0, cfg.target_height_mm, 0.0);
        let forward = (target - centre).normalize();
        // No roll: the camera's x axis is the world's x axis; y (image down) completes the frame.
        let right = Vector3::new(1.0, 0.0, 0.0);
        let down = forward.cross(&right);
        if down.y >= 0.0 {
            return Err(SimError::Invalid {
                field: "camera".into(),
                reason: "the camera must look down at the laser plane".into(),
            });
        }
        let rotation =
            Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        Ok(Camera {
            rotation,
            centre,
            model: CameraModel {
                fx: cfg.fx,
                fy: cfg.fy,
                cx: cfg.cx,
                cy: cfg.cy,
                dist: cfg.dist,
            },
            width: cfg.width,
            height: cfg.height,
            side: cfg.side,
        })
    }

    /// The ideal (undistorted) pixel of a world point; `None` behind the camera.
    pub fn project_ideal(&self, p: Vector3<f64>) -> Option<(f64, f64)> {
        let c = self.rotation * (p - self.centre);
        if c.z <= 1e-9 {
            return None;
        }
        Some((
            self.model.fx * c.x / c.z + self.model.cx,
            self.model.fy * c.y / c.z + self.model.cy,
        ))
    }

    /// The observed pixel of a world point, lens distortion applied.
    pub fn project(&self, p: Vector3<f64>) -> Option<(f64, f64)> {
        let (u, v) = self.project_ideal(p)?;
        Some(if self.has_distortion() {
            self.model.distort(u, v)
        } else {
            (u, v)
        })
    }

    /// The observed pixel of the point `(x, y)` of the laser plane.
    pub fn project_plane(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        self.project(Vector3::new(x, y, 0.0))
    }

    pub fn has_distortion(&self) -> bool {
        self.model.dist.iter().any(|&d| d != 0.0)
    }

    /// The homography laser plane `(x, y, 1)` → ideal pixel: `K [r1 r2 t]`.
    pub fn plane_to_image(&self) -> Matrix3<f64> {
        let k = Matrix3::new(
            self.model.fx,
            0.0,
            self.model.cx,
            0.0,
            self.model.fy,
            self.model.cy,
            0.0,
            0.0,
            1.0,
        );
        let t = -(self.rotation * self.centre);
        let r1 = self.rotation.column(0).into_owned();
        let r2 = self.rotation.column(1).into_owned();
        k * Matrix3::from_columns(&[r1, r2, t])
    }

    /// The calibration this geometry implies: `image_to_plane` normalised to `[2][2] = 1`, the ROI,
    /// and the intrinsics with their distortion.
    pub fn calibration(&self, roi: flowtwin_core::frame::Roi) -> Result<Calibration, SimError> {
        let inv = self
            .plane_to_image()
            .try_inverse()
            .ok_or_else(|| SimError::Invalid {
                field: "camera".into(),
                reason: "the laser plane is seen edge-on".into(),
            })?;
        let h = if inv[(2, 2)].abs() > 1e-15 {
            inv / inv[(2, 2)]
        } else {
            inv
        };
        Calibration::new(h, roi, Some(self.model)).map_err(|e| SimError::Invalid {
            field: "camera".into(),
            reason: e.to_string(),
        })
    }

    /// The point of the ray from the camera centre towards `p` at parameter `t` (0 = camera, 1 = p).
    pub fn ray_point(&self, p: Vector3<f64>, t: f64) -> Vector3<f64> {
        self.centre + (p - self.centre) * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn higher_points_appear_higher_and_x_to_the_right() {
        let cam = Camera::new(&CameraConfig::default()).expect("camera");
        let (u0, v0) = cam.project_plane(0.0, 0.0).expect("visible");
        let (_, v1) = cam.project_plane(0.0, 100.0).expect("visible");
        let (u2, _) = cam.project_plane(100.0, 0.0).expect("visible");
        assert!(v1 < v0, "{v1} {v0}");
        assert!(u2 > u0, "{u2} {u0}");
    }

    #[test]
    fn homography_agrees_with_projection() {
        let cam = Camera::new(&CameraConfig::default()).expect("camera");
        let h = cam.plane_to_image();
        for &(x, y) in &[(0.0, 0.0), (-400.0, 20.0), (350.0, 240.0)] {
            let p = h * Vector3::new(x, y, 1.0);
            let (u, v) = cam.project_ideal(Vector3::new(x, y, 0.0)).expect("visible");
            assert!((p.x / p.z - u).abs() < 1e-9 && (p.y / p.z - v).abs() < 1e-9);
        }
    }
}
