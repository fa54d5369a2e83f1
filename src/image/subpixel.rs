//! Sub-pixel stripe centres: the project's refinement beyond the paper's integer skeleton.
//!
//! The skeleton says which column holds the line and roughly where; the gray values across the
//! stripe say where its centre is. In each skeleton column the contiguous run of pixels above the
//! threshold that contains the skeleton pixel is weighted by `gray − threshold`, and its centroid is
//! the centre (the usual estimator for a saturating Gaussian stripe; a parabola fit to a clipped peak
//! is biased). Only the top run is used, so a reflection below the line is ignored like pruning does.

use super::bitmap::Bitmap;
use super::features::PixelPoint;
use super::preprocess::{RoiView, luma};
use super::prune::Skeleton;

/// Parameters of the refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubpixelParams {
    /// How far (rows) above and below the skeleton pixel the run may extend.
    pub half_window: u16,
    /// The feature points' largest vertical distance (rows) from the sub-pixel line: smaller than
    /// `simplify`'s, since this method is the one the accuracy goals are held to.
    pub epsilon: f64,
}

impl Default for SubpixelParams {
    fn default() -> Self {
        SubpixelParams {
            half_window: 8,
            epsilon: 0.5,
        }
    }
}

#[inline]
fn gray_at(view: &RoiView, u: usize, v: usize) -> u8 {
    let row = view.row(v);
    if view.channels() == 1 {
        row[u]
    } else {
        let p = &row[3 * u..3 * u + 3];
        luma(p[0], p[1], p[2])
    }
}

/// The stripe centre of every skeleton column, left to right (ROI pixels). A column whose skeleton
/// pixel is not above the threshold in the gray image (it came from the median's smoothing) keeps
/// the skeleton row.
pub fn refine(
    view: &RoiView,
    skeleton: &Skeleton,
    threshold: u8,
    params: &SubpixelParams,
) -> Vec<PixelPoint> {
    let h = view.height();
    let t = threshold as f64;
    skeleton
        .pixels()
        .map(|(u, v0)| {
            if u >= view.width() || v0 >= h {
                return PixelPoint::new(u as f32, v0 as f32);
            }
            let lo_limit = v0.saturating_sub(params.half_window as usize);
            let hi_limit = (v0 + params.half_window as usize).min(h - 1);
            let (mut sum_w, mut sum_wv) = (0.0f64, 0.0f64);
            let mut add = |v: usize| -> bool {
                let g = gray_at(view, u, v) as f64;
                if g <= t {
                    return false;
                }
                sum_w += g - t;
                sum_wv += (g - t) * v as f64;
                true
            };
            if add(v0) {
                let mut v = v0;
                while v > lo_limit && add(v - 1) {
                    v -= 1;
                }
                let mut v = v0;
                while v < hi_limit && add(v + 1) {
                    v += 1;
                }
            }
            if sum_w > 0.0 {
                PixelPoint::new(u as f32, (sum_wv / sum_w) as f32)
            } else {
                PixelPoint::new(u as f32, v0 as f32)
            }
        })
        .collect()
}

/// The centre of the binary stripe in every skeleton column: the midpoint of the run of foreground
/// pixels (before thinning) that holds the skeleton pixel, at most `half_window` rows either way.
///
/// Zhang–Suen leaves the skeleton of an even-width band on one of its two middle rows (the upper one
/// on these stripes), so the pixel skeleton reads about half a pixel high on a flat belt and less on
/// slopes; a tare cannot remove a bias that depends on the slope. The run's midpoint has no such bias
/// and needs only the binary image (no gray values), so it costs a few bit tests per column.
pub fn run_centres(binary: &Bitmap, skeleton: &Skeleton, half_window: u16) -> Vec<PixelPoint> {
    let reach = half_window as isize;
    skeleton
        .pixels()
        .map(|(u, v0)| {
            let (x, y0) = (u as isize, v0 as isize);
            if !binary.get(x, y0) {
                return PixelPoint::new(u as f32, v0 as f32);
            }
            let mut top = y0;
            while top > y0 - reach && binary.get(x, top - 1) {
                top -= 1;
            }
            let mut bottom = y0;
            while bottom < y0 + reach && binary.get(x, bottom + 1) {
                bottom += 1;
            }
            PixelPoint::new(u as f32, 0.5 * (top + bottom) as f32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Frame;

    /// A gray column image with a symmetric Gaussian stripe centred at `c` (sub-pixel).
    fn stripe(c: f64, w: u32, h: u32) -> Frame {
        Frame::Gray(::image::GrayImage::from_fn(w, h, |_, y| {
            let d = y as f64 - c;
            ::image::Luma([(10.0 + 300.0 * (-0.5 * (d / 1.8).powi(2)).exp()).min(255.0) as u8])
        }))
    }

    #[test]
    fn centroid_recovers_a_sub_pixel_centre() {
        for &c in &[20.0, 20.25, 20.5, 20.8] {
            let f = stripe(c, 4, 40);
            let view = RoiView::full(&f).expect("view");
            let skel = Skeleton::from_rows(40, &[Some(c.round() as u16); 4]);
            let pts = refine(&view, &skel, 60, &SubpixelParams::default());
            for p in pts {
                assert!((p.v as f64 - c).abs() < 0.08, "centre {c}: got {}", p.v);
            }
        }
    }

    #[test]
    fn a_reflection_below_the_line_is_not_averaged_in() {
        // Line at 10, reflection at 16: separated by dark rows, so only the top run counts.
        let f = Frame::Gray(::image::GrayImage::from_fn(1, 30, |_, y| {
            ::image::Luma([match y {
                9..=11 => 200,
                15..=17 => 250,
                _ => 5,
            }])
        }));
        let view = RoiView::full(&f).expect("view");
        let skel = Skeleton::from_rows(30, &[Some(10)]);
        let p = refine(&view, &skel, 60, &SubpixelParams::default());
        assert!((p[0].v - 10.0).abs() < 1e-6, "{:?}", p);
    }

    #[test]
    fn run_centre_is_the_midpoint_of_the_stripe_run() {
        // Column 0: an even-width run 10..=15 (centre 12.5) and a reflection at 19..=20 below it;
        // column 1: an odd run 3..=7 (centre 5); column 2: the skeleton pixel is not in the binary.
        let b = Bitmap::from_fn(3, 24, |x, y| match x {
            0 => (10..=15).contains(&y) || (19..=20).contains(&y),
            1 => (3..=7).contains(&y),
            _ => false,
        });
        let skel = Skeleton::from_rows(24, &[Some(12), Some(4), Some(9)]);
        let c = run_centres(&b, &skel, 8);
        assert_eq!(c.len(), 3);
        assert_eq!((c[0].u, c[0].v), (0.0, 12.5));
        assert_eq!((c[1].u, c[1].v), (1.0, 5.0));
        assert_eq!((c[2].u, c[2].v), (2.0, 9.0));
        // The window bounds the run: 2 rows either way of row 12 → 10..=14.
        assert_eq!(run_centres(&b, &skel, 2)[0].v, 12.0);
    }
}
