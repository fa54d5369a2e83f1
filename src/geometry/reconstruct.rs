//! The geometry stage frame by frame (§IV-C's online process): project the feature points, place the row
//! at its belt position, interpolate from the previous row, triangulate the strip and append it.

use crate::geometry::calibration::Calibration;
use crate::geometry::cloud::{
    BeltTravel, CloudError, PixelOrigin, PlanePoint, Row, project_pixels,
};
use crate::geometry::interpolate::{InterpolationParams, Interpolator};
use crate::geometry::mesh::{MeshError, StripMesh, Surface, SurfaceParams};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error(transparent)]
    Cloud(#[from] CloudError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// Parameters of the geometry stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryParams {
    pub interpolation: InterpolationParams,
    pub surface: SurfaceParams,
    /// A frame less than this (mm) past the last meshed row is not meshed (the belt stands still).
    pub min_advance_mm: f64,
}

impl Default for GeometryParams {
    fn default() -> Self {
        GeometryParams {
            interpolation: InterpolationParams::default(),
            surface: SurfaceParams::default(),
            min_advance_mm: 1.0,
        }
    }
}

/// What one frame did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameGeometry {
    /// The frame's belt position (mm).
    pub z_mm: f64,
    /// Feature points on the plane.
    pub features: usize,
    /// The interpolated rows (for display), in increasing z.
    pub interpolated_rows: Vec<Row>,
    /// Their points in all.
    pub interpolated: usize,
    /// The strip appended (empty when the frame was not meshed).
    pub strip: StripMesh,
    /// The frame was not meshed: no feature points, or too close to the last row.
    pub skipped: bool,
}

/// The online reconstruction: belt travel, interpolation state and the surface.
#[derive(Debug, Clone)]
pub struct Reconstructor {
    params: GeometryParams,
    travel: BeltTravel,
    interp: Interpolator,
    surface: Surface,
    /// The last meshed measured row.
    prev: Option<Row>,
}

impl Reconstructor {
    pub fn new(params: GeometryParams) -> Self {
        Reconstructor {
            params,
            travel: BeltTravel::new(),
            interp: Interpolator::new(params.interpolation),
            surface: Surface::new(params.surface),
            prev: None,
        }
    }

    pub fn params(&self) -> &GeometryParams {
        &self.params
    }

    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    pub fn travel(&self) -> &BeltTravel {
        &self.travel
    }

    /// One frame's feature pixels (projection included), captured at `t_s` with the belt at `v_m_s`.
    pub fn push_pixels(
        &mut self,
        cal: &Calibration,
        pixels: &[(f64, f64)],
        origin: PixelOrigin,
        t_s: f64,
        v_m_s: f64,
    ) -> Result<FrameGeometry, GeometryError> {
        let points = project_pixels(cal, pixels, origin);
        self.push(t_s, v_m_s, points)
    }

    /// One frame's feature points on the laser plane, captured at `t_s` with the belt at `v_m_s`.
    pub fn push(
        &mut self,
        t_s: f64,
        v_m_s: f64,
        points: Vec<PlanePoint>,
    ) -> Result<FrameGeometry, GeometryError> {
        let z_mm = self.travel.advance(t_s, v_m_s)?;
        let row = Row::new(z_mm, points);
        let mut out = FrameGeometry {
            z_mm,
            features: row.len(),
            ..Default::default()
        };
        if row.is_empty() {
            out.skipped = true;
            return Ok(out);
        }
        match &self.prev {
            None => {
                let first = self.interp.first_row(&row);
                self.surface.append([&first])?;
            }
            Some(prev) if z_mm - prev.z_mm < self.params.min_advance_mm => {
                out.skipped = true;
                return Ok(out);
            }
            Some(prev) => {
                let strip = self.interp.strip(prev, &row);
                out.strip = self.surface.append(strip.rows())?;
                out.interpolated = strip.interpolated_points();
                out.interpolated_rows = strip.interpolated;
            }
        }
        self.prev = Some(row);
        Ok(out)
    }
}
