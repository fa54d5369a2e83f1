//! The paper's measures of a feature detector (§V-A, Table I): the refining rate (features per
//! skeleton pixel) and the error area, "the absolute value of the area enclosed by the curve formed
//! by connecting the extracted feature points and the thinned contour line".
//!
//! After pruning the skeleton is a function of the column, so the area is integrated column strip by
//! column strip: between columns u and u+1 (both on the skeleton, both inside the polyline's span)
//! the region between the skeleton segment and the polyline is a quadrilateral, or two triangles
//! where the curves cross. In mm² the strip's corners are first mapped onto the laser plane.

use flowtwin_core::frame::Roi;
use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::image::features::PixelPoint;

/// Features per skeleton pixel (0 for an empty skeleton).
pub fn refining_rate(features: usize, skeleton_px: usize) -> f64 {
    if skeleton_px == 0 {
        0.0
    } else {
        features as f64 / skeleton_px as f64
    }
}

/// The polyline through `features` (sorted by u) evaluated at column `u`, if `u` lies in its span.
fn polyline_at(features: &[PixelPoint], seg: &mut usize, u: f64) -> Option<f64> {
    while *seg + 1 < features.len() && (features[*seg + 1].u as f64) < u {
        *seg += 1;
    }
    let a = features.get(*seg)?;
    let b = features.get(*seg + 1)?;
    let (ua, ub) = (a.u as f64, b.u as f64);
    if u < ua || u > ub {
        return None;
    }
    Some(if ub == ua {
        a.v as f64
    } else {
        a.v as f64 + (u - ua) / (ub - ua) * (b.v as f64 - a.v as f64)
    })
}

fn triangle_area(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    ((b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1)).abs() / 2.0
}

/// Sums the strips between the skeleton and the polyline, each strip's corners passed through `map`
/// (pixel → output plane). `None` from `map` skips the strip.
fn error_area_with(
    line: &[PixelPoint],
    features: &[PixelPoint],
    map: impl Fn(f64, f64) -> Option<(f64, f64)>,
) -> f64 {
    if features.len() < 2 {
        return 0.0;
    }
    let mut seg = 0;
    let mut total = 0.0;
    let mut prev: Option<(f64, f64, f64)> = None; // (u, skeleton v, polyline v)
    for q in line {
        let u = q.u as f64;
        let here = polyline_at(features, &mut seg, u).map(|p| (u, q.v as f64, p));
        if let (Some((u0, s0, p0)), Some((u1, s1, p1))) = (prev, here)
            && u1 - u0 == 1.0
        {
            let (d0, d1) = (s0 - p0, s1 - p1);
            let strip = if d0 * d1 < 0.0 {
                // The curves cross inside the strip: two triangles meeting at the crossing.
                let t = d0 / (d0 - d1);
                let c = (u0 + t, s0 + t * (s1 - s0));
                match (
                    map(u0, s0),
                    map(u0, p0),
                    map(c.0, c.1),
                    map(u1, s1),
                    map(u1, p1),
                ) {
                    (Some(a), Some(b), Some(c), Some(d), Some(e)) => {
                        triangle_area(a, b, c) + triangle_area(c, d, e)
                    }
                    _ => 0.0,
                }
            } else {
                match (map(u0, s0), map(u1, s1), map(u1, p1), map(u0, p0)) {
                    (Some(a), Some(b), Some(c), Some(d)) => {
                        triangle_area(a, b, c) + triangle_area(a, c, d)
                    }
                    _ => 0.0,
                }
            };
            total += strip;
        }
        prev = here;
    }
    total
}

/// The error area in px² (ROI pixels) between the polyline through `features` and the `line`
/// (one point per column, increasing u: the pruned skeleton, or sub-pixel centres).
pub fn error_area_px(line: &[PixelPoint], features: &[PixelPoint]) -> f64 {
    error_area_with(line, features, |u, v| Some((u, v)))
}

/// The error area in mm² on the laser plane; `roi` places the ROI pixels in the full frame.
pub fn error_area_mm2(
    line: &[PixelPoint],
    features: &[PixelPoint],
    roi: Roi,
    calibration: &Calibration,
) -> f64 {
    let (ox, oy) = (roi.x as f64, roi.y as f64);
    error_area_with(line, features, |u, v| {
        calibration.pixel_to_plane(u + ox, v + oy)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowtwin_core::image::prune::Skeleton;

    /// The pruned skeleton as a line of points.
    fn skeleton_line(skeleton: &Skeleton) -> Vec<PixelPoint> {
        skeleton
            .pixels()
            .map(|(u, v)| PixelPoint::new(u as f32, v as f32))
            .collect()
    }
    use nalgebra::Matrix3;

    fn skel(rows: &[u16]) -> Vec<PixelPoint> {
        skeleton_line(&Skeleton::from_rows(
            100,
            &rows.iter().map(|&r| Some(r)).collect::<Vec<_>>(),
        ))
    }

    #[test]
    fn a_triangle_bump_under_a_chord_has_its_area() {
        // Skeleton 0,1,2,3,2,1,0 (a tent of height 3 over 6 columns); features at its ends only:
        // the area between the tent and the flat chord is 6 · 3 / 2 = 9 px².
        let s = skel(&[0, 1, 2, 3, 2, 1, 0]);
        let f = [PixelPoint::new(0.0, 0.0), PixelPoint::new(6.0, 0.0)];
        assert!((error_area_px(&s, &f) - 9.0).abs() < 1e-9);
        // With the apex as a feature, the polyline is the skeleton: no area.
        let f3 = [
            PixelPoint::new(0.0, 0.0),
            PixelPoint::new(3.0, 3.0),
            PixelPoint::new(6.0, 0.0),
        ];
        assert_eq!(error_area_px(&s, &f3), 0.0);
    }

    #[test]
    fn crossing_curves_count_both_lobes() {
        // Skeleton rows 0, 2; polyline from (0, 2) to (1, 0): they cross at u = 0.5, two triangles of
        // base 2 and height 0.5 → 2 · (2 · 0.5 / 2) = 1 px².
        let s = skel(&[0, 2]);
        let f = [PixelPoint::new(0.0, 2.0), PixelPoint::new(1.0, 0.0)];
        assert!((error_area_px(&s, &f) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn mm2_scales_with_the_calibration_and_ignores_gaps() {
        // 0.5 mm per pixel both ways: areas scale by 0.25.
        let h = Matrix3::new(0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0);
        let cal = Calibration::new(h, Roi::full(100, 100), None).expect("valid");
        let s = skel(&[0, 1, 2, 3, 2, 1, 0]);
        let f = [PixelPoint::new(0.0, 0.0), PixelPoint::new(6.0, 0.0)];
        let roi = Roi {
            x: 10,
            y: 20,
            width: 50,
            height: 50,
        };
        assert!((error_area_mm2(&s, &f, roi, &cal) - 9.0 * 0.25).abs() < 1e-9);
        // A missing column removes the two strips around it (areas 2.5 and 2.5 of the tent).
        let gap = skeleton_line(&Skeleton::from_rows(
            100,
            &[Some(0), Some(1), Some(2), None, Some(2), Some(1), Some(0)],
        ));
        assert!((error_area_px(&gap, &f) - 4.0).abs() < 1e-9);
        assert_eq!(refining_rate(2, 7), 2.0 / 7.0);
        assert_eq!(refining_rate(0, 0), 0.0);
    }
}
