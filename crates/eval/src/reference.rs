//! The reference every accuracy figure stands beside: the textbook gray-weighted column centroid
//! of the laser stripe, with no outlier handling, no median filter and no choice of line beyond
//! "the longest bright run".
//!
//! In each column of the grayscale ROI, the runs of pixels at or above the threshold are found;
//! the longest one (ties: the brighter) is widened by a margin on both sides, and the stripe's
//! centre is the gray-weighted mean row over that window (the raw gray values as weights, so the
//! ambient light pulls it towards the window's middle, as it does any plain centroid). A method
//! that reads rows worse than this somewhere has a defect to explain: the estimator knows nothing
//! a detector could not.

use flowtwin_core::geometry::calibration::Calibration;
use flowtwin_core::geometry::cloud::{PixelOrigin, PlanePoint, project_pixels};

/// How the reference reads a column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentroidParams {
    /// Pixels at or above this gray level are lit.
    pub threshold: u8,
    /// Rows added above and below the longest lit run before the centroid is taken.
    pub margin: usize,
}

impl Default for CentroidParams {
    fn default() -> Self {
        CentroidParams {
            threshold: 60,
            margin: 3,
        }
    }
}

/// The stripe centre of every ROI column that has a lit pixel: `(u, v)` in ROI pixels (pixel
/// centres at integers), left to right.
pub fn centroid_line(gray: &::image::GrayImage, params: &CentroidParams) -> Vec<(f64, f64)> {
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    let data = gray.as_raw();
    let px = |u: usize, v: usize| data[v * w + u];
    let mut line = Vec::with_capacity(w);
    for u in 0..w {
        // (start, end exclusive, sum of gray) of the best run so far.
        let mut best: Option<(usize, usize, u32)> = None;
        let mut v = 0;
        while v < h {
            if px(u, v) < params.threshold {
                v += 1;
                continue;
            }
            let start = v;
            let mut sum = 0u32;
            while v < h && px(u, v) >= params.threshold {
                sum += u32::from(px(u, v));
                v += 1;
            }
            let better = best.is_none_or(|(s, e, b)| {
                let (len, best_len) = (v - start, e - s);
                len > best_len || (len == best_len && sum > b)
            });
            if better {
                best = Some((start, v, sum));
            }
        }
        let Some((start, end, _)) = best else {
            continue;
        };
        let lo = start.saturating_sub(params.margin);
        let hi = (end + params.margin).min(h);
        let (mut sw, mut swv) = (0.0f64, 0.0f64);
        for r in lo..hi {
            let g = f64::from(px(u, r));
            sw += g;
            swv += g * r as f64;
        }
        if sw > 0.0 {
            line.push((u as f64, swv / sw));
        }
    }
    line
}

/// [`centroid_line`] on the laser plane (x, y mm), through the same calibration as the pipeline.
pub fn centroid_profile(
    gray: &::image::GrayImage,
    calibration: &Calibration,
    params: &CentroidParams,
) -> Vec<PlanePoint> {
    project_pixels(calibration, &centroid_line(gray, params), PixelOrigin::Roi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> ::image::GrayImage {
        ::image::GrayImage::from_fn(w, h, |x, y| ::image::Luma([f(x, y)]))
    }

    #[test]
    fn a_symmetric_stripe_has_its_centre_at_its_middle() {
        // Rows 9..=11 lit (100, 200, 100) on a background of 10: the window is rows 6..=14, and
        // the background is symmetric about row 10, so the centroid is exactly 10.
        let img = image(4, 30, |_, y| match y {
            10 => 200,
            9 | 11 => 100,
            _ => 10,
        });
        let line = centroid_line(&img, &CentroidParams::default());
        assert_eq!(line.len(), 4);
        for (u, (x, v)) in line.iter().enumerate() {
            assert_eq!(*x, u as f64);
            assert!((v - 10.0).abs() < 1e-12, "{v}");
        }
    }

    #[test]
    fn the_background_pulls_an_asymmetric_stripe_towards_the_window_middle() {
        // Lit rows 10 (200) and 11 (100); window 7..=14 (margin 3), background 10 elsewhere.
        // Σg = 200 + 100 + 6·10 = 360; Σg·v = 2000 + 1100 + 10·(7+8+9+12+13+14) = 3730.
        let img = image(1, 30, |_, y| match y {
            10 => 200,
            11 => 100,
            _ => 10,
        });
        let line = centroid_line(&img, &CentroidParams::default());
        assert_eq!(line.len(), 1);
        assert!((line[0].1 - 3730.0 / 360.0).abs() < 1e-12, "{:?}", line);
    }

    #[test]
    fn the_longest_run_wins_and_dark_columns_have_no_centre() {
        // Column 0: a bright single pixel at row 3 (a glint) and a 3-row run at rows 20..=22.
        // Column 1: nothing lit.
        let img = image(2, 40, |x, y| match (x, y) {
            (0, 3) => 255,
            (0, 20..=22) => 90,
            _ => 0,
        });
        let line = centroid_line(&img, &CentroidParams::default());
        assert_eq!(line.len(), 1);
        assert_eq!(line[0].0, 0.0);
        assert!((line[0].1 - 21.0).abs() < 1e-12, "{:?}", line);
    }

    #[test]
    fn a_stripe_cut_by_the_image_edge_uses_the_rows_inside() {
        // Rows 0 and 1 lit (100 each); the window is clipped at row 0 and reaches row 4.
        let img = image(1, 10, |_, y| if y < 2 { 100 } else { 0 });
        let line = centroid_line(&img, &CentroidParams::default());
        assert!((line[0].1 - 0.5).abs() < 1e-12, "{:?}", line);
    }
}
