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
    /// A row further than this (mm) past the last meshed row is not joined to it: the surface gets a hole
    /// instead of an interpolation across belt nobody saw (frames lost, a gap in the stream). The paper's
    /// largest spacing is 100 mm (6 m/s at 60 fps). `f64::INFINITY` joins every row, as the paper.
    pub max_span_mm: f64,
}

impl Default for GeometryParams {
    fn default() -> Self {
        GeometryParams {
            interpolation: InterpolationParams::default(),
            surface: SurfaceParams::default(),
            min_advance_mm: 1.0,
            max_span_mm: 250.0,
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
    /// The row was further than [`GeometryParams::max_span_mm`] from the last meshed row: it starts a new
    /// piece of surface, leaving a hole of this many mm.
    pub hole_mm: Option<f64>,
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
    /// Rows in a row that each left a hole (0 after a joined row).
    holes_in_a_row: usize,
    /// A calibration with a rolling shutter's readout: vertices are placed where the sensor saw them.
    placement: Option<Calibration>,
}

impl Reconstructor {
    pub fn new(params: GeometryParams) -> Self {
        Reconstructor {
            params,
            travel: BeltTravel::new(),
            interp: Interpolator::new(params.interpolation),
            surface: Surface::new(params.surface),
            prev: None,
            holes_in_a_row: 0,
            placement: None,
        }
    }

    /// Places each vertex where `cal`'s rolling shutter saw it ([`Calibration::belt_offset_mm`]) instead
    /// of on its frame's row; a calibration without a readout changes nothing.
    pub fn placed_by(mut self, cal: &Calibration) -> Self {
        self.placement = cal.readout.is_some().then(|| cal.clone());
        self
    }

    pub fn params(&self) -> &GeometryParams {
        &self.params
    }

    /// What the surface dropped from its kept window since the last call (see
    /// [`crate::geometry::mesh::SurfaceParams::keep_evicted`]).
    pub fn take_evicted(&mut self) -> Option<crate::geometry::mesh::SurfacePiece> {
        self.surface.take_evicted()
    }

    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    pub fn travel(&self) -> &BeltTravel {
        &self.travel
    }

    /// How many meshed rows in a row, up to the last one, each left a hole before it.
    pub fn holes_in_a_row(&self) -> usize {
        self.holes_in_a_row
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
        // Interpolated points are placed by the same rule: they lie between two placed rows.
        let placement = self.placement.as_ref();
        let offset = |p: &PlanePoint| placement.map_or(0.0, |c| c.belt_offset_mm(p.x, p.y, v_m_s));
        match &self.prev {
            None => {
                let first = self.interp.first_row(&row);
                self.surface.append_placed([&first], &offset)?;
            }
            Some(prev) if z_mm - prev.z_mm < self.params.min_advance_mm => {
                out.skipped = true;
                return Ok(out);
            }
            Some(prev) if z_mm - prev.z_mm > self.params.max_span_mm => {
                out.hole_mm = Some(z_mm - prev.z_mm);
                self.holes_in_a_row += 1;
                self.surface.break_piece();
                // Its vertices are logged with the next strip, whose boundary it becomes.
                let first = self.interp.first_row(&row);
                self.surface.append_placed([&first], &offset)?;
            }
            Some(prev) => {
                self.holes_in_a_row = 0;
                let strip = self.interp.strip(prev, &row);
                out.strip = self.surface.append_placed(strip.rows(), &offset)?;
                out.interpolated = strip.interpolated_points();
                out.interpolated_rows = strip.interpolated;
            }
        }
        self.prev = Some(row);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::interpolate::InterpolationMethod;
    use crate::geometry::measure::{BeltProfile, FlowMeter, cross_section};
    use crate::geometry::mesh::{Triangulator, triangulate_rows, zip_rows};
    use crate::synthetic::SyntheticHeap;

    fn sorted(mut v: Vec<[u32; 3]>) -> Vec<[u32; 3]> {
        for t in v.iter_mut() {
            let k = (0..3).min_by_key(|&k| t[k]).expect("3");
            t.rotate_left(k);
        }
        v.sort();
        v
    }

    /// On resampled strips of a heap the zipper is (almost) the Delaunay triangulation of the whole strip.
    #[test]
    fn zipper_equals_delaunay_on_resampled_heap_strips() {
        let mut heap = SyntheticHeap::new(11);
        let mut interp = Interpolator::new(InterpolationParams::default());
        let mut prev = heap.row(0.0);
        let mut prev_meshed = interp.first_row(&prev);
        let (mut same, mut total) = (0, 0);
        for k in 1..40 {
            let cur = heap.row(100.0 * k as f64);
            let strip = interp.strip(&prev, &cur);
            let rows: Vec<&Row> = std::iter::once(&prev_meshed).chain(strip.rows()).collect();
            let (mut dt, mut zip) = (Vec::new(), Vec::new());
            triangulate_rows(rows.iter().copied(), &mut dt).expect("delaunay");
            zip_rows(rows.iter().copied(), &mut zip).expect("zipper");
            let dt: std::collections::HashSet<[u32; 3]> = sorted(dt).into_iter().collect();
            let zip = sorted(zip);
            total += zip.len();
            same += zip.iter().filter(|t| dt.contains(*t)).count();
            prev_meshed = strip.current.clone();
            prev = cur;
        }
        assert!(
            same * 100 >= total * 98,
            "{same} of {total} triangles shared"
        );
        eprintln!("{same} of {total} triangles shared");
    }

    /// A prism (triangular section 200 mm × 80 mm, 8000 mm²) carried 1 m past the laser at 6 m/s: the
    /// surface encloses its volume, and the flow meter on the cross-sections gives it exactly.
    #[test]
    fn prism_reconstructed_to_its_volume() {
        for triangulator in [Triangulator::Zipper, Triangulator::Delaunay] {
            for method in [InterpolationMethod::Resampled, InterpolationMethod::Paper] {
                let mut params = GeometryParams::default();
                params.interpolation.method = method;
                params.surface.triangulator = triangulator;
                let mut rec = Reconstructor::new(params);
                let belt = BeltProfile::flat(0.0, -400.0, 400.0).expect("belt");
                let mut meter = FlowMeter::new(None);
                let section = [
                    (-400.0, 0.0),
                    (-100.0, 0.0),
                    (0.0, 80.0),
                    (100.0, 0.0),
                    (400.0, 0.0),
                ]
                .map(|(x, y)| PlanePoint::new(x, y));
                for k in 0..=10 {
                    let t = k as f64 / 60.0;
                    let g = rec.push(t, 6.0, section.to_vec()).expect("frame");
                    meter.push(g.z_mm, cross_section(&section, &belt).area_mm2, 6.0);
                }
                let expect = 8000.0 * 1000.0;
                let v = rec.surface().volume_above(|_| 0.0);
                assert!(
                    (v - expect).abs() < 0.01 * expect,
                    "{method:?} {triangulator:?}: {v}"
                );
                assert!((meter.cumulative_volume_m3() - expect * 1e-9).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn rows_too_far_apart_leave_a_hole_instead_of_a_bridge() {
        // 1 m/s: rows at z = 0, 100, 200, then 700 (500 mm on, past max_span 250), then 800.
        let run = |max_span_mm: f64| {
            let mut rec = Reconstructor::new(GeometryParams {
                max_span_mm,
                ..Default::default()
            });
            let row = vec![PlanePoint::new(-50.0, 0.0), PlanePoint::new(50.0, 10.0)];
            let holes: Vec<Option<f64>> = [0.0, 0.1, 0.2, 0.7, 0.8]
                .iter()
                .map(|&t| rec.push(t, 1.0, row.clone()).expect("row").hole_mm)
                .collect();
            let z: Vec<f64> = rec.surface().positions().map(|p| p[2]).collect();
            let bridges = rec
                .surface()
                .triangles()
                .filter(|t| {
                    // Any triangle over the unseen belt between z = 200 and 700.
                    let lo = t.iter().map(|&i| z[i]).fold(f64::INFINITY, f64::min);
                    let hi = t.iter().map(|&i| z[i]).fold(f64::NEG_INFINITY, f64::max);
                    lo < 700.0 && hi > 200.0
                })
                .count();
            let after = rec
                .surface()
                .triangles()
                .filter(|t| t.iter().all(|&i| z[i] >= 700.0))
                .count();
            (holes, bridges, after)
        };
        let (holes, bridges, after) = run(250.0);
        assert_eq!(holes, [None, None, None, Some(500.0), None]);
        assert_eq!(bridges, 0);
        assert!(after > 0, "the piece after the hole is meshed");
        // Joining every row (the paper): the 500 mm are interpolated and meshed across.
        let (holes, bridges, _) = run(f64::INFINITY);
        assert!(holes.iter().all(Option::is_none));
        assert!(bridges > 0);
    }

    /// Rows that are each a hole apart are kept no longer than `keep_mm`, as strips are.
    #[test]
    fn rows_left_alone_by_holes_are_trimmed_too() {
        let mut params = GeometryParams::default();
        params.surface.keep_mm = Some(1000.0);
        let mut rec = Reconstructor::new(params);
        let row = vec![PlanePoint::new(-50.0, 0.0), PlanePoint::new(50.0, 10.0)];
        for k in 0..200 {
            // 1 m/s, 0.3 s apart: 300 mm, more than max_span 250, so every row after the first is a hole.
            let g = rec.push(0.3 * k as f64, 1.0, row.clone()).expect("row");
            assert_eq!(g.hole_mm.is_some(), k > 0);
        }
        assert_eq!(rec.surface().triangle_count(), 0);
        let per_row = rec.surface().vertex_count() / 200;
        assert!(
            rec.surface().vertex_count() <= 6 * per_row.max(1) + 64,
            "{} vertices kept of 200 rows",
            rec.surface().vertex_count()
        );
    }

    #[test]
    fn frames_that_do_not_advance_are_not_meshed() {
        let mut rec = Reconstructor::new(GeometryParams::default());
        let row = vec![PlanePoint::new(-10.0, 0.0), PlanePoint::new(10.0, 5.0)];
        assert!(!rec.push(0.0, 1.0, row.clone()).expect("first").skipped);
        let g = rec.push(0.0005, 1.0, row.clone()).expect("second");
        assert!(g.skipped && g.strip.triangles == 0, "{g:?}");
        assert!(rec.push(0.001, 1.0, vec![]).expect("empty").skipped);
        let g = rec.push(0.02, 1.0, row).expect("third");
        assert!(
            !g.skipped && g.strip.triangles > 0 && g.z_mm == 20.0,
            "{g:?}"
        );
        assert!(matches!(
            rec.push(0.01, 1.0, vec![]),
            Err(GeometryError::Cloud(CloudError::TimeReversed { .. }))
        ));
    }
}
